//! `roadtest train`: behavioural cloning from a collected dataset, then the offline metrics,
//! the ONNX export checked against the evaluation engine, and a model card.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context as _, Result};
use bench_core::fsutil::{sha256_hex, write_atomic};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use policies::onnx::{EngineKind, Manifest, load_engine};
use training::batch::{Dataset, contract_inputs};
use training::burn::module::Module;
use training::burn::tensor::Device;
use training::splits::WindowRef;
use training::train::{self, HistoryRow, Prepared, TrainConfig};

use super::BadInput;
use super::train_report::{OfflineReport, model_card, offline_report};

#[derive(Args)]
#[command(
    after_help = "Examples:\n  roadtest collect --out data/demos\n  roadtest train --config training/configs/compact.toml\n  roadtest train --config training/configs/compact.toml --export policies/bundled\n  roadtest train --config training/configs/seed.toml --steps 50 --out runs/train/seed-smoke"
)]
pub struct TrainArgs {
    /// A training configuration (TOML: [data], [model], [train]).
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
}

/// Max |trainer - engine| over `windows`, each run at batch 1 through tract.
fn parity(
    model_path: &Path,
    ds: &Dataset,
    windows: &[WindowRef],
    reference: &[[f32; 3]],
) -> Result<f64> {
    let manifest = Manifest::for_model(model_path);
    let mut engine = load_engine(&manifest, EngineKind::Tract).map_err(|e| anyhow::anyhow!(e))?;
    let names: Vec<String> = engine.inputs().iter().map(|d| d.name.clone()).collect();
    let mut max_diff = 0f64;
    for (w, want) in windows.iter().zip(reference) {
        let inputs = contract_inputs(ds, w);
        let feed = names
            .iter()
            .map(|n| {
                let (_, shape, v) = inputs
                    .iter()
                    .find(|(name, _, _)| name == n)
                    .expect("contract input");
                (shape.clone(), v.clone())
            })
            .collect();
        let out = engine.run(feed).map_err(|e| anyhow::anyhow!(e))?;
        for (a, b) in out[0].1.iter().zip(want) {
            max_diff = max_diff.max((*a as f64 - *b as f64).abs());
        }
    }
    Ok(max_diff)
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, bytes).with_context(|| format!("{}: cannot write", path.display()))
}

