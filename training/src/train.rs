//! Behavioural cloning: a TOML configuration (data, model, optimisation), the loop (the
//! paper's loss, Adam, evaluation every N steps on M validation batches, checkpoints), the
//! metric history, and predictions for the offline metrics.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use crate::batch::{self, Dataset, Images, Sampler};
use crate::model::{Model, ModelConfig, seed_loss};
use crate::splits::{
    Split, WindowRef, held_out_route_split, per_recording_split, subset_by_minutes,
};

/// A training configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// The `[data]` table.
    pub data: DataConfig,
    /// The `[model]` table.
    pub model: ModelConfig,
    /// The `[train]` table.
    pub train: OptimConfig,
}

/// How windows split into training and validation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub enum SplitKind {
    /// The paper's: per recording and direction, the first 70 % of windows train.
    PerRecording,
    /// Whole recordings validate (about `val_share` of them, chosen by name).
    HeldOutRoute,
}

/// The `[data]` table: what trains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// The `roadtest collect --out` folder (relative to the working directory).
    pub dataset: PathBuf,
    /// The split.
    pub split: SplitKind,
    /// Share of recordings that validate (held-out-route split).
    #[serde(default = "default_val_share")]
    pub val_share: f64,
    /// Train on a subset of about this many minutes of driving (all if absent).
    #[serde(default)]
    pub minutes: Option<f64>,
}

fn default_val_share() -> f64 {
    0.2
}

/// The `[train]` table: optimisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimConfig {
    /// Seeds initialisation and sampling.
    pub seed: u64,
    /// Optimisation steps.
    pub steps: usize,
    /// Windows per step (the paper: 409).
    pub batch: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Consecutive windows drawn together; they share frames (1 = independent windows).
    pub run: usize,
    /// Steps between evaluations.
    pub eval_every: usize,
    /// Validation batches per evaluation.
    pub eval_batches: usize,
    /// Steps between checkpoints.
    pub checkpoint_every: usize,
}

impl TrainConfig {
    /// Parse and check a config; `source` names it in errors.
    pub fn parse(text: &str, source: &str) -> Result<Self, String> {
        let c: Self =
            toml::from_str(text).map_err(|e| format!("{source}: {}", e.to_string().trim_end()))?;
        c.model.check().map_err(|e| format!("{source}: {e}"))?;
        let t = &c.train;
        for (key, v) in [
            ("steps", t.steps),
            ("batch", t.batch),
            ("run", t.run),
            ("eval_every", t.eval_every),
            ("eval_batches", t.eval_batches),
            ("checkpoint_every", t.checkpoint_every),
        ] {
            if v == 0 {
                return Err(format!("{source}: train.{key}: must be at least 1"));
            }
        }
        if !(t.learning_rate > 0.0 && t.learning_rate.is_finite()) {
            return Err(format!(
                "{source}: train.learning_rate: must be a positive number"
            ));
        }
        if !(0.0..1.0).contains(&c.data.val_share) || c.data.val_share == 0.0 {
            return Err(format!("{source}: data.val_share: must be in (0, 1)"));
        }
        if let Some(m) = c.data.minutes
            && !(m > 0.0 && m.is_finite())
        {
            return Err(format!("{source}: data.minutes: must be a positive number"));
        }
        Ok(c)
    }

    /// Read and check a config file.
    pub fn from_file(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Which image inputs batches must carry.
    pub fn images(&self) -> Images {
        Images {
            rgb: self.model.rgb,
            lidar: self.model.lidar,
        }
    }
}

/// The loaded dataset and its split.
pub struct Prepared {
    /// The dataset.
    pub dataset: Dataset,
    /// Its split.
    pub split: Split,
    /// Recordings used (indices into the manifest).
    pub recordings: Vec<usize>,
}

/// Load the dataset and split it as `c` says.
pub fn prepare(c: &TrainConfig, dataset_dir: &Path) -> Result<Prepared, String> {
    let rows = batch::read_manifest(dataset_dir)?;
    let recordings = match c.data.minutes {
        Some(m) => subset_by_minutes(&rows, m),
        None => (0..rows.len()).collect(),
    };
    let dataset = Dataset::open(dataset_dir, rows, &recordings)?;
    let labels = dataset.labels();
    let split = match c.data.split {
        SplitKind::PerRecording => per_recording_split(&labels, &recordings),
        SplitKind::HeldOutRoute => {
            held_out_route_split(&dataset.rows, &labels, &recordings, c.data.val_share)
        }
    };
    let manifest = dataset_dir.join(crate::dataset::MANIFEST_FILE);
    if split.train.is_empty() {
        return Err(format!(
            "{}: the {:?} split has no training windows ({} recordings chosen)",
            manifest.display(),
            c.data.split,
            recordings.len()
        ));
    }
    if split.val.is_empty() {
        return Err(format!(
            "{}: the {:?} split has no validation windows ({} recordings chosen); use more recordings or another split",
            manifest.display(),
            c.data.split,
            recordings.len()
        ));
    }
    Ok(Prepared {
        dataset,
        split,
        recordings,
    })
}

/// One row of `metrics.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct HistoryRow {
    /// Step.
    pub step: usize,
    /// Epoch.
    pub epoch: u64,
    /// Mean training loss since the last row.
    pub train_loss: f64,
    /// Validation loss.
    pub val_loss: f64,
    /// Validation MAE of throttle, brake, steer.
    pub val_mae: [f64; 3],
    /// Seconds since the start.
    pub elapsed_s: f64,
    /// Training throughput.
    pub windows_per_s: f64,
}

