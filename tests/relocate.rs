//! The binary runs away from its source tree: copied into an empty folder outside the
//! checkout, with no `ROADTEST_SCENARIOS` and a fresh cache, it lists the built-in towns,
//! evaluates a protocol with the bundled policy, renders, and exports its scenarios. And
//! no code outside tests finds data through the build path.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// An empty folder outside the repository (the system's temporary folder).
fn away(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("roadtest-away-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(bin: &Path, home: &Path, args: &[&str]) -> Output {
    Command::new(bin)
        .args(args)
        .current_dir(home)
        .env_remove("ROADTEST_SCENARIOS")
        .env("HOME", home)
        .env("XDG_CACHE_HOME", home.join("cache"))
        .output()
        .unwrap()
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn a_copied_binary_runs_with_what_it_carries() {
    let home = away("bin");
    let bin = home.join("roadtest");
    std::fs::copy(env!("CARGO_BIN_EXE_roadtest"), &bin).unwrap();
    let listed = ok(&run(&bin, &home, &["towns", "list"]));
    for town in ["town-a", "town-b", "town-c", "town-d"] {
        assert!(listed.contains(town), "{listed}");
    }
    std::fs::write(
        home.join("tiny.toml"),
        "[protocol]\nname = \"tiny\"\nkind = \"routes\"\ntowns = [\"town-a\"]\nseeds = [0]\nepisode_s = 3.0\ninitial_speed_mps = 0.0\non_failure = \"terminate\"\n[routes]\nper_town = 1\nlength_m = 60.0\n",
    )
    .unwrap();
    ok(&run(
        &bin,
        &home,
        &[
            "evaluate",
            "--protocol",
            "tiny.toml",
            "--policy",
            "bundled",
            "--out",
            "run",
        ],
    ));
    let run_toml = std::fs::read_to_string(home.join("run/run.toml")).unwrap();
    assert!(run_toml.contains("spec = \"bundled\""), "{run_toml}");
    assert!(home.join("run/episodes.csv").is_file());
    // A built-in protocol is named as one, not by the cache path it was read from.
    ok(&run(
        &bin,
        &home,
        &[
            "evaluate",
            "--protocol",
            "recovery",
            "--policy",
            "expert",
            "--shard",
            "0/240",
            "--out",
            "rec",
        ],
    ));
    let rec = std::fs::read_to_string(home.join("rec/run.toml")).unwrap();
    assert!(
        rec.contains("file = \"builtin:scenarios/protocols/recovery.toml\""),
        "{rec}"
    );
    ok(&run(
        &bin,
        &home,
        &[
            "render", "--town", "town-c", "--spawn", "1", "--steps", "5", "--out", "render",
        ],
    ));
    assert!(home.join("render/rgb.png").is_file());
    ok(&run(&bin, &home, &["scenarios", "export", "mine"]));
    assert!(
        home.join("mine/scenarios/protocols/recovery.toml")
            .is_file()
    );
    let theirs = ok(&run(
        &bin,
        &home,
        &["--scenarios", "mine/scenarios", "towns", "list"],
    ));
    assert!(theirs.contains("town-d"), "{theirs}");
    // Writing the towns needs a folder of one's own, not the binary's cache.
    let o = run(&bin, &home, &["towns", "generate"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&home);
}

/// Outside test code, nothing is found through the build path (the revision is recorded
/// at build time by build.rs).
#[test]
fn no_data_is_found_through_the_build_path() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut stack: Vec<PathBuf> = ["src", "bench-core/src", "policies/src", "training/src"]
        .iter()
        .map(|d| repo.join(d))
        .collect();
    let mut uses = Vec::new();
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let text = std::fs::read_to_string(&p).unwrap();
            // Test modules sit at the end of a file; only the code before them counts.
            let code = text.split("#[cfg(test)]").next().unwrap_or_default();
            if code.contains("CARGO_MANIFEST_DIR") && !p.ends_with("tests.rs") {
                uses.push(p.strip_prefix(repo).unwrap().display().to_string());
            }
        }
    }
    assert!(uses.is_empty(), "the build path is used by {uses:?}");
}