pub fn run(args: TrainArgs) -> Result<ExitCode> {
    let cfg = TrainConfig::from_file(&args.config).map_err(BadInput)?;
    let mut cfg = cfg;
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
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let t_load = Instant::now();
    let prepared: Prepared = train::prepare(&cfg, &dataset_dir).map_err(BadInput)?;
    // burn's default device: a GPU backend when the training crate is built with `cuda` or
    // `wgpu` (or BURN_DEVICE names one), else the flex CPU backend.
    let device = Device::default().autodiff();
    let params = training::model::Model::new(&cfg.model, &Device::flex()).num_params();
    println!(
        "{name}: {params} parameters on {device:?}; {} recordings loaded in {:.1} s; {} train / {} validation windows",
        prepared.recordings.len(),
        t_load.elapsed().as_secs_f64(),
        prepared.split.train.len(),
        prepared.split.val.len()
    );
    let bar = ProgressBar::new(cfg.train.steps as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:32} {pos}/{len} steps  {elapsed_precise}  ETA {eta}  {msg}",
        )
        .expect("template"),
    );
    let mut last_val = String::new();
    let outcome = train::train(&cfg, &prepared, &device, &out, &mut |p| {
        if let Some(r) = p.evaluated {
            last_val = format!("val {:.4}", r.val_loss);
            let line = format!(
                "step {:>6}  epoch {:>3}  train {:.5}  val {:.5}  MAE thr/brk/steer {:.4} {:.4} {:.4}  {:.0} windows/s",
                r.step, r.epoch, r.train_loss, r.val_loss, r.val_mae[0], r.val_mae[1], r.val_mae[2], r.windows_per_s
            );
            // A hidden bar (output not a terminal: CI logs) prints nothing itself.
            if bar.is_hidden() {
                println!("{line}");
            } else {
                bar.println(line);
            }
        }
        bar.set_message(format!("loss {:.4}  {last_val}", p.train_loss));
        bar.inc(1);
    })
    .map_err(|e| anyhow::anyhow!(e))?;
    bar.finish_and_clear();

    let history: &[HistoryRow] = &outcome.history;
    write(
        &out.join("metrics.csv"),
        train::history_csv(history).as_bytes(),
    )?;
    write(
        &out.join("curve.svg"),
        training::curve::svg(&format!("{name}: seed loss"), history).as_bytes(),
    )?;
    write(
        &out.join("curve.png"),
        &training::curve::png(history).map_err(|e| anyhow::anyhow!(e))?,
    )?;
    let model_bpk = out.join("model.bpk");
    outcome
        .model
        .clone()
        .save_file(&model_bpk)
        .map_err(|e| anyhow::anyhow!("{}: cannot write: {e:?}", model_bpk.display()))?;

    // Offline metrics on the whole validation split.
    let val = &prepared.split.val;
    let pred = train::predict(
        &outcome.model,
        &prepared.dataset,
        val,
        cfg.images(),
        cfg.train.batch,
    );
    let report: OfflineReport = offline_report(&prepared.dataset, val, &pred);
    write(&out.join("offline.csv"), report.csv().as_bytes())?;

    // Export, then run the file in the evaluation engine on real validation windows.
    let config_text = std::fs::read_to_string(&args.config)?;
    let revision = super::rundir::git_revision();
    let metadata = vec![
        ("roadtest.config".to_string(), config_text.clone()),
        ("roadtest.git_revision".to_string(), revision.clone()),
        ("roadtest.seed".to_string(), cfg.train.seed.to_string()),
    ];
    let onnx = training::export::onnx_bytes(&outcome.model, &metadata);
    let onnx_path = out.join("policy.onnx");
    write(&onnx_path, &onnx)?;
    let step = (val.len() / args.parity_windows.max(1)).max(1);
    let picked: Vec<usize> = (0..val.len())
        .step_by(step)
        .take(args.parity_windows)
        .collect();
    let sample: Vec<WindowRef> = picked.iter().map(|&i| val[i]).collect();
    let sample_pred: Vec<[f32; 3]> = picked.iter().map(|&i| pred[i]).collect();
    let max_diff = parity(&onnx_path, &prepared.dataset, &sample, &sample_pred)?;
    let manifest = format!(
        "# The policy `roadtest train --config {}` exported.\n[policy]\nname = \"{name}\"\nmodel = \"policy.onnx\"\ncontract = \"roadtest.obs.v1\"\nhistory_k = 5\n",
        args.config.display()
    );
    write(&out.join("policy.toml"), manifest.as_bytes())?;
    let card = model_card(&super::train_report::CardInputs {
        name: &name,
        config_path: &args.config,
        config_text: &config_text,
        cfg: &cfg,
        prepared: &prepared,
        params,
        outcome: &outcome,
        report: &report,
        onnx_sha256: &sha256_hex(&onnx),
        parity_max_abs: max_diff,
        parity_windows: sample.len(),
        revision: &revision,
        created_utc: &super::rundir::utc_now(),
    });
    write(&out.join("model_card.md"), card.as_bytes())?;
    if let Some(dir) = &args.export {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        for f in [
            "policy.onnx",
            "policy.toml",
            "model_card.md",
            "metrics.csv",
            "offline.csv",
            "curve.svg",
            "curve.png",
        ] {
            let bytes = std::fs::read(out.join(f))?;
            write(&dir.join(f), &bytes)?;
        }
    }
    let last = history.last();
    println!(
        "\n{:<28} {}\n{:<28} {:.0} s ({:.1} windows/s)\n{:<28} {:.5}\n{:<28} {:.4} / {:.4} / {:.4}\n{:<28} {:.3}\n{:<28} {:.2e} over {} windows (tract)\n{:<28} {}",
        "policy",
        onnx_path.display(),
        "training time",
        outcome.train_seconds,
        outcome.windows_per_s,
        "final validation loss",
        last.map_or(f64::NAN, |r| r.val_loss),
        "val MAE throttle/brake/steer",
        report.mae[0],
        report.mae[1],
        report.mae[2],
        "turn F1 (|steer| > 0.1)",
        report.turn.2,
        "export parity max |diff|",
        max_diff,
        sample.len(),
        "model card",
        out.join("model_card.md").display()
    );
    if max_diff >= 1e-5 {
        eprintln!(
            "error: the exported policy differs from the trainer by {max_diff:.2e} (limit 1e-5)"
        );
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}