/// The columns of `metrics.csv`.
pub const HISTORY_COLUMNS: &str = "step,epoch,train_loss,val_loss,val_mae_throttle,val_mae_brake,val_mae_steer,elapsed_s,windows_per_s";

/// A `metrics.csv` row, as written.
#[derive(serde::Serialize, serde::Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct MetricsRow {
    step: usize,
    epoch: u64,
    #[serde(serialize_with = "fixed6")]
    train_loss: f64,
    #[serde(serialize_with = "fixed6")]
    val_loss: f64,
    #[serde(serialize_with = "fixed6")]
    val_mae_throttle: f64,
    #[serde(serialize_with = "fixed6")]
    val_mae_brake: f64,
    #[serde(serialize_with = "fixed6")]
    val_mae_steer: f64,
    #[serde(serialize_with = "fixed1")]
    elapsed_s: f64,
    #[serde(serialize_with = "fixed1")]
    windows_per_s: f64,
}

/// `metrics.csv`.
pub fn history_csv(rows: &[HistoryRow]) -> String {
    let rows = rows.iter().map(|r| MetricsRow {
        step: r.step,
        epoch: r.epoch,
        train_loss: r.train_loss,
        val_loss: r.val_loss,
        val_mae_throttle: r.val_mae[0],
        val_mae_brake: r.val_mae[1],
        val_mae_steer: r.val_mae[2],
        elapsed_s: r.elapsed_s,
        windows_per_s: r.windows_per_s,
    });
    bench_core::eval::record::csv_text(rows, MetricsRow::default())
}

/// The rows of a `metrics.csv` (`origin` names it in errors): what redraws a policy
/// folder's curve without training again.
pub fn parse_history_csv(text: &str, origin: &str) -> Result<Vec<HistoryRow>, String> {
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    reader
        .deserialize::<MetricsRow>()
        .enumerate()
        .map(|(k, row)| {
            let r = row.map_err(|e| {
                let column = match e.kind() {
                    csv::ErrorKind::Deserialize { err, .. } => err.field(),
                    _ => None,
                }
                .and_then(|i| HISTORY_COLUMNS.split(',').nth(i as usize));
                match column {
                    Some(c) => format!("{origin}: row {}: column `{c}`: expected a number", k + 1),
                    None => format!("{origin}: row {}: {e}", k + 1),
                }
            })?;
            Ok(HistoryRow {
                step: r.step,
                epoch: r.epoch,
                train_loss: r.train_loss,
                val_loss: r.val_loss,
                val_mae: [r.val_mae_throttle, r.val_mae_brake, r.val_mae_steer],
                elapsed_s: r.elapsed_s,
                windows_per_s: r.windows_per_s,
            })
        })
        .collect()
}

/// `{:.6}`, as `metrics.csv` has always written it (NaN stays `NaN`).
pub(crate) fn fixed6<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&format!("{v:.6}"))
}

fn fixed1<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&format!("{v:.1}"))
}

/// What the loop reports to its caller after every step.
pub struct Progress<'a> {
    /// Steps done.
    pub step: usize,
    /// Steps in all.
    pub steps: usize,
    /// This step's loss.
    pub train_loss: f64,
    /// The evaluation this step ran, if any.
    pub evaluated: Option<&'a HistoryRow>,
}

