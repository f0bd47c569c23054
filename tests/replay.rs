//! Replay records end to end: kept for failed episodes by default (all with `--record
//! all`, none with `--record none`), read back by `roadtest replay`, and `--check` makes
//! the episode again and finds it step for step as recorded, or names the first step that
//! is not.

mod common;

use std::path::Path;

use common::{data, evaluate_expert, roadtest, scratch, stderr, stdout};

fn replays(run: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(run.join("replays"))
        .map(|d| {
            d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

#[test]
fn failed_episodes_keep_a_replay_that_re_makes_exactly() {
    let dir = scratch("replay-failed");
    let protocol = data("mini-routes.toml");
    let (plain, late, none) = (dir.join("plain"), dir.join("late"), dir.join("none"));
    assert!(evaluate_expert(&protocol, &plain, &[]).status.success());
    // Half a second late on every command: the expert leaves its lane and is put back.
    let o = evaluate_expert(&protocol, &late, &["--degrade", "lag_steps=10"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = evaluate_expert(
        &protocol,
        &none,
        &["--degrade", "lag_steps=10", "--record", "none"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // The expert runs out of time on some routes: those episodes, and only those, failed.
    let mut csv = csv::Reader::from_path(plain.join("episodes.csv")).unwrap();
    let at = csv
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == "outcome")
        .unwrap();
    let unfinished: Vec<String> = (csv.records().map(|r| r.unwrap()))
        .filter(|r| &r[at] != "completed")
        .map(|r| format!("{:06}.replay", r[0].parse::<usize>().unwrap()))
        .collect();
    assert_eq!(replays(&plain), unfinished);
    assert!(replays(&none).is_empty());
    let kept = replays(&late);
    assert!(!kept.is_empty(), "the late expert fails somewhere");
    let first: usize = kept[0].trim_end_matches(".replay").parse().unwrap();
    let run = late.to_str().unwrap();
    let episode = first.to_string();
    let o = roadtest(&["replay", run, "--episode", &episode]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("400 steps (20.00 s)") && stdout(&o).contains("left the driving lanes"),
        "{}",
        stdout(&o)
    );
    let o = roadtest(&["replay", run, "--episode", &episode, "--check"]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    assert!(
        stdout(&o).contains("all 400 steps exactly as recorded"),
        "{}",
        stdout(&o)
    );
    // Every kept replay at once.
    let o = roadtest(&["replay", run, "--check"]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    assert!(
        stdout(&o).contains(&format!("{} episodes: re-made", kept.len())) || kept.len() == 1,
        "{}",
        stdout(&o)
    );
    // Another episode's record in its place: the first step is named.
    if let Some(other) = kept.get(1) {
        std::fs::copy(
            late.join("replays").join(other),
            late.join("replays").join(&kept[0]),
        )
        .unwrap();
        let o = roadtest(&["replay", run, "--episode", &episode, "--check"]);
        assert_eq!(o.status.code(), Some(1), "{}{}", stdout(&o), stderr(&o));
        assert!(stdout(&o).contains("differs from step 0"), "{}", stdout(&o));
    }
    // An episode without a record (the expert completed route 0): how to keep one is said.
    let o = roadtest(&["replay", plain.to_str().unwrap(), "--episode", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--record all"), "{}", stderr(&o));
    // Not a record at all.
    std::fs::write(late.join("replays").join(&kept[0]), b"not a replay").unwrap();
    let o = roadtest(&["replay", run, "--episode", &episode]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("not a roadtest replay record"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_merged_run_keeps_its_shards_replays_and_can_be_made_again() {
    let dir = scratch("replay-merged");
    let protocol = data("mini-routes.toml");
    let shards: Vec<_> = (0..2).map(|i| dir.join(format!("s{i}"))).collect();
    for (i, s) in shards.iter().enumerate() {
        let shard = format!("{i}/2");
        let o = evaluate_expert(
            &protocol,
            s,
            &["--degrade", "lag_steps=10", "--shard", &shard],
        );
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let kept: usize = shards.iter().map(|s| replays(s).len()).sum();
    assert!(kept > 0, "the late expert fails somewhere");
    let all = dir.join("all");
    let o = roadtest(&[
        "merge",
        "--out",
        all.to_str().unwrap(),
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains(&format!("({kept} replays)")),
        "{}",
        stdout(&o)
    );
    assert_eq!(replays(&all).len(), kept);
    // The shards agree on their policy argument, so the merged run names it and is made
    // again as one run.
    let run_toml = std::fs::read_to_string(all.join("run.toml")).unwrap();
    assert!(run_toml.contains("spec = \"expert\""), "{run_toml}");
    let o = roadtest(&["replay", all.to_str().unwrap(), "--check"]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    let o = roadtest(&["verify", all.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
}
