//! The `roadtest` commands a study's cell runs, as argument lists: what the study file
//! means, stated once here; the CLI starts them as child processes and stops at the first
//! that fails. Each resumes what a killed study left (`--resume`), so re-running a study
//! runs only what is missing.

use std::path::Path;

use super::plan::{Cell, CollectionSpec, Study};

/// Arguments shared by a run's commands.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Shared<'a> {
    /// `--jobs`, when the study run was given one.
    pub jobs: Option<usize>,
    /// `--engine` for evaluation.
    pub engine: &'a str,
}

fn strings<const N: usize>(args: [&str; N]) -> Vec<String> {
    args.map(String::from).to_vec()
}

fn path(p: &Path) -> String {
    p.display().to_string()
}

/// The `collect` commands that make collection `spec` in `dir`: the route generator's,
/// then (when the spec asks for them) the recovery-route captures into the same folder.
pub fn collect(spec: &CollectionSpec, dir: &Path, shared: &Shared) -> Vec<Vec<String>> {
    let mut common = Vec::new();
    let mut flag = |name: &str, value: Option<String>| {
        if let Some(v) = value {
            common.extend([name.to_string(), v]);
        }
    };
    flag("--towns", spec.towns.as_ref().map(|t| t.join(",")));
    flag("--seed", spec.seed.map(|s| s.to_string()));
    flag("--max-spawns", spec.max_spawns.map(|m| m.to_string()));
    flag("--retries", spec.retries.map(|r| r.to_string()));
    flag("--jobs", shared.jobs.map(|j| j.to_string()));
    let mut routes = strings(["collect", "--out", &path(dir), "--resume"]);
    routes.extend(common.iter().cloned());
    if let Some(p) = spec.passes {
        routes.extend(["--passes".to_string(), p.to_string()]);
    }
    if let Some(f) = spec.frames {
        routes.extend(["--frames".to_string(), f.to_string()]);
    }
    if spec.start_jitter == Some(false) {
        routes.push("--no-start-jitter".into());
    }
    let mut commands = vec![routes];
    if let Some(n) = spec.recovery_offsets_per_base.filter(|&n| n > 0) {
        let mut recovery = strings([
            "collect",
            "--recovery",
            "--offsets-per-base",
            &n.to_string(),
            "--out",
            &path(dir),
            "--resume",
        ]);
        recovery.extend(common);
        commands.push(recovery);
    }
    commands
}

/// `train` for the cell in `dir` with its `config`, resumed from its last checkpoint and
/// exported into `dir/policy/`; `stop_after` stops it once that step's checkpoint exists.
pub fn train(dir: &Path, config: &Path, stop_after: Option<usize>) -> Vec<String> {
    let mut args = strings([
        "train",
        "--config",
        &path(config),
        "--out",
        &path(&dir.join("train")),
        "--resume",
        "--export",
        &path(&dir.join("policy")),
    ]);
    if let Some(s) = stop_after {
        args.extend(["--stop-after-step".to_string(), s.to_string()]);
    }
    args
}

/// `evaluate` of `policy` on `protocol` into `run_dir`, resuming the run a killed study
/// left there (only its missing episodes run).
pub fn evaluate(run_dir: &Path, protocol: &str, policy: &Path, shared: &Shared) -> Vec<String> {
    let mut args = strings([
        "evaluate",
        "--protocol",
        protocol,
        "--policy",
        &path(policy),
        "--engine",
        shared.engine,
        "--out",
        &path(run_dir),
    ]);
    if run_dir.join(crate::eval::run::rundir::RUN_FILE).exists() {
        args.push("--resume".into());
    }
    if let Some(j) = shared.jobs {
        args.extend(["--jobs".to_string(), j.to_string()]);
    }
    args
}

/// The key of a cell's full settings: SHA-256 over its collection, input set, exact
/// minutes, training seed and the training config it runs (which holds the dataset's
/// path). Two cells share it only if they would train the same model; `cell.toml`
/// records it, and a folder holding another key is never taken as this cell done.
pub fn settings_sha256(cell: &Cell, config_text: &str) -> String {
    let minutes = cell
        .minutes
        .map_or("all".to_string(), |m| format!("{:016x}", m.to_bits()));
    let parts = [
        cell.collection.as_str(),
        cell.inputs.as_deref().unwrap_or(""),
        &minutes,
        &cell.training_seed.to_string(),
        config_text,
    ];
    let mut bytes = Vec::new();
    for p in parts {
        bytes.extend((p.len() as u64).to_le_bytes());
        bytes.extend(p.as_bytes());
    }
    crate::fsutil::sha256_hex(&bytes)
}

/// The `settings_sha256` a `cell.toml` records (None: a cell from before the key).
pub fn recorded_settings(marker_text: &str) -> Option<String> {
    let table: toml::Table = marker_text.parse().ok()?;
    Some(table.get("settings_sha256")?.as_str()?.to_string())
}

