//! The CI lane end to end: a policy degraded on purpose (`evaluate --degrade`) is
//! recorded, verified and kept apart from the policy as it is; `roadtest lane` cuts the
//! episodes a pool disagrees on; the committed lane (`scenarios/protocols/ci.toml`)
//! reproduces its committed baseline (`results/ci-bundled`) byte for byte whatever the
//! jobs and shards, and passes the gate CI applies.

mod common;

use std::path::Path;

use common::{data, evaluate_expert, roadtest, scratch, stderr, stdout};

fn expert(out: &Path, extra: &[&str]) -> std::process::Output {
    evaluate_expert(&data("mini-routes.toml"), out, extra)
}

/// `roadtest lane` cutting `protocol` with one pool run, 3 episodes, to `out`.
fn lane(protocol: &Path, base: &Path, pool: &Path, out: &Path) -> std::process::Output {
    roadtest(&[
        "lane",
        "--protocol",
        protocol.to_str().unwrap(),
        "--baseline",
        base.to_str().unwrap(),
        "--pool",
        pool.to_str().unwrap(),
        "--episodes",
        "3",
        "--name",
        "mini-lane",
        "--out",
        out.to_str().unwrap(),
    ])
}

fn column(run: &Path, name: &str) -> Vec<String> {
    let mut r = csv::Reader::from_path(run.join("episodes.csv")).unwrap();
    let at = r.headers().unwrap().iter().position(|h| h == name).unwrap();
    r.records()
        .map(|row| row.unwrap()[at].to_string())
        .collect()
}

