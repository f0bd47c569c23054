//! Packaging a trained model as a policy folder: the training history and curves, the
//! checkpoint, the offline metrics, the ONNX export with its parity check (the file run
//! in the evaluation engine on real validation windows), `policy.toml` and the model card.

use std::path::{Path, PathBuf};

use burn::module::Module;
use policies::onnx::{EngineKind, Manifest, SplitPolicy, load_engine};

use crate::batch::{Dataset, contract_inputs};
use crate::history;
use crate::holdout::WindowRef;
use crate::model_card::{CardInputs, OfflineReport, model_card, offline_report};
use crate::train::{self, TrainedRun};

/// The largest |trainer - engine| an export may show.
pub const PARITY_LIMIT: f64 = 1e-5;

/// The files a policy folder holds, as `--export` copies them.
pub const POLICY_FILES: [&str; 9] = [
    "policy.onnx",
    "encoder.onnx",
    "head.onnx",
    "policy.toml",
    "model_card.md",
    "metrics.csv",
    "offline.csv",
    "curve.svg",
    "curve.png",
];

/// Why a trained model could not be packaged.
#[derive(Debug, thiserror::Error)]
pub enum PackageError {
    /// A file could not be written or read.
    #[error("{path}: cannot {action}: {source}")]
    Io {
        /// The file.
        path: String,
        /// `read`, `write` or `create`.
        action: &'static str,
        /// The system's reason.
        source: std::io::Error,
    },
    /// An output could not be written.
    #[error(transparent)]
    Write(#[from] bench_core::fsutil::WriteError),
    /// The packaged graph does not load, fit the contract or run on tract.
    #[error(transparent)]
    Model(#[from] policies::onnx::ModelError),
    /// The exported graph cannot be cut into its split form.
    #[error("{}: {source}", path.display())]
    Cut {
        /// The exported graph.
        path: PathBuf,
        /// Why.
        source: crate::graph_cut::CutError,
    },
    /// The written `policy.toml` does not read back.
    #[error(transparent)]
    Manifest(#[from] policies::error::FileError),
    /// The split policy failed on a parity window.
    #[error("the split policy: {0}")]
    Policy(#[from] policies::PolicyError),
    /// The training curve could not be drawn.
    #[error("curve: {0}")]
    Curve(#[from] bench_core::viz::VizError),
    /// burn could not write the final weights.
    #[error("{}: cannot write: {message}", path.display())]
    Checkpoint {
        /// The weights file.
        path: PathBuf,
        /// burn's reason.
        message: String,
    },
    /// The dataset lacks an input the exported graph reads.
    #[error("the encoder reads {0}, which the dataset lacks")]
    MissingInput(&'static str),
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), PackageError> {
    Ok(bench_core::fsutil::write(path, bytes)?)
}

/// What packaging needs besides the trained model.
pub struct PackageInputs<'a> {
    /// The run to package.
    pub run: TrainedRun<'a>,
    /// Validation windows for the parity check.
    pub parity_windows: usize,
}

/// What packaging measured.
pub struct Packaged {
    /// The exported model.
    pub onnx_path: PathBuf,
    /// The offline metrics on the whole validation split.
    pub report: OfflineReport,
    /// Max |trainer - engine| over the parity windows.
    pub parity_max_abs: f64,
    /// Windows the parity check ran.
    pub parity_windows: usize,
    /// Max |trainer - engine| of the split form (`encoder.onnx`, `head.onnx`) over the
    /// same windows.
    pub split_parity_max_abs: f64,
    /// The model card.
    pub card_path: PathBuf,
}

/// Write the policy folder into `out`.
pub fn package(out: &Path, p: &PackageInputs) -> Result<Packaged, PackageError> {
    let history = &p.run.outcome.history;
    write(
        &out.join("metrics.csv"),
        history::history_csv(history).as_bytes(),
    )?;
    write_curve(out, p.run.name, history)?;
    let checkpoint = out.join("model.bpk");
    p.run
        .outcome
        .model
        .clone()
        .save_file(&checkpoint)
        .map_err(|e| PackageError::Checkpoint {
            path: checkpoint.clone(),
            message: format!("{e:?}"),
        })?;

    let val = &p.run.prepared.split.val;
    let pred = train::predict(
        &p.run.outcome.model,
        &p.run.prepared.dataset,
        val,
        p.run.cfg.images(),
        p.run.cfg.train.batch,
    );
    let report = offline_report(&p.run.prepared.dataset, val, &pred);
    write(&out.join("offline.csv"), report.csv().as_bytes())?;

    let metadata = vec![
        ("roadtest.config".to_string(), p.run.config_text.to_string()),
        (
            "roadtest.git_revision".to_string(),
            p.run.revision.to_string(),
        ),
        (
            "roadtest.seed".to_string(),
            p.run.cfg.train.seed.to_string(),
        ),
    ];
    let onnx = crate::export::onnx_bytes(&p.run.outcome.model, &metadata);
    let onnx_path = out.join("policy.onnx");
    write(&onnx_path, &onnx)?;
    let (sample, sample_pred) = parity_sample(val, &pred, p.parity_windows);
    let parity_max_abs = parity(&onnx_path, &p.run.prepared.dataset, &sample, &sample_pred)?;
    let graphs = crate::graph_cut::cut(&onnx).map_err(|source| PackageError::Cut {
        path: onnx_path.clone(),
        source,
    })?;
    write(&out.join("encoder.onnx"), &graphs.encoder)?;
    write(&out.join("head.onnx"), &graphs.head)?;
    let manifest_path = out.join("policy.toml");
    write(&manifest_path, manifest(p).as_bytes())?;
    let split_parity_max_abs = split_parity(
        &manifest_path,
        &p.run.prepared.dataset,
        &sample,
        &sample_pred,
    )?;
    let card = model_card(&CardInputs {
        run: &p.run,
        params: p.run.outcome.model.num_params(),
        report: &report,
        onnx_sha256: &bench_core::fsutil::sha256_hex(&onnx),
        parity_max_abs,
        parity_windows: sample.len(),
        created_utc: &bench_core::eval::run::rundir::utc_now(),
    });
    let card_path = out.join("model_card.md");
    write(&card_path, card.as_bytes())?;
    Ok(Packaged {
        onnx_path,
        report,
        parity_max_abs,
        parity_windows: sample.len(),
        split_parity_max_abs,
        card_path,
    })
}

/// `n` validation windows spread over the split, with the trainer's predictions for them:
/// what the export's parity check runs.
fn parity_sample(
    val: &[WindowRef],
    pred: &[[f32; 3]],
    n: usize,
) -> (Vec<WindowRef>, Vec<[f32; 3]>) {
    let step = (val.len() / n.max(1)).max(1);
    let picked: Vec<usize> = (0..val.len()).step_by(step).take(n).collect();
    (
        picked.iter().map(|&i| val[i]).collect(),
        picked.iter().map(|&i| pred[i]).collect(),
    )
}

/// `curve.svg` and `curve.png` of the training history.
fn write_curve(
    out: &Path,
    name: &str,
    history: &[crate::history::HistoryRow],
) -> Result<(), PackageError> {
    let title = crate::curve::title(name);
    let svg = crate::curve::svg(&title, history)?;
    write(&out.join("curve.svg"), svg.as_bytes())?;
    let png = crate::curve::png(&title, history)?;
    write(&out.join("curve.png"), &png)?;
    Ok(())
}

/// The exported policy's `policy.toml`.
fn manifest(p: &PackageInputs) -> String {
    format!(
        "# The policy `roadtest train --config {}` exported.\n[policy]\nname = \"{}\"\nmodel = \"policy.onnx\"\ncontract = \"{}\"\nhistory_k = {}\n\n# The same policy as a per-frame encoder and a temporal head; evaluate runs this form\n# (`--single-graph` runs policy.onnx).\n[split]\nencoder = \"encoder.onnx\"\nhead = \"head.onnx\"\n",
        p.run.config_path.display(),
        p.run.name,
        bench_core::contract::NAME,
        crate::batch::K,
    )
}

/// Copy the policy folder's files from `out` to `dir`.
pub fn export(out: &Path, dir: &Path) -> Result<(), PackageError> {
    std::fs::create_dir_all(dir).map_err(|source| PackageError::Io {
        path: dir.display().to_string(),
        action: "create",
        source,
    })?;
    for f in POLICY_FILES {
        let from = out.join(f);
        let bytes = bench_core::fsutil::read(&from).map_err(|source| PackageError::Io {
            path: from.display().to_string(),
            action: "read",
            source,
        })?;
        write(&dir.join(f), &bytes)?;
    }
    Ok(())
}

/// Max |trainer - engine| over `windows`, each run at batch 1 through tract.
fn parity(
    model_path: &Path,
    ds: &Dataset,
    windows: &[WindowRef],
    reference: &[[f32; 3]],
) -> Result<f64, PackageError> {
    let manifest = Manifest::for_model(model_path);
    let mut engine = load_engine(&manifest, EngineKind::Tract)?;
    let names: Vec<String> = engine.inputs().iter().map(|d| d.name.clone()).collect();
    let mut max_diff = 0f64;
    for (w, want) in windows.iter().zip(reference) {
        let inputs = contract_inputs(ds, w);
        let mut feed = Vec::with_capacity(names.len());
        for n in &names {
            let Some((_, shape, v)) = inputs.iter().find(|(name, _, _)| name == n) else {
                return Err(policies::onnx::ModelError::contract(
                    model_path,
                    format!("model input {n:?} is no contract input"),
                )
                .into());
            };
            feed.push((shape.clone(), v.clone()));
        }
        let out = engine.run(feed)?;
        for (a, b) in out[0].1.iter().zip(want) {
            max_diff = max_diff.max((*a as f64 - *b as f64).abs());
        }
    }
    Ok(max_diff)
}

/// [`parity`] of the split form the manifest at `manifest_path` declares.
fn split_parity(
    manifest_path: &Path,
    ds: &Dataset,
    windows: &[WindowRef],
    reference: &[[f32; 3]],
) -> Result<f64, PackageError> {
    let manifest = Manifest::from_file(manifest_path)?;
    let mut split = SplitPolicy::load(&manifest, EngineKind::Tract)?;
    let mut max_diff = 0f64;
    for (w, want) in windows.iter().zip(reference) {
        let inputs = contract_inputs(ds, w);
        let mut values = Vec::with_capacity(split.feeds().len());
        for feed in split.feeds() {
            let Some((_, _, v)) = inputs.iter().find(|(name, _, _)| *name == feed.name()) else {
                return Err(PackageError::MissingInput(feed.name()));
            };
            values.push(v.as_slice());
        }
        let a = split.act_on(&values)?;
        for (a, b) in [a.throttle, a.brake, a.steer].iter().zip(want) {
            max_diff = max_diff.max((*a as f64 - *b as f64).abs());
        }
    }
    Ok(max_diff)
}