/// A finished cell's `cell.toml`: what it was, its settings key ([`settings_sha256`]),
/// where its data came from, how its model was made (`model`), how long it took and the
/// code that ran it.
pub fn cell_marker(
    study: &Study,
    cell: &Cell,
    settings_sha256: &str,
    dataset: &Path,
    model: &str,
    seconds: f64,
    git_revision: &str,
) -> String {
    let q = crate::fsutil::toml_string;
    format!(
        "# A finished cell of study {} (written by roadtest study run).\nname = {}\nindex = {}\nsetting = {}\nsettings_sha256 = {}\ncollection = {}\ninputs = {}\nminutes = {}\ntraining_seed = {}\ndataset = {}\nmodel = {}\nseconds = {:.0}\ngit_revision = {}\n",
        study.file.study.name.replace('\n', " "),
        q(&cell.name),
        cell.index,
        q(&cell.setting()),
        q(settings_sha256),
        q(&cell.collection),
        q(&cell.inputs.clone().unwrap_or_default()),
        cell.minutes
            .map_or("\"all\"".to_string(), |m| m.to_string()),
        cell.training_seed,
        q(&dataset.display().to_string()),
        q(model),
        seconds,
        q(git_revision),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_collection_spec_is_the_collect_commands_a_user_would_type() {
        let spec = CollectionSpec {
            towns: Some(vec!["town-a".into(), "town-c".into()]),
            seed: Some(7),
            passes: Some(2),
            start_jitter: Some(false),
            recovery_offsets_per_base: Some(3),
            ..CollectionSpec::default()
        };
        let shared = Shared {
            jobs: Some(2),
            engine: "tract",
        };
        let commands = collect(&spec, Path::new("c/demos"), &shared);
        assert_eq!(
            commands[0].join(" "),
            "collect --out c/demos --resume --towns town-a,town-c --seed 7 --jobs 2 --passes 2 --no-start-jitter"
        );
        assert_eq!(
            commands[1].join(" "),
            "collect --recovery --offsets-per-base 3 --out c/demos --resume --towns town-a,town-c --seed 7 --jobs 2"
        );
        let plain = collect(
            &CollectionSpec::default(),
            Path::new("d"),
            &Shared::default(),
        );
        assert_eq!(plain, vec![strings(["collect", "--out", "d", "--resume"])]);
    }

    #[test]
    fn train_and_evaluate_resume_what_a_killed_study_left() {
        assert_eq!(
            train(
                Path::new("cells/x"),
                Path::new("cells/x/train.toml"),
                Some(5)
            )
            .join(" "),
            "train --config cells/x/train.toml --out cells/x/train --resume --export cells/x/policy --stop-after-step 5"
        );
        let dir = std::env::temp_dir().join(format!("roadtest-commands-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let shared = Shared {
            jobs: None,
            engine: "auto",
        };
        let policy = Path::new("p/policy.toml");
        let fresh = evaluate(&dir, "recovery", policy, &shared);
        assert!(!fresh.contains(&"--resume".to_string()), "{fresh:?}");
        std::fs::write(dir.join(crate::eval::run::rundir::RUN_FILE), "").unwrap();
        let again = evaluate(&dir, "recovery", policy, &shared);
        assert_eq!(again.last().map(String::as_str), Some("--resume"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn settings_keys_tell_apart_what_names_do_not() {
        let cell = Cell {
            index: 0,
            name: "demo-all-s0".into(),
            collection: "demo".into(),
            inputs: None,
            minutes: Some(30.0),
            training_seed: 0,
        };
        let key = settings_sha256(&cell, "cfg");
        assert_eq!(
            key,
            settings_sha256(&cell, "cfg"),
            "a key is a function of the settings"
        );
        for other in [
            Cell {
                minutes: Some(30.0000001),
                ..cell.clone()
            },
            Cell {
                minutes: None,
                ..cell.clone()
            },
            Cell {
                inputs: Some("rgb".into()),
                ..cell.clone()
            },
            Cell {
                collection: "demo-rgb".into(),
                inputs: None,
                ..cell.clone()
            },
            Cell {
                training_seed: 1,
                ..cell.clone()
            },
        ] {
            assert_ne!(settings_sha256(&other, "cfg"), key, "{other:?}");
        }
        assert_ne!(
            settings_sha256(&cell, "cfg2"),
            key,
            "another training config"
        );
        let marker = format!("name = \"x\"\nsettings_sha256 = \"{key}\"\n");
        assert_eq!(recorded_settings(&marker), Some(key));
        assert_eq!(
            recorded_settings("name = \"x\"\n"),
            None,
            "a cell from before the key"
        );
    }
}
