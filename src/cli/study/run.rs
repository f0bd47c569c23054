//! Running a study's cells: the shared collections (made once, under a lock), then per
//! cell its training config, training (resumed from its last checkpoint), the export and
//! every protocol under every perturbation. Each step is this binary's own subcommand,
//! run as a child process, so a cell does exactly what a user typing the commands would
//! and a killed study leaves files those commands resume from. A cell is done when its
//! `cell.toml` exists; a re-run skips it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context as _, Result, bail};

use crate::cli::{BadInput, Context};
use bench_core::study::configs::collection_dir;
use bench_core::study::plan::{CELL_DONE, Cell, NO_PERTURB, Study, eval_label};
use bench_core::study::{commands, configs, reuse};

/// What a study run may be told beyond its file.
pub struct RunOptions {
    /// The study's folder.
    pub out: PathBuf,
    /// Worker threads for collection and evaluation.
    pub jobs: Option<usize>,
    /// ONNX engine for evaluation.
    pub engine: String,
    /// Stop the first training of this run once its checkpoint of this step is written.
    pub stop_after_step: Option<usize>,
    /// Copy a model another finished cell trained with the same config and dataset
    /// (`bench_core::study::reuse`) instead of training it again.
    pub reuse: bool,
}

impl RunOptions {
    fn shared(&self) -> commands::Shared<'_> {
        commands::Shared {
            jobs: self.jobs,
            engine: &self.engine,
        }
    }
}

/// The files of a collection that fingerprint it for [`reuse::key`].
const DATASET_FINGERPRINT: &[&str] = &[
    training::dataset::MANIFEST_FILE,
    training::dataset::FORMAT_FILE,
];

/// Where a cell that copied its model says from where.
const REUSED: &str = "model-copied-from.txt";
/// The marker of a finished collection (beside its folder).
const COLLECTION_DONE: &str = ".study-collection-done";

/// A child run of this binary; a failure names the command.
fn roadtest(ctx: &Context, args: &[String]) -> Result<std::process::ExitStatus> {
    let exe = std::env::current_exe().context("cannot find this binary to run its steps")?;
    let mut cmd = Command::new(exe);
    if let Some(dir) = &ctx.given {
        cmd.arg("--scenarios").arg(dir);
    }
    println!("$ roadtest {}", args.join(" "));
    cmd.args(args)
        .status()
        .with_context(|| format!("cannot run roadtest {}", args.join(" ")))
}

fn step(ctx: &Context, args: Vec<String>) -> Result<()> {
    let status = roadtest(ctx, &args)?;
    if !status.success() {
        bail!(
            "`roadtest {}` failed ({status}); re-run the study to resume",
            args.join(" ")
        );
    }
    Ok(())
}