/// A finished training run.
pub struct Outcome {
    /// The trained model.
    pub model: Model,
    /// Every evaluation.
    pub history: Vec<HistoryRow>,
    /// Wall time of the training steps alone (evaluation excluded).
    pub train_seconds: f64,
    /// Training throughput.
    pub windows_per_s: f64,
}

fn target_tensor(b: &batch::Batch, device: &Device) -> Tensor<2> {
    Tensor::<2>::from_data(TensorData::new(b.target.clone(), [b.windows, 3]), device)
}

/// One optimisation step on a batch: the paper's loss, backward, Adam. Returns the updated
/// model and the batch's loss.
pub fn step(
    model: Model,
    optim: &mut ModuleOptimizer,
    b: &batch::Batch,
    learning_rate: f64,
    device: &Device,
) -> (Model, f64) {
    let loss = seed_loss(model.forward(b, device), target_tensor(b, device));
    let grads = GradientsParams::from_grads(loss.backward(), &model);
    let model = optim.step(learning_rate, model, grads);
    (model, loss.into_scalar::<f32>() as f64)
}

/// Predictions for `windows`, in order, from a model in validation mode.
pub fn predict(
    model: &Model,
    ds: &Dataset,
    windows: &[WindowRef],
    images: Images,
    batch: usize,
) -> Vec<[f32; 3]> {
    let m = model.valid();
    let device = m.head2.weight.val().device();
    let mut out = Vec::with_capacity(windows.len());
    for chunk in windows.chunks(batch.max(1)) {
        let b = batch::build(ds, chunk, images);
        let v = m
            .forward(&b, &device)
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32 actions");
        out.extend(v.chunks_exact(3).map(|a| [a[0], a[1], a[2]]));
    }
    out
}

/// The validation subset evaluated during training: the same windows every time.
fn eval_windows(c: &TrainConfig, val: &[WindowRef]) -> Vec<WindowRef> {
    let n = (c.train.eval_batches * c.train.batch).min(val.len());
    Sampler::new(val, c.train.run, c.train.seed ^ 0x5EED).next_batch(n)
}

fn evaluate(
    model: &Model,
    ds: &Dataset,
    windows: &[WindowRef],
    c: &TrainConfig,
) -> (f64, [f64; 3]) {
    let pred = predict(model, ds, windows, c.images(), c.train.batch);
    let target: Vec<[f32; 3]> = windows.iter().map(|w| ds.target(w)).collect();
    let device = Device::flex();
    let flat =
        |v: &[[f32; 3]]| Tensor::<2>::from_data(TensorData::new(v.concat(), [v.len(), 3]), &device);
    let loss: f32 = seed_loss(flat(&pred), flat(&target)).into_scalar();
    (loss as f64, crate::offline::mae(&pred, &target))
}

/// How a call to [`train`] begins and ends.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunControl {
    /// Continue from the latest checkpoint in `out/checkpoints` when there is one.
    pub resume: bool,
    /// Stop (with an error) once the checkpoint of this step is written: an interruption
    /// at a known place, for the resume test.
    pub stop_after: Option<usize>,
}

