//! Records the source revision the `roadtest` binary is built from, for the provenance of
//! every run (`run.toml`, leaderboards, model cards, study cells). Asked of git at build
//! time, not when the binary runs: a binary kept while its checkout moves on (a study
//! runs for hours from a copy) must name the code it was built from, not today's HEAD.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    Command::new("git")
        .args(args)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn main() {
    println!("cargo:rerun-if-env-changed=ROADTEST_GIT_REVISION");
    // A build from a tarball or an image without .git can be told its revision.
    let revision = match std::env::var("ROADTEST_GIT_REVISION") {
        Ok(r) if !r.is_empty() => r,
        _ => match git(&["rev-parse", "HEAD"]) {
            // Changes outside results/ make the code dirty; outputs do not.
            Some(rev) => {
                let status = git(&[
                    "status",
                    "--porcelain",
                    "--untracked-files=no",
                    "--",
                    ".",
                    ":(exclude)results",
                ]);
                if status.is_some_and(|s| !s.is_empty()) {
                    format!("{rev}-dirty")
                } else {
                    rev
                }
            }
            None => "unknown".into(),
        },
    };
    println!("cargo:rustc-env=ROADTEST_GIT_REVISION={revision}");
    // Asked again after a commit or checkout (HEAD, the index) and after an edit to what
    // the binary is built from (which makes it dirty).
    if let Some(git_dir) = git(&["rev-parse", "--git-dir"]) {
        for f in ["HEAD", "index"] {
            println!("cargo:rerun-if-changed={git_dir}/{f}");
        }
    }
    for path in [
        "Cargo.toml",
        "Cargo.lock",
        "src",
        "bench-core",
        "policies",
        "training",
        "scenarios",
        "tests",
        "examples",
        "docs",
        "README.md",
    ] {
        println!("cargo:rerun-if-changed={path}");
    }
}