/// Make collection `name` unless it is made: a `dataset` holding a manifest is used as it
/// is; otherwise `collect --resume` runs inside a lock file, so concurrent shards of one
/// study make it once (the others wait on the lock, then find its marker).
fn ensure_collection(
    ctx: &Context,
    study: &Study,
    opts: &RunOptions,
    name: &str,
) -> Result<PathBuf> {
    let spec = &study.file.collections[name];
    let dir = collection_dir(&opts.out, name, spec);
    let done = dir.join(COLLECTION_DONE);
    let given = spec.dataset.is_some() && dir.join(training::dataset::MANIFEST_FILE).exists();
    if given || done.exists() {
        return Ok(dir);
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let lock = dir.with_extension("lock");
    let _guard = hold(&lock)?;
    if done.exists() {
        return Ok(dir);
    }
    for args in commands::collect(spec, &dir, &opts.shared()) {
        step(ctx, args)?;
    }
    bench_core::fsutil::write(&done, b"made by roadtest study run\n")?;
    Ok(dir)
}

/// Hold the lock file `path`, waiting while another process holds it. An OS lock: the
/// system releases it when its holder exits, however it exits, so no lock is ever stale.
/// On a file system without locks it is not held (one shard at a time, then).
fn hold(path: &Path) -> Result<std::fs::File> {
    let cannot = || format!("{}: cannot create", path.display());
    if let Some(file) = bench_core::fsutil::try_lock_file(path).with_context(cannot)? {
        return Ok(file);
    }
    println!(
        "waiting for {} (another roadtest process holds it)",
        path.display()
    );
    bench_core::fsutil::lock_file(path).with_context(cannot)
}

/// The base training config's file: as given, or among the built-ins.
pub fn base_config(study: &Study) -> Result<PathBuf> {
    // The paper's configs answer to their old names here as on `train --config`.
    let given = Path::new(&study.file.study.base);
    let base = crate::cli::resolve::training_config(given);
    if base.exists() {
        return Ok(base);
    }
    let builtin = crate::cli::resolve::training_config(&crate::cli::builtin::root()?.join(given));
    if builtin.exists() {
        Ok(builtin)
    } else {
        Err(BadInput(format!(
            "{}: study.base: {} is neither a file nor a built-in config (training/configs/*.toml)",
            study.path.display(),
            given.display()
        ))
        .into())
    }
}

/// The cell's training config (`bench_core::study::configs::cell_config` on the study's
/// base), checked by the trainer before anything runs.
pub fn cell_config(study: &Study, cell: &Cell, dataset: &Path) -> Result<String> {
    let path = base_config(study)?;
    let text = bench_core::fsutil::read_to_string(&path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let out = configs::cell_config(study, cell, &path, &text, dataset)
        .map_err(|e| BadInput(e.to_string()))?;
    training::config::TrainConfig::parse(
        &out,
        &format!("{} (cell {})", study.path.display(), cell.name),
    )
    .map_err(|e| BadInput(e.to_string()))?;
    Ok(out)
}

/// The protocol `protocol` under the study's perturbation `perturb`, checked.
pub fn perturbed_protocol(
    ctx: &Context,
    study: &Study,
    protocol: &str,
    perturb: &str,
) -> Result<String> {
    let (_, path, _) = crate::cli::resolve::load_protocol(ctx, protocol)?;
    let text = bench_core::fsutil::read_to_string(&path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    Ok(
        configs::perturbed_protocol(study, protocol, &path, &text, perturb)
            .map_err(|e| BadInput(e.to_string()))?,
    )
}

/// Write every perturbed protocol under the study folder (checked first: a bad key stops
/// the study before anything trains); returns (label, protocol argument) pairs.
pub fn evaluations(ctx: &Context, study: &Study, out: &Path) -> Result<Vec<(String, String)>> {
    let mut list = Vec::new();
    for protocol in &study.file.study.protocols {
        for perturb in &study.perturbs {
            let label = eval_label(protocol, perturb);
            let arg = if perturb == NO_PERTURB {
                crate::cli::resolve::load_protocol(ctx, protocol)?;
                protocol.clone()
            } else {
                let text = perturbed_protocol(ctx, study, protocol, perturb)?;
                let path = out.join("protocols").join(format!("{label}.toml"));
                bench_core::fsutil::write(&path, text.as_bytes())?;
                path.display().to_string()
            };
            list.push((label, arg));
        }
    }
    Ok(list)
}

/// Run `cells` of `study`; returns how many ran now (the others were done already).
pub fn run_cells(
    ctx: &Context,
    study: &Study,
    cells: &[&Cell],
    opts: &RunOptions,
) -> Result<usize> {
    let evals = evaluations(ctx, study, &opts.out)?;
    // Every cell's config is made and checked before the first one trains; where a
    // collection lives does not depend on whether it is made yet.
    let configs: Vec<String> = cells
        .iter()
        .map(|cell| {
            let spec = &study.file.collections[&cell.collection];
            let dataset = collection_dir(&opts.out, &cell.collection, spec);
            cell_config(study, cell, &dataset)
        })
        .collect::<Result<_>>()?;
    let mut ran = 0;
    let mut stop = opts.stop_after_step;
    for (cell, config_text) in cells.iter().zip(&configs) {
        let dir = opts.out.join("cells").join(&cell.name);
        let of = format!("({}/{})", cell.index + 1, study.cells.len());
        let settings = commands::settings_sha256(cell, config_text);
        let marker = dir.join(CELL_DONE);
        if marker.exists() {
            let text = bench_core::fsutil::read_to_string(&marker)
                .with_context(|| format!("{}: cannot read", marker.display()))?;
            // A cell.toml from before the key is taken as it was.
            if let Some(recorded) = commands::recorded_settings(&text)
                && recorded != settings
            {
                bail!(BadInput(format!(
                    "{}: records settings {recorded}, but cell {} of this study has settings {settings} (its study file or collection changed); remove the folder to rerun it, or use another --out",
                    marker.display(),
                    cell.name
                )));
            }
            println!("cell {} {of}: done already", cell.name);
            continue;
        }
        let t0 = Instant::now();
        println!("== cell {} {of}", cell.name);
        let dataset = ensure_collection(ctx, study, opts, &cell.collection)?;
        let config = dir.join("train.toml");
        bench_core::fsutil::write(&config, config_text.as_bytes())?;
        let policy = dir.join("policy").join("policy.toml");
        if !policy.exists() {
            reuse_or_record(&dir, config_text, &dataset, opts)?;
        }
        if !policy.exists() {
            step(ctx, commands::train(&dir, &config, stop.take()))?;
        }
        // Said by a file, so that a cell resumed after its copy still knows.
        let model = match bench_core::fsutil::read_to_string(dir.join(REUSED)) {
            Ok(t) => format!("copied from {}", t.trim()),
            Err(_) => "trained in this cell".to_string(),
        };
        for (label, protocol) in &evals {
            let run_dir = dir.join("eval").join(label);
            step(
                ctx,
                commands::evaluate(&run_dir, protocol, &policy, &opts.shared()),
            )?;
        }
        let seconds = t0.elapsed().as_secs_f64();
        let cell_toml = commands::cell_marker(
            study,
            cell,
            &settings,
            &dataset,
            &model,
            seconds,
            &crate::cli::git_revision(),
        );
        bench_core::fsutil::write(&marker, cell_toml.as_bytes())?;
        println!("cell {} done in {seconds:.0} s", cell.name);
        ran += 1;
    }
    Ok(ran)
}

/// Give the cell in `dir` a finished cell's model when one trained the same config on
/// the same data (and reuse is on), and record this cell's training key either way.
fn reuse_or_record(dir: &Path, config_text: &str, dataset: &Path, opts: &RunOptions) -> Result<()> {
    let key = reuse::key(config_text, dataset, DATASET_FINGERPRINT)?;
    let donor = (opts.reuse)
        .then(|| reuse::donor(&opts.out, dir, &key))
        .flatten();
    if let Some(d) = &donor {
        reuse::adopt(d, dir)?;
        let from = format!("{}\n", d.display());
        bench_core::fsutil::write(&dir.join(REUSED), from.as_bytes())?;
        println!(
            "model: copied from {} (the same training config and dataset)",
            d.display()
        );
    }
    reuse::record(dir, &key)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovery_attributions_jitter_cells_are_the_ablations_route_command_cells() {
        let tmp = std::env::temp_dir().join(format!("roadtest-presets-{}", std::process::id()));
        std::fs::create_dir_all(&tmp).unwrap();
        std::fs::write(
            tmp.join(DATASET_FINGERPRINT[0]),
            "recording,frames\nx,600\n",
        )
        .unwrap();
        std::fs::write(tmp.join(DATASET_FINGERPRINT[1]), "format = \"v2\"\n").unwrap();
        let load = |name: &str| {
            let path = Path::new("scenarios/studies").join(format!("{name}.toml"));
            Study::from_file(&path).unwrap()
        };
        let (ablations, attribution) = (load("ablations"), load("recovery-attribution"));
        let key_of = |study: &Study, name: &str| {
            let cell = study.cells.iter().find(|c| c.name == name).unwrap();
            reuse::key(
                &cell_config(study, cell, Path::new("data/demos")).unwrap(),
                &tmp,
                DATASET_FINGERPRINT,
            )
            .unwrap()
        };
        for seed in 1..=3 {
            let shared = key_of(&ablations, &format!("demos-route-command-all-seed{seed}"));
            assert_eq!(
                key_of(&attribution, &format!("jitter-all-seed{seed}")),
                shared
            );
            let other = key_of(&ablations, &format!("demos-waypoints-all-seed{seed}"));
            assert_ne!(other, shared);
        }
        std::fs::remove_dir_all(&tmp).unwrap();
    }

    #[test]
    fn a_cell_config_is_the_base_with_the_cells_data_inputs_seed_and_overrides() {
        let text = r#"
[study]
name = "t"
base = "tests/data/tiny-train.toml"
protocols = ["recovery"]
training_seeds = [7]

[train]
steps = 9
learning_rate = 1e-3

[collections.demos]

[inputs.no-route]
route = false
command = false

[axes]
minutes = [12.5]
inputs = ["no-route"]
"#;
        let study = Study::parse(text, Path::new("s.toml")).unwrap();
        let cell = &study.cells[0];
        let cfg = cell_config(&study, cell, Path::new("data/x")).unwrap();
        let parsed = training::config::TrainConfig::parse(&cfg, "cell").unwrap();
        assert_eq!(parsed.data.dataset, Path::new("data/x"));
        assert_eq!(parsed.data.minutes, Some(12.5));
        assert!(!parsed.model.route && !parsed.model.command && parsed.model.waypoints);
        assert_eq!((parsed.train.seed, parsed.train.steps), (7, 9));
        assert_eq!(parsed.train.learning_rate, 1e-3);
        // Everything else is the base's.
        let base =
            training::config::TrainConfig::from_file(Path::new("tests/data/tiny-train.toml"))
                .unwrap();
        assert_eq!(parsed.model.d_model, base.model.d_model);
        assert_eq!(parsed.train.batch, base.train.batch);
        // An override the trainer rejects is an error naming the study and the cell.
        let bad =
            Study::parse(&text.replace("steps = 9", "steps = 0"), Path::new("s.toml")).unwrap();
        let e = cell_config(&bad, &bad.cells[0], Path::new("d"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.toml") && e.contains("train.steps"), "{e}");
    }
}
