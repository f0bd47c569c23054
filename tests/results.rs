//! The committed reference runs under `results/` re-derive byte for byte from their own
//! `episodes.csv`: reading the rows and writing every output again gives the same
//! `episodes.csv`, `summary.csv`, `recovery.csv` and `carla.json`. This pins the output
//! layer (records, metrics, intervals, formatting) to what the published runs say.

use std::path::{Path, PathBuf};

use bench_core::eval::{Protocol, RunReport, carla_json, parse_episodes_csv};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The protocol a run names in its `run.toml`, from `scenarios/protocols/`.
fn protocol_of(run: &Path) -> Protocol {
    let text = std::fs::read_to_string(run.join("run.toml")).unwrap();
    let t: toml::Table = text.parse().unwrap();
    let file = t["protocol"]["file"].as_str().unwrap();
    let name = Path::new(file).file_name().unwrap();
    let path = root().join("scenarios/protocols").join(name);
    Protocol::from_toml(
        &path.display().to_string(),
        &std::fs::read_to_string(&path).unwrap(),
    )
    .unwrap()
}

#[test]
fn every_reference_run_rederives_its_outputs_byte_for_byte() {
    // The reference runs, and the degraded ones the CI lane was cut from.
    let mut runs: Vec<PathBuf> = ["results", "results/lane-pool"]
        .iter()
        .flat_map(|dir| std::fs::read_dir(root().join(dir)).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("episodes.csv").is_file())
        .collect();
    runs.sort();
    assert!(runs.len() >= 8 + 4, "the reference runs are committed");
    for run in runs {
        let read = |f: &str| std::fs::read_to_string(run.join(f)).unwrap();
        let records = parse_episodes_csv(&read("episodes.csv"), "episodes.csv").unwrap();
        let report = RunReport::new(&protocol_of(&run), &records);
        let name = run.display();
        assert!(
            report.episodes_csv() == read("episodes.csv"),
            "{name}: episodes.csv"
        );
        assert!(
            report.summary_csv() == read("summary.csv"),
            "{name}: summary.csv"
        );
        if let Some(grid) = &report.recovery {
            assert!(grid.csv() == read("recovery.csv"), "{name}: recovery.csv");
        }
        if run.join("carla.json").is_file() {
            assert!(
                carla_json(&protocol_of(&run), &records) == read("carla.json"),
                "{name}: carla.json"
            );
        }
    }
}

/// CARLA's own `merge_statistics.py` re-derives the global record and values of every
/// committed `carla.json`. Needs a clone of carla-simulator/leaderboard in
/// `$CARLA_LEADERBOARD`, one of carla-simulator/scenario_runner in `$SCENARIO_RUNNER`,
/// python3 and `dictor`: `cargo test --test results -- --ignored`.
#[test]
#[ignore]
fn carla_merge_statistics_rederives_every_committed_carla_json() {
    let (Some(leaderboard), Some(runner)) = (
        std::env::var_os("CARLA_LEADERBOARD"),
        std::env::var_os("SCENARIO_RUNNER"),
    ) else {
        panic!("set CARLA_LEADERBOARD and SCENARIO_RUNNER to the two clones");
    };
    let leaderboard = PathBuf::from(leaderboard);
    let path = std::env::join_paths([leaderboard.clone(), PathBuf::from(runner)]).unwrap();
    let out = std::env::temp_dir().join(format!("roadtest-carla-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let mut checked = 0;
    for entry in std::fs::read_dir(root().join("results")).unwrap() {
        let file = entry.unwrap().path().join("carla.json");
        if !file.is_file() {
            continue;
        }
        let merged = out.join("merged.json");
        let status = std::process::Command::new("python3")
            .arg(leaderboard.join("scripts/merge_statistics.py"))
            .arg("-f")
            .arg(&file)
            .arg("-e")
            .arg(&merged)
            .env("PYTHONPATH", &path)
            .status()
            .unwrap();
        assert!(status.success(), "{}", file.display());
        // Compared as Python wrote it: the global record and the values, read by python.
        let same = std::process::Command::new("python3")
            .arg("-c")
            .arg("import json,sys; a, b = (json.load(open(f)) for f in sys.argv[1:]); g = lambda d: (d['_checkpoint']['global_record'], d['values'], d['labels'], d['entry_status']); sys.exit(g(a) != g(b))")
            .arg(&file)
            .arg(&merged)
            .status()
            .unwrap();
        assert!(
            same.success(),
            "{}: CARLA's global record differs",
            file.display()
        );
        checked += 1;
    }
    let _ = std::fs::remove_dir_all(&out);
    assert!(checked >= 8, "{checked} files");
}
