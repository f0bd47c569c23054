//! Records the source revision the `roadtest` binary is built from, for the provenance of
//! every run (`run.toml`, leaderboards, model cards, study cells). Asked of git at build
//! time, not when the binary runs: a binary kept while its checkout moves on (a study
//! runs for hours from a copy) must name the code it was built from, not today's HEAD.
//!
//! Also lists the files the binary carries (`src/cli/builtin.rs`): every file under
//! `scenarios/` and `training/configs/`, so a file added there is built in without an edit.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The folders whose files the binary carries.
const BUILT_IN: &[&str] = &["scenarios", "training/configs"];

/// `OUT_DIR/builtin_files.rs`: the built-in files as a `bench_core::fsutil::Embedded`
/// expression, sorted by path (hidden files left out).
fn write_builtin_files() {
    let mut files: Vec<String> = Vec::new();
    let mut stack: Vec<PathBuf> = BUILT_IN.iter().map(PathBuf::from).collect();
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: cannot list the built-in files: {e}", dir.display()));
        for entry in entries {
            let path = entry.expect("a directory entry").path();
            let hidden = path
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'));
            if hidden {
                continue;
            }
            if path.is_dir() {
                stack.push(path);
            } else {
                files.push(path.display().to_string().replace('\\', "/"));
            }
        }
    }
    files.sort();
    let mut out = String::from("&[\n");
    for f in &files {
        out.push_str(&format!(
            "    ({f:?}, include_bytes!(concat!(env!(\"CARGO_MANIFEST_DIR\"), \"/{f}\"))),\n"
        ));
    }
    out.push_str("]\n");
    let dest =
        Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("builtin_files.rs");
    std::fs::write(&dest, out).expect("OUT_DIR is writable");
}

fn git(args: &[&str]) -> Option<String> {
    Command::new("git")
        .args(args)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn main() {
    write_builtin_files();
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
