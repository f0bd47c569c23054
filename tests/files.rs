//! End-to-end tests of what roadtest reads and writes, one per class: an output never
//! replaces an input or a file of its run; a symlinked output keeps its link; only
//! regular files are replaced or read (a device is refused before the run, not after);
//! an edited or deleted cached built-in is written again from the binary's bytes; an I/O
//! error is exit code 2 with the system's reason said once.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::{roadtest, scratch, stderr};

/// A one-episode protocol on town-a, written to `dir/p.toml`.
fn protocol(dir: &Path) -> String {
    let path = dir.join("p.toml");
    std::fs::write(
        &path,
        "[protocol]\nname = \"p\"\nkind = \"routes\"\ntowns = [\"town-a\"]\nseeds = [0]\nepisode_s = 2.0\ninitial_speed_mps = 0.0\non_failure = \"terminate\"\n[routes]\nper_town = 1\nlength_m = 40.0\n",
    )
    .unwrap();
    path.to_str().unwrap().to_string()
}

fn evaluate(protocol: &str, out: &Path, extra: &[&str]) -> Output {
    common::evaluate_expert(protocol, out, extra)
}

#[test]
fn outputs_never_replace_inputs_or_the_runs_own_files() {
    let dir = scratch("files-clobber");
    let p = protocol(&dir);
    let run = dir.join("run");
    let before = std::fs::read(&p).unwrap();
    for (flag, target, says) in [
        ("--carla-json", p.clone(), "the protocol file"),
        (
            "--carla-json",
            run.join("run.toml").display().to_string(),
            "a file of the run",
        ),
        (
            "--leaderboard",
            run.join("episodes.csv").display().to_string(),
            "a file of the run",
        ),
        // Another spelling of the protocol's path is the same file.
        (
            "--leaderboard",
            dir.join("run/../p.toml").display().to_string(),
            "the protocol file",
        ),
    ] {
        let o = evaluate(&p, &run, &[flag, &target]);
        assert_eq!(o.status.code(), Some(2), "{flag} {target}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{flag} {target}: {}", stderr(&o));
    }
    assert_eq!(
        std::fs::read(&p).unwrap(),
        before,
        "the protocol is untouched"
    );
    let both = dir.join("x.json");
    let o = evaluate(
        &p,
        &run,
        &[
            "--carla-json",
            both.to_str().unwrap(),
            "--leaderboard",
            both.to_str().unwrap(),
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("names the same file"), "{}", stderr(&o));
}

#[cfg(unix)]
#[test]
fn a_symlinked_output_keeps_its_link_and_devices_are_refused_before_the_run() {
    let dir = scratch("files-links");
    let p = protocol(&dir);
    let board = dir.join("shared-board.csv");
    let link = dir.join("board.csv");
    std::os::unix::fs::symlink("shared-board.csv", &link).unwrap();
    let o = evaluate(
        &p,
        &dir.join("run"),
        &["--leaderboard", link.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink(),
        "the link stays a link"
    );
    let rows = std::fs::read_to_string(&board).unwrap();
    assert_eq!(rows.lines().count(), 2, "the row went to the file it names");
    // A device (or a folder) at an output path: refused before any episode runs.
    for target in ["/dev/null", dir.to_str().unwrap()] {
        let run = dir.join("run-device");
        let o = evaluate(&p, &run, &["--carla-json", target]);
        assert_eq!(o.status.code(), Some(2), "{target}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("roadtest replaces only regular files"),
            "{target}: {}",
            stderr(&o)
        );
        assert!(!run.join("episodes.csv").exists(), "nothing ran");
    }
}

#[cfg(unix)]
#[test]
fn devices_and_folders_are_not_read() {
    let dir = scratch("files-devices");
    for args in [
        vec!["evaluate", "--protocol", "/dev/zero", "--policy", "expert"],
        vec![
            "evaluate",
            "--protocol",
            "recovery",
            "--policy",
            "/dev/zero",
        ],
        vec![
            "evaluate",
            "--protocol",
            "recovery",
            "--policy",
            "expert",
            "--vehicle",
            "/dev/zero",
        ],
        vec!["leaderboard", "--file", "/dev/zero"],
    ] {
        let o = roadtest(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let text = stderr(&o);
        assert!(
            text.contains("/dev/zero") && text.contains("it is a device"),
            "{args:?}: {text}"
        );
        // The reason is said once, not once per layer of the error.
        assert_eq!(text.matches("it is a device").count(), 1, "{text}");
    }
    let o = roadtest(&["leaderboard", "--file", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("a folder"), "{}", stderr(&o));
}

#[test]
fn an_edited_or_deleted_cached_builtin_is_written_again() {
    let cache = scratch("files-cache");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_roadtest"))
            .args(args)
            .env("XDG_CACHE_HOME", &cache)
            .output()
            .unwrap()
    };
    let o = run(&["towns", "list"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let root = std::fs::read_dir(cache.join("roadtest"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("builtin-")
        })
        .expect("the built-ins are cached");
    let town = root.join("scenarios/towns/town-a.xodr");
    let original = std::fs::read(&town).unwrap();
    std::fs::write(&town, b"<OpenDRIVE/>").unwrap();
    std::fs::remove_file(root.join("scenarios/protocols/recovery.toml")).unwrap();
    let o = run(&["towns", "list"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stderr(&o);
    assert!(
        text.contains("notice:") && text.contains("2 cached file(s)"),
        "{text}"
    );
    assert_eq!(text.lines().filter(|l| l.contains("notice:")).count(), 1);
    assert_eq!(std::fs::read(&town).unwrap(), original);
    assert!(root.join("scenarios/protocols/recovery.toml").is_file());
    // Whole again: no notice the next time.
    let o = run(&["towns", "list"]);
    assert!(!stderr(&o).contains("notice:"), "{}", stderr(&o));
}
