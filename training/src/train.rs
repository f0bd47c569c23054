//! Behavioural cloning: the loop (the paper's loss, Adam, evaluation every N steps on M
//! validation batches, checkpoints) and predictions for the offline metrics. The
//! configuration is [`crate::config`], the history it records [`crate::history`].

use std::path::Path;
use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};

use crate::batch::{self, Dataset, Images, Sampler};
use crate::config::{SplitKind, TrainConfig};
use crate::error::DataError;
use crate::history::HistoryRow;
use crate::holdout::{
    Split, WindowRef, held_out_route_split, per_recording_split, subset_by_minutes,
};
use crate::model::{Model, seed_loss};

/// The loaded dataset and its split.
pub struct Prepared {
    /// The dataset.
    pub dataset: Dataset,
    /// Its split.
    pub split: Split,
    /// Recordings used (indices into the manifest).
    pub recordings: Vec<usize>,
}

/// Why a training run stopped without a model.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The dataset or a checkpoint cannot be read or written.
    #[error(transparent)]
    Data(#[from] DataError),
    /// A non-finite loss.
    #[error("training diverged at step {step}: the loss is {loss}; lower train.learning_rate")]
    Diverged {
        /// The step whose loss it was.
        step: usize,
        /// The loss.
        loss: f64,
    },
    /// `RunControl::stop_after` reached (the checkpoint of that step is written).
    #[error("stopped after step {step} as asked (--stop-after-step); `--resume` continues")]
    Stopped {
        /// The last step done.
        step: usize,
    },
}

/// Load the dataset and split it as `c` says.
pub fn prepare(c: &TrainConfig, dataset_dir: &Path) -> Result<Prepared, DataError> {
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
        return Err(DataError::format(
            manifest.display(),
            format!(
                "the {:?} split has no training windows ({} recordings chosen)",
                c.data.split,
                recordings.len()
            ),
        ));
    }
    if split.val.is_empty() {
        return Err(DataError::format(
            manifest.display(),
            format!(
                "the {:?} split has no validation windows ({} recordings chosen); use more recordings or another split",
                c.data.split,
                recordings.len()
            ),
        ));
    }
    Ok(Prepared {
        dataset,
        split,
        recordings,
    })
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

/// What one training run was: the policy's name, its config (file, text, parsed), the
/// data it read, the run and the program revision. Packaging and the model card both
/// read it.
pub struct TrainedRun<'a> {
    /// The policy's name.
    pub name: &'a str,
    /// The training config file.
    pub config_path: &'a Path,
    /// Its text (model metadata; quoted in the card).
    pub config_text: &'a str,
    /// The parsed config.
    pub cfg: &'a TrainConfig,
    /// The data it trained on.
    pub prepared: &'a Prepared,
    /// The training run.
    pub outcome: &'a Outcome,
    /// The program's source revision (model metadata and card).
    pub revision: &'a str,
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

/// The model, optimiser and loop state a run starts from: its latest checkpoint when
/// resuming (and there is one), else a fresh model.
fn start(
    c: &TrainConfig,
    device: &Device,
    checkpoints: &Path,
    resume: bool,
) -> Result<(Model, ModuleOptimizer, crate::checkpoint::LoopState), DataError> {
    std::fs::create_dir_all(checkpoints).map_err(DataError::io(checkpoints, "create"))?;
    let restored = if resume {
        crate::checkpoint::latest(checkpoints, c, device)?
    } else {
        None
    };
    Ok(match restored {
        Some(r) => (r.model, r.optim, r.state),
        None => (
            Model::new(&c.model, device),
            AdamConfig::new().init(),
            crate::checkpoint::LoopState::default(),
        ),
    })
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
) -> Result<Outcome, TrainError> {
    device.seed(c.train.seed);
    let checkpoints = out.join("checkpoints");
    let (mut model, mut optim, mut st) = start(c, device, &checkpoints, control.resume)?;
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
            return Err(TrainError::Diverged {
                step,
                loss: loss_value,
            });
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
            return Err(TrainError::Stopped { step });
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
    use crate::config::TrainConfig;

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
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.toml") && e.contains("lr"), "{e}");
        let e = TrainConfig::parse(&GOOD.replace("steps = 10", "steps = 0"), "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("train.steps"), "{e}");
        let e = TrainConfig::parse(&GOOD.replace("per-recording", "random"), "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("random"), "{e}");
        let e = TrainConfig::parse(&GOOD.replace("heads = 2", "heads = 3"), "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("model.heads"), "{e}");
    }

    #[test]
    fn a_missing_dataset_is_a_clear_error() {
        let c = TrainConfig::parse(GOOD, "good.toml").unwrap();
        let dir = std::env::temp_dir().join("roadtest-no-such-dataset");
        let e = prepare(&c, &dir).err().unwrap().to_string();
        assert!(
            e.contains("manifest.csv") && e.contains("roadtest collect"),
            "{e}"
        );
    }
}
