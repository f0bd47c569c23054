//! `roadtest train`: behavioural cloning from a collected dataset, then the offline metrics,
//! the ONNX export checked against the evaluation engine, and a model card.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context as _, Result};
use clap::Args;
use training::config::TrainConfig;
use training::package::{PARITY_LIMIT, PackageInputs, Packaged};
use training::train::{self, Outcome, Prepared, TrainedRun};

use super::BadInput;

#[derive(Args)]
#[command(
    after_help = "Examples:\n  roadtest collect --out data/demos\n  roadtest train --config training/configs/compact.toml\n  roadtest train --config training/configs/compact.toml --export policies/bundled\n  roadtest train --config training/configs/paper.toml --steps 50 --out runs/train/paper-smoke\n  roadtest train --config training/configs/paper.toml --resume   # continue a killed run"
)]
pub struct TrainArgs {
    /// A training configuration (TOML: `[data]`, `[model]`, `[train]`).
    #[arg(long)]
    config: PathBuf,
    /// The dataset folder (default: the config's data.dataset).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Where metrics, checkpoints and the exported policy go (default: runs/train/NAME).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override train.steps (quick looks).
    #[arg(long)]
    steps: Option<usize>,
    /// Also write policy.onnx, policy.toml, model_card.md, metrics.csv and the curves here.
    #[arg(long)]
    export: Option<PathBuf>,
    /// Validation windows run through the evaluation engine for the export parity check.
    #[arg(long, default_value_t = 64)]
    parity_windows: usize,
    /// Replace a training run already in --out.
    #[arg(long, conflicts_with = "resume")]
    force: bool,
    /// Continue from the latest checkpoint in --out (weights, optimiser, data order,
    /// history); start from scratch when there is none. Long runs go in resumable pieces.
    #[arg(long)]
    resume: bool,
    /// Stop once the checkpoint of this step is written (exit 1): an interruption at a
    /// known step, for testing --resume.
    #[arg(long, hide = true)]
    stop_after_step: Option<usize>,
}

pub fn run(mut args: TrainArgs) -> Result<ExitCode> {
    args.config = super::resolve::training_config(&args.config);
    let mut cfg = TrainConfig::from_file(&args.config).map_err(|e| BadInput(e.to_string()))?;
    if let Some(s) = args.steps {
        if s == 0 {
            return Err(BadInput("--steps must be at least 1".into()).into());
        }
        cfg.train.steps = s;
    }
    let name = args
        .config
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "policy".into());
    let dataset_dir = args
        .dataset
        .clone()
        .unwrap_or_else(|| cfg.data.dataset.clone());
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs/train").join(&name));
    if out.join("metrics.csv").exists() && !args.force && !args.resume {
        return Err(BadInput(format!(
            "{}: holds a training run already; pass --resume to continue it, --force to replace it, or choose another --out",
            out.display()
        ))
        .into());
    }
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let t_load = Instant::now();
    let prepared: Prepared = train::prepare(&cfg, &dataset_dir)?;
    println!(
        "{name}: {} recordings loaded in {:.1} s; {} train / {} validation windows",
        prepared.recordings.len(),
        t_load.elapsed().as_secs_f64(),
        prepared.split.train.len(),
        prepared.split.val.len()
    );
    let control = train::RunControl {
        resume: args.resume,
        stop_after: args.stop_after_step,
    };
    let outcome = train_with_progress(&cfg, &prepared, &out, control)?;
    let config_text = bench_core::fsutil::read_to_string(&args.config)
        .with_context(|| format!("{}: cannot read", args.config.display()))?;
    let packaged = training::package::package(
        &out,
        &PackageInputs {
            run: TrainedRun {
                name: &name,
                config_path: &args.config,
                config_text: &config_text,
                cfg: &cfg,
                prepared: &prepared,
                outcome: &outcome,
                revision: &super::git_revision(),
            },
            parity_windows: args.parity_windows,
        },
    )?;
    if let Some(dir) = &args.export {
        training::package::export(&out, dir)?;
    }
    print_result(&outcome, &packaged);
    let worst = packaged.parity_max_abs.max(packaged.split_parity_max_abs);
    if worst >= PARITY_LIMIT {
        eprintln!(
            "error: the exported policy differs from the trainer by {worst:.2e} (limit {PARITY_LIMIT:.0e})"
        );
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

/// Train on burn's default device with a progress bar and evaluation lines.
fn train_with_progress(
    cfg: &TrainConfig,
    prepared: &Prepared,
    out: &std::path::Path,
    control: train::RunControl,
) -> Result<Outcome> {
    // burn's default device: a GPU backend when the training crate is built with `cuda` or
    // `wgpu` (or BURN_DEVICE names one), else the flex CPU backend.
    let device = training::default_device();
    println!("training on {device:?}");
    let bar = super::progress_bar(cfg.train.steps as u64, "steps");
    let mut last_val = String::new();
    let outcome = train::train(cfg, prepared, &device, out, control, &mut |p| {
        if let Some(r) = p.evaluated {
            last_val = format!("val {:.4}", r.val_loss);
            let line = format!(
                "step {:>6}  epoch {:>3}  train {:.5}  val {:.5}  MAE thr/brk/steer {:.4} {:.4} {:.4}  {:.0} windows/s",
                r.step,
                r.epoch,
                r.train_loss,
                r.val_loss,
                r.val_mae[0],
                r.val_mae[1],
                r.val_mae[2],
                r.windows_per_s
            );
            // A hidden bar (output not a terminal: CI logs) prints nothing itself.
            if bar.is_hidden() {
                println!("{line}");
            } else {
                bar.println(line);
            }
        }
        if bar.position() == 0 && p.step > 1 {
            bar.println(format!(
                "resumed from the checkpoint of step {}",
                p.step - 1
            ));
            if bar.is_hidden() {
                println!("resumed from the checkpoint of step {}", p.step - 1);
            }
        }
        bar.set_message(format!("loss {:.4}  {last_val}", p.train_loss));
        bar.set_position(p.step as u64);
    })?;
    bar.finish_and_clear();
    Ok(outcome)
}

fn print_result(outcome: &Outcome, p: &Packaged) {
    let last = outcome.history.last();
    let r = &p.report;
    let rows = [
        ("policy", p.onnx_path.display().to_string()),
        (
            "training time",
            format!(
                "{:.0} s ({:.1} windows/s)",
                outcome.train_seconds, outcome.windows_per_s
            ),
        ),
        (
            "final validation loss",
            format!("{:.5}", last.map_or(f64::NAN, |r| r.val_loss)),
        ),
        (
            "val MAE throttle/brake/steer",
            format!("{:.4} / {:.4} / {:.4}", r.mae[0], r.mae[1], r.mae[2]),
        ),
        ("turn F1 (|steer| > 0.1)", format!("{:.3}", r.turn.2)),
        (
            "export parity max |diff|",
            format!(
                "{:.2e} over {} windows (tract); split form {:.2e}",
                p.parity_max_abs, p.parity_windows, p.split_parity_max_abs
            ),
        ),
        ("model card", p.card_path.display().to_string()),
    ];
    println!();
    for (k, v) in rows {
        println!("{k:<28} {v}");
    }
}