/// Train, from scratch or (`control.resume`) from the latest checkpoint. Checkpoints go
/// to `out/checkpoints/step_NNNNNN.*` ([`crate::checkpoint`]).
pub fn train(
    c: &TrainConfig,
    p: &Prepared,
    device: &Device,
    out: &Path,
    control: RunControl,
    on_step: &mut dyn FnMut(&Progress),
) -> Result<Outcome, String> {
    device.seed(c.train.seed);
    let checkpoints = out.join("checkpoints");
    std::fs::create_dir_all(&checkpoints)
        .map_err(|e| format!("{}: cannot create: {e}", checkpoints.display()))?;
    let restored = if control.resume {
        crate::checkpoint::latest(&checkpoints, c, device)?
    } else {
        None
    };
    let (mut model, mut optim, mut st) = match restored {
        Some(r) => (r.model, r.optim, r.state),
        None => (
            Model::new(&c.model, device),
            AdamConfig::new().init(),
            crate::checkpoint::LoopState::default(),
        ),
    };
    let mut sampler = Sampler::new(&p.split.train, c.train.run, c.train.seed);
    // The data order of the steps done: replayed from the seed (indices only, no data).
    for _ in 0..st.step {
        sampler.next_batch(c.train.batch);
    }
    let eval_set = eval_windows(c, &p.split.val);
    for step in st.step + 1..=c.train.steps {
        let t0 = Instant::now();
        let ws = sampler.next_batch(c.train.batch);
        let b = batch::build(&p.dataset, &ws, c.images());
        let loss_value;
        (model, loss_value) = self::step(model, &mut optim, &b, c.train.learning_rate, device);
        st.train_seconds += t0.elapsed().as_secs_f64();
        st.windows_done += ws.len();
        st.step = step;
        if !loss_value.is_finite() {
            return Err(format!(
                "training diverged at step {step}: the loss is {loss_value}; lower train.learning_rate"
            ));
        }
        st.loss_sum += loss_value;
        st.loss_n += 1;
        let mut evaluated = false;
        if step % c.train.eval_every == 0 || step == c.train.steps {
            let (val_loss, val_mae) = evaluate(&model, &p.dataset, &eval_set, c);
            st.history.push(HistoryRow {
                step,
                epoch: sampler.epoch,
                train_loss: st.loss_sum / st.loss_n as f64,
                val_loss,
                val_mae,
                elapsed_s: st.train_seconds,
                windows_per_s: st.windows_done as f64 / st.train_seconds,
            });
            (st.loss_sum, st.loss_n) = (0.0, 0);
            evaluated = true;
        }
        let stop = control.stop_after == Some(step);
        if step % c.train.checkpoint_every == 0 || step == c.train.steps || stop {
            crate::checkpoint::save(&checkpoints, c, &model, &optim, &st)?;
        }
        on_step(&Progress {
            step,
            steps: c.train.steps,
            train_loss: loss_value,
            evaluated: if evaluated { st.history.last() } else { None },
        });
        if stop {
            return Err(format!(
                "stopped after step {step} as asked (--stop-after-step); `--resume` continues"
            ));
        }
    }
    let (history, train_seconds, windows_done) = (st.history, st.train_seconds, st.windows_done);
    Ok(Outcome {
        model,
        history,
        train_seconds,
        windows_per_s: windows_done as f64 / train_seconds.max(1e-9),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[data]
dataset = "data/demos"
split = "per-recording"

[model]
rgb = true
lidar = true
waypoints = true
telemetry = true
conv_channels = [8, 8, 8]
dense_units = 8
d_model = 16
heads = 2
feed_forward = 16
blocks = 1
head_hidden = 8

[train]
seed = 1
steps = 10
batch = 4
learning_rate = 3e-3
run = 4
eval_every = 5
eval_batches = 1
checkpoint_every = 10
"#;

    #[test]
    fn a_good_config_parses_and_bad_keys_and_values_are_named() {
        let c = TrainConfig::parse(GOOD, "good.toml").unwrap();
        assert_eq!(c.model.d_model, 16);
        assert_eq!(c.data.val_share, 0.2);
        let e = TrainConfig::parse(&GOOD.replace("run = 4", "run = 4\nlr = 1"), "bad.toml")
            .unwrap_err();
        assert!(e.contains("bad.toml") && e.contains("lr"), "{e}");
        let e =
            TrainConfig::parse(&GOOD.replace("steps = 10", "steps = 0"), "bad.toml").unwrap_err();
        assert!(e.contains("train.steps"), "{e}");
        let e =
            TrainConfig::parse(&GOOD.replace("per-recording", "random"), "bad.toml").unwrap_err();
        assert!(e.contains("random"), "{e}");
        let e =
            TrainConfig::parse(&GOOD.replace("heads = 2", "heads = 3"), "bad.toml").unwrap_err();
        assert!(e.contains("model.heads"), "{e}");
    }

    #[test]
    fn a_missing_dataset_is_a_clear_error() {
        let c = TrainConfig::parse(GOOD, "good.toml").unwrap();
        let dir = std::env::temp_dir().join("roadtest-no-such-dataset");
        let e = prepare(&c, &dir).err().unwrap();
        assert!(
            e.contains("manifest.csv") && e.contains("roadtest collect"),
            "{e}"
        );
    }

    #[test]
    fn metrics_csv_reads_back_what_it_wrote_and_names_a_bad_row() {
        let rows = vec![HistoryRow {
            step: 50,
            epoch: 0,
            train_loss: 0.107010,
            val_loss: 0.074947,
            val_mae: [0.189809, 0.038845, 0.142893],
            elapsed_s: 172.6,
            windows_per_s: 118.5,
        }];
        let text = history_csv(&rows);
        let back = parse_history_csv(&text, "m.csv").unwrap();
        assert_eq!(history_csv(&back), text);
        let bad = text.replace("0.074947", "lots");
        let e = parse_history_csv(&bad, "m.csv").unwrap_err();
        assert!(e.contains("m.csv: row 1") && e.contains("val_loss"), "{e}");
    }
}
