//! End-to-end tests of `roadtest evaluate`, `merge` and `leaderboard`: byte-identical
//! results across --jobs and shard/merge, resume after a kill, clear errors for bad
//! input, and exit codes for CI thresholds.

mod common;

use common::{data, example, roadtest, scratch};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn ok(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "exit {:?}: {stderr}",
        out.status.code()
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn evaluate(protocol: &str, out: &Path, extra: &[&str]) -> Output {
    common::evaluate_expert(protocol, out, extra)
}

/// Finished episode files (an interrupted write leaves a hidden temporary file).
fn finished(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
                .count()
        })
        .unwrap_or(0)
}

fn read(dir: &Path, file: &str) -> Vec<u8> {
    std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{}/{file}: {e}", dir.display()))
}

const OUTPUTS: &[&str] = &["episodes.csv", "summary.csv"];
const RECOVERY_OUTPUTS: &[&str] = &[
    "episodes.csv",
    "summary.csv",
    "recovery.csv",
    "recovery.png",
    "recovery.svg",
    "recovery_curve.png",
    "recovery_curve.svg",
    "time_to_recover.png",
    "time_to_recover.svg",
];

#[test]
fn results_are_byte_identical_across_jobs_and_shards() {
    let root = scratch("eval-determinism");
    for (protocol, files) in [
        (data("mini-routes.toml"), OUTPUTS),
        (data("mini-recovery.toml"), RECOVERY_OUTPUTS),
        (data("mini-traffic.toml"), OUTPUTS),
    ] {
        let (one, two) = (root.join("jobs1"), root.join("jobs2"));
        let (s0, s1, merged) = (root.join("s0"), root.join("s1"), root.join("merged"));
        for d in [&one, &two, &s0, &s1, &merged] {
            let _ = std::fs::remove_dir_all(d);
        }
        let stdout = ok(&evaluate(&protocol, &one, &["--jobs", "1"]));
        assert!(
            stdout.contains("all") || stdout.contains("recovery rate"),
            "{stdout}"
        );
        ok(&evaluate(&protocol, &two, &["--jobs", "2"]));
        ok(&evaluate(&protocol, &s0, &["--shard", "0/2"]));
        ok(&evaluate(
            &protocol,
            &s1,
            &["--shard", "1/2", "--jobs", "1"],
        ));
        ok(&roadtest(&[
            "merge",
            "--out",
            merged.to_str().unwrap(),
            s0.to_str().unwrap(),
            s1.to_str().unwrap(),
        ]));
        // A shard given twice: the message names the episode and both directories.
        let twice = roadtest(&[
            "merge",
            "--out",
            root.join("twice").to_str().unwrap(),
            s0.to_str().unwrap(),
            s0.to_str().unwrap(),
            s1.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&twice.stderr);
        assert_eq!(twice.status.code(), Some(2), "{err}");
        assert!(
            err.contains("more than one shard (first: episode 0 in ")
                && err.matches(s0.to_str().unwrap()).count() >= 2,
            "{err}"
        );
        for f in files {
            let reference = read(&one, f);
            assert!(
                reference == read(&two, f),
                "{protocol}: {f} differs between --jobs 1 and 2"
            );
            assert!(
                reference == read(&merged, f),
                "{protocol}: {f} differs after shard + merge"
            );
        }
        let shard0 = String::from_utf8(read(&s0, "episodes.csv")).unwrap();
        assert!(
            shard0.lines().count() > 1
                && shard0.lines().count()
                    < String::from_utf8(read(&one, "episodes.csv"))
                        .unwrap()
                        .lines()
                        .count()
        );
    }
}

#[test]
fn a_killed_run_resumes_to_the_same_files() {
    let root = scratch("eval-resume");
    let (full, killed) = (root.join("full"), root.join("killed"));
    let protocol = "in-distribution";
    // 26 routes x 1 seed in each of two towns.
    let total = 52;
    ok(&evaluate(protocol, &full, &["--jobs", "2"]));
    let mut child = Command::new(env!("CARGO_BIN_EXE_roadtest"))
        .args([
            "evaluate",
            "--protocol",
            protocol,
            "--policy",
            "expert",
            "--jobs",
            "1",
            "--out",
            killed.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    let episodes = killed.join("episodes");
    loop {
        let n = finished(&episodes);
        if n >= 3 || t.elapsed() > Duration::from_secs(60) {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "the run was killed before it finished");
    let left = finished(&episodes);
    assert!(
        left >= 3 && left < total,
        "{left} episode files after the kill"
    );
    assert!(!killed.join("summary.csv").exists());
    // Without --resume the directory is refused; with it, only missing episodes run.
    let refused = evaluate(protocol, &killed, &[]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--resume"));
    let resumed = roadtest(&[
        "evaluate",
        "--protocol",
        protocol,
        "--policy",
        "expert",
        "--resume",
        "--out",
        killed.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&resumed.stderr).into_owned();
    ok(&resumed);
    assert!(
        stderr.contains(&format!("{} to run", total - left)),
        "{stderr}"
    );
    for f in OUTPUTS {
        assert!(
            read(&full, f) == read(&killed, f),
            "{f} differs after resume"
        );
    }
}

#[test]
fn bad_protocols_towns_and_policies_are_clear_errors() {
    let root = scratch("eval-bad");
    let write = |name: &str, text: &str| {
        let p = root.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let base = std::fs::read_to_string(data("mini-routes.toml")).unwrap();
    let cases = [
        (
            write(
                "unknown-key.toml",
                &base.replace("[routes]", "speed = 3\n[routes]"),
            ),
            vec!["unknown-key.toml", "unknown field `speed`"],
        ),
        (
            write(
                "no-seeds.toml",
                &base.replace("seeds = [0, 1]", "seeds = []"),
            ),
            vec!["no-seeds.toml", "protocol.seeds"],
        ),
        (
            write("bad-town.toml", &base.replace("\"town-b\"", "\"town-z\"")),
            vec!["town-z", "built-in: town-a"],
        ),
        (
            write(
                "bad-kind.toml",
                &base.replace("kind = \"routes\"", "kind = \"laps\""),
            ),
            vec!["bad-kind.toml", "laps"],
        ),
        (
            write(
                "bad-traffic.toml",
                &format!("{base}\n[traffic]\ndensity_per_km = -2.0\nreactive = true\n"),
            ),
            vec!["bad-traffic.toml", "traffic.density_per_km", "cars per km"],
        ),
        (
            write(
                "bad-traffic-vehicle.toml",
                &format!(
                    "{base}\n[traffic]\ndensity_per_km = 2.0\nreactive = true\n[traffic.vehicle]\ntime_headway_s = 0.0\n"
                ),
            ),
            vec!["traffic.vehicle.time_headway_s", "positive"],
        ),
        (
            "no-such-protocol".to_string(),
            vec![
                "no-such-protocol.toml",
                "built-in protocols: ci, free-drive, in-distribution",
            ],
        ),
    ];
    for (protocol, needles) in cases {
        let out = evaluate(&protocol, &root.join("out"), &[]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{protocol}: {stderr}");
        for n in needles {
            assert!(
                stderr.contains(n),
                "{protocol}: {n:?} missing from: {stderr}"
            );
        }
        assert!(!stderr.contains("panicked"));
    }
    let out = roadtest(&[
        "evaluate",
        "--protocol",
        &data("mini-routes.toml"),
        "--policy",
        "nonesuch",
        "--out",
        root.join("o2").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nonesuch"));
}

#[test]
fn gates_set_the_exit_code_and_the_leaderboard_and_compare_read_runs() {
    let root = scratch("eval-ci");
    let board = root.join("leaderboard.csv");
    let b = board.to_str().unwrap();
    let pass = evaluate(
        &data("mini-routes.toml"),
        &root.join("a"),
        &["--fail-under", "route_completion=0.9", "--leaderboard", b],
    );
    ok(&pass);
    let fail = evaluate(
        &data("mini-routes.toml"),
        &root.join("b"),
        &["--fail-under", "driving_score=1.5"],
    );
    assert_eq!(
        fail.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&fail.stderr)
    );
    assert!(String::from_utf8_lossy(&fail.stderr).contains("driving_score"));
    let unknown = evaluate(
        &data("mini-routes.toml"),
        &root.join("c"),
        &["--fail-under", "speed=1"],
    );
    assert_eq!(unknown.status.code(), Some(2));
    // Gates with a direction: an upper bound on a rate, on the point and on the bound.
    let upper = evaluate(
        &data("mini-routes.toml"),
        &root.join("e"),
        &[
            "--require",
            "collisions_per_km<=0",
            "--require",
            "route_completion>=0.5",
        ],
    );
    let said = String::from_utf8_lossy(&upper.stderr).to_string();
    assert!(
        upper.status.success() && said.contains("gate collisions_per_km<=0: point 0.0000"),
        "{said}"
    );
    let bound = evaluate(
        &data("mini-routes.toml"),
        &root.join("f"),
        &["--require", "collisions_per_km<=0", "--gate-on", "bound"],
    );
    let said = String::from_utf8_lossy(&bound.stderr).to_string();
    assert_eq!(
        bound.status.code(),
        Some(1),
        "no collision, but the interval reaches above 0: {said}"
    );
    assert!(
        said.contains("upper bound") && said.contains("FAILED"),
        "{said}"
    );
    let bad = evaluate(
        &data("mini-routes.toml"),
        &root.join("g"),
        &["--require", "collisions_per_km=<0.1"],
    );
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("\"collisions_per_km=<0.1\""));
    ok(&evaluate(
        &data("mini-recovery.toml"),
        &root.join("d"),
        &["--leaderboard", b],
    ));
    let text = std::fs::read_to_string(&board).unwrap();
    assert_eq!(text.lines().count(), 3, "{text}");
    let shown = ok(&roadtest(&["leaderboard", "--file", b]));
    assert!(
        shown.contains("(current; ranked by driving score)")
            && shown.contains("(current; ranked by recovery rate)")
            && shown.contains("mini-routes, protocol "),
        "{shown}"
    );
    let md = ok(&roadtest(&["leaderboard", "--file", b, "--format", "md"]));
    assert!(
        md.contains("### mini-recovery — protocol `") && md.contains("|---:|"),
        "{md}"
    );
    // A run compared with itself: every difference 0, exit 0; with a run of another
    // protocol: refused.
    let (a, e) = (root.join("a"), root.join("e"));
    let same = ok(&roadtest(&[
        "compare",
        a.to_str().unwrap(),
        e.to_str().unwrap(),
        "--max-regression",
        "route_completion=0",
    ]));
    assert!(
        same.contains("route_completion") && same.contains("+0.000 [+0.000, +0.000]"),
        "{same}"
    );
    assert!(
        !same.contains("+0.001") && !same.contains("-0.001"),
        "{same}"
    );
    let other = roadtest(&[
        "compare",
        a.to_str().unwrap(),
        root.join("d").to_str().unwrap(),
    ]);
    assert_eq!(other.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&other.stderr).contains("only runs of the same protocol"));
    let run = std::fs::read_to_string(root.join("a/run.toml")).unwrap();
    for key in [
        "suite_version",
        "git_revision",
        "sha256",
        "engine = \"builtin\"",
        "seeds = [0, 1]",
    ] {
        assert!(run.contains(key), "run.toml lacks {key}:\n{run}");
    }
    // The revision is the one the binary was built from (this checkout's HEAD, as the
    // build and this test see the same one), whatever the working directory.
    let head = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    if let Some(head) = head {
        assert!(
            run.contains(&format!("git_revision = \"{head}")),
            "run.toml does not name HEAD {head}:\n{run}"
        );
    }
}

/// `mini-routes.toml` with `[limits] step_s = STEP_S`, written to `dir/limited.toml`.
fn with_step_limit(dir: &Path, step_s: &str) -> PathBuf {
    let limited = dir.join("limited.toml");
    let text = std::fs::read_to_string(data("mini-routes.toml")).unwrap();
    std::fs::write(&limited, format!("{text}\n[limits]\nstep_s = {step_s}\n")).unwrap();
    limited
}

#[test]
fn an_onnx_policy_runs_and_a_nan_policy_fails_its_episodes_not_the_run() {
    let root = scratch("eval-onnx");
    let run = |policy: &str, out: &str| {
        roadtest(&[
            "evaluate",
            "--protocol",
            &data("mini-routes.toml"),
            "--policy",
            &example(policy),
            "--engine",
            "tract",
            "--out",
            root.join(out).to_str().unwrap(),
        ])
    };
    let stdout = ok(&run("tiny.onnx", "tiny"));
    assert!(stdout.contains("all"), "{stdout}");
    let run_toml = std::fs::read_to_string(root.join("tiny/run.toml")).unwrap();
    assert!(
        run_toml.contains("engine = \"tract\"") && run_toml.contains("name = \"tiny\""),
        "{run_toml}"
    );
    let episodes = String::from_utf8(read(&root.join("tiny"), "episodes.csv")).unwrap();
    assert!(!episodes.contains("policy-failure"), "{episodes}");
    let stdout = ok(&run("tiny_nan.onnx", "nan"));
    assert!(
        stdout.contains("8 episodes ended in a policy failure"),
        "{stdout}"
    );
    let episodes = String::from_utf8(read(&root.join("nan"), "episodes.csv")).unwrap();
    assert_eq!(
        episodes.matches("non-finite action").count(),
        8,
        "{episodes}"
    );
    // A real ONNX model under a step limit it cannot meet (1 us): every episode ends as
    // a policy failure naming the limit, and the run finishes with exit 0.
    let limited = with_step_limit(&root, "0.000001");
    let t0 = Instant::now();
    let out = roadtest(&[
        "evaluate",
        "--protocol",
        limited.to_str().unwrap(),
        "--policy",
        &example("tiny.onnx"),
        "--engine",
        "tract",
        "--out",
        root.join("limited").to_str().unwrap(),
    ]);
    let stdout = ok(&out);
    assert!(
        t0.elapsed() < Duration::from_secs(120),
        "{:?}",
        t0.elapsed()
    );
    assert!(
        stdout.contains("8 episodes ended in a policy failure"),
        "{stdout}"
    );
    let episodes = String::from_utf8(read(&root.join("limited"), "episodes.csv")).unwrap();
    assert_eq!(
        episodes
            .matches("longer than the step limit of 0.000001 s (limits.step_s)")
            .count(),
        8,
        "{episodes}"
    );
    let bad = root.join("bad.onnx");
    std::fs::write(&bad, b"\x08\x07garbage").unwrap();
    let out = roadtest(&[
        "evaluate",
        "--protocol",
        &data("mini-routes.toml"),
        "--policy",
        bad.to_str().unwrap(),
        "--out",
        root.join("bad").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("bad.onnx") && !stderr.contains("panicked"),
        "{stderr}"
    );
}

/// A model that never returns (an ONNX Loop of 10^15 iterations) on ONNX Runtime: each
/// call is stopped at the step limit, every episode is a policy failure naming it, and
/// the run ends. Skips where ONNX Runtime is not installed (`.ci/run` installs it).
#[test]
fn a_model_that_never_returns_is_stopped_at_the_step_limit() {
    if std::env::var_os("ORT_DYLIB_PATH").is_none() {
        eprintln!("skipped: ORT_DYLIB_PATH is not set (tract does not run ONNX Loop)");
        return;
    }
    let root = scratch("eval-hang");
    let limited = with_step_limit(&root, "0.5");
    let t0 = Instant::now();
    let out = roadtest(&[
        "evaluate",
        "--protocol",
        limited.to_str().unwrap(),
        "--policy",
        &example("hang.onnx"),
        "--engine",
        "onnxruntime",
        "--jobs",
        "2",
        "--out",
        root.join("run").to_str().unwrap(),
    ]);
    let stdout = ok(&out);
    let episodes = String::from_utf8(read(&root.join("run"), "episodes.csv")).unwrap();
    let stopped = episodes
        .matches("longer than the step limit of 0.5 s (limits.step_s); the policy was stopped")
        .count();
    assert_eq!(stopped, 8, "{stdout}\n{episodes}");
    // 8 calls of 0.5 s on 2 workers: about 2 s, far from forever.
    assert!(t0.elapsed() < Duration::from_secs(60), "{:?}", t0.elapsed());
}