#[test]
fn a_degraded_policy_is_recorded_verified_and_kept_apart() {
    let dir = scratch("lane-degrade");
    let (plain, noisy, lagged) = (dir.join("plain"), dir.join("noisy"), dir.join("lagged"));
    for (out, extra) in [
        (&plain, vec!["--shard", "0/2"]),
        (
            &noisy,
            vec!["--shard", "0/2", "--degrade", "steer_noise_std=0.3,seed=2"],
        ),
        (&lagged, vec!["--shard", "1/2", "--degrade", "lag_steps=10"]),
    ] {
        let o = expert(out, &extra);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let toml = std::fs::read_to_string(noisy.join("run.toml")).unwrap();
    assert!(
        toml.contains("degrade = \"steer_noise_std=0.3,lag_steps=0,seed=2\"")
            && toml.contains("name = \"expert (steer_noise_std=0.3,lag_steps=0,seed=2)\""),
        "{toml}"
    );
    assert!(
        !std::fs::read_to_string(plain.join("run.toml"))
            .unwrap()
            .contains("degrade")
    );
    // The noise drives the car elsewhere.
    assert_ne!(column(&plain, "progress_m"), column(&noisy, "progress_m"));
    // verify re-makes the degraded run, noise and all.
    let o = roadtest(&["verify", noisy.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    // A degraded shard does not merge with one of the policy as it is.
    let o = roadtest(&[
        "merge",
        "--out",
        dir.join("m").to_str().unwrap(),
        plain.to_str().unwrap(),
        lagged.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("degrade (none vs steer_noise_std=0,lag_steps=10,seed=0)"),
        "{}",
        stderr(&o)
    );
    // A bad spec is refused before anything runs, naming the key.
    let o = expert(&dir.join("bad"), &["--degrade", "steer_gain=2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("steer_gain"), "{}", stderr(&o));
}

#[test]
fn lane_cuts_the_episodes_the_pool_disagrees_on() {
    let dir = scratch("lane-cut");
    let (base, worse) = (dir.join("base"), dir.join("worse"));
    assert!(expert(&base, &[]).status.success());
    // Half a second late on every command: the expert leaves its lane.
    let o = expert(&worse, &["--degrade", "lag_steps=10"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cut = dir.join("lane.toml");
    let protocol = std::path::PathBuf::from(data("mini-routes.toml"));
    let o = lane(&protocol, &base, &worse, &cut);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&cut).unwrap();
    assert!(
        text.contains("name = \"mini-lane\"") && text.contains("[select]"),
        "{text}"
    );
    // The lane holds the episodes whose success differs, at most 3, and runs them.
    let ok = |run: &Path| {
        column(run, "route_completion")
            .iter()
            .zip(column(run, "interventions"))
            .map(|(c, i)| c == "1.000000" && i == "0")
            .collect::<Vec<bool>>()
    };
    let differ: Vec<usize> = (ok(&base).iter().zip(ok(&worse)))
        .enumerate()
        .filter(|(_, (a, b))| **a != *b)
        .map(|(i, _)| i)
        .collect();
    assert!(!differ.is_empty(), "the lag changes some outcome");
    let kept = differ.len().min(3);
    let run = dir.join("lane-run");
    let o = roadtest(&[
        "evaluate",
        "--protocol",
        cut.to_str().unwrap(),
        "--policy",
        "expert",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(column(&run, "episode").len(), kept);
    let routes_seeds = |r: &Path| {
        column(r, "town")
            .into_iter()
            .zip(column(r, "route"))
            .zip(column(r, "seed"))
            .collect::<Vec<_>>()
    };
    let all = routes_seeds(&base);
    let want: Vec<_> = differ[..kept].iter().map(|&i| all[i].clone()).collect();
    assert_eq!(routes_seeds(&run), want);
    // A pool that agrees with the baseline everywhere gives no lane.
    let o = lane(&protocol, &base, &base, &dir.join("none.toml"));
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("tells the pool apart"),
        "{}",
        stderr(&o)
    );
    // Nor is a lane written over what it reads.
    let copy = dir.join("suite.toml");
    std::fs::copy(&protocol, &copy).unwrap();
    let o = lane(&copy, &base, &worse, &copy);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("that is the suite protocol"),
        "{}",
        stderr(&o)
    );
}

/// The lane's rows of shard `i/n` in `results/ci-bundled/episodes.csv`, with the header.
fn committed_shard(i: usize, n: usize) -> String {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("results/ci-bundled/episodes.csv"),
    )
    .unwrap();
    let mut lines = text.lines();
    let mut out = format!("{}\n", lines.next().unwrap());
    for line in lines {
        let index: usize = line.split(',').next().unwrap().parse().unwrap();
        if index % n == i {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// The bundled policy on the CI lane as `.ci/lane` drives it (tract, exact kernels: an
/// `ORT_DYLIB_PATH` in the environment changes nothing), `--shard` and `--jobs` as given;
/// its `episodes.csv`.
fn ci_lane(out: &Path, jobs: &str, shard: &str) -> String {
    let o = roadtest(&[
        "evaluate",
        "--protocol",
        "ci",
        "--engine",
        "tract",
        "--kernels",
        "exact",
        "--jobs",
        jobs,
        "--shard",
        shard,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::read_to_string(out.join("episodes.csv")).unwrap()
}

#[test]
fn the_ci_lane_reproduces_its_committed_baseline_whatever_the_jobs() {
    let dir = scratch("lane-ci");
    for jobs in ["1", "2"] {
        assert_eq!(
            ci_lane(&dir.join(format!("jobs-{jobs}")), jobs, "1/4"),
            committed_shard(1, 4),
            "--jobs {jobs}: the lane's episodes differ from results/ci-bundled"
        );
    }
}

/// The flake check: the whole lane, 20 times, each run byte-identical to the committed
/// baseline and passing the gate (about 25 s a run with a release build on 2 cores;
/// `cargo test --release --test lane -- --ignored`).
#[test]
#[ignore]
fn the_ci_lane_is_identical_over_twenty_reruns() {
    let dir = scratch("lane-twenty");
    let committed = committed_shard(0, 1);
    for k in 0..20 {
        let out = dir.join(format!("run-{k}"));
        let jobs = if k % 2 == 0 { "2" } else { "1" };
        assert_eq!(ci_lane(&out, jobs, "0/1"), committed, "rerun {k}");
        let o = roadtest(&[
            "compare",
            "results/ci-bundled",
            out.to_str().unwrap(),
            "--max-regression",
            "recovery_rate=0.05",
        ]);
        assert_eq!(o.status.code(), Some(0), "rerun {k}: {}", stderr(&o));
        let _ = std::fs::remove_dir_all(&out);
    }
}
