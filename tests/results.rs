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
    let mut runs: Vec<PathBuf> = std::fs::read_dir(root().join("results"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("episodes.csv").is_file())
        .collect();
    runs.sort();
    assert!(runs.len() >= 8, "the reference runs are committed");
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
                carla_json(&records) == read("carla.json"),
                "{name}: carla.json"
            );
        }
    }
}
