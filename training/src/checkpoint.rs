//! Checkpoints a killed training run resumes from: at step N, `checkpoints/step_N.bpk`
//! (the weights), `step_N.optim` (Adam's moments and step count), `step_N.history.csv`
//! (the evaluations so far) and, written last, `step_N.state.toml` (the counters and the
//! key of the configuration). A checkpoint counts only once its state file exists, so a
//! run killed while writing one resumes from the one before. The data order is not
//! stored: the sampler is replayed N batches from its seed, which draws no data.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::tensor::Device;
use serde::Deserialize;

use crate::config::TrainConfig;
use crate::error::DataError;
use crate::history::{self, HistoryRow};
use crate::model::Model;

/// What the loop carries from step to step besides the weights and the optimiser.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LoopState {
    /// Steps done.
    pub step: usize,
    /// Wall time of the training steps so far (evaluation excluded), s.
    pub train_seconds: f64,
    /// Windows trained on so far.
    pub windows_done: usize,
    /// Sum and count of the training losses since the last evaluation.
    pub loss_sum: f64,
    /// See `loss_sum`.
    pub loss_n: usize,
    /// Every evaluation so far.
    pub history: Vec<HistoryRow>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StateFile {
    step: usize,
    config_key: String,
    train_seconds: f64,
    windows_done: usize,
    loss_sum: f64,
    loss_n: usize,
}

/// The configuration's identity for resuming: everything but `train.steps`, so a run may
/// be resumed to more steps than it first asked for.
pub fn config_key(c: &TrainConfig) -> String {
    let mut c = c.clone();
    c.train.steps = 0;
    bench_core::fsutil::sha256_hex(format!("{c:?}").as_bytes())
}

fn stem(dir: &Path, step: usize) -> PathBuf {
    dir.join(format!("step_{step:06}"))
}

fn with_ext(stem: &Path, ext: &str) -> PathBuf {
    PathBuf::from(format!("{}.{ext}", stem.display()))
}

/// Write the checkpoint of `state` into `dir`.
pub fn save(
    dir: &Path,
    c: &TrainConfig,
    model: &Model,
    optim: &ModuleOptimizer,
    state: &LoopState,
) -> Result<(), DataError> {
    let s = stem(dir, state.step);
    let model_path = with_ext(&s, "bpk");
    model.clone().save_file(&model_path).map_err(|e| {
        DataError::format(
            model_path.display(),
            format!("cannot write checkpoint: {e:?}"),
        )
    })?;
    let optim_path = with_ext(&s, "optim");
    optim.save(&optim_path).map_err(|e| {
        DataError::format(
            optim_path.display(),
            format!("cannot write optimiser state: {e:?}"),
        )
    })?;
    let write = |path: PathBuf, bytes: &[u8]| -> Result<(), DataError> {
        Ok(bench_core::fsutil::write(&path, bytes)?)
    };
    write(
        with_ext(&s, "history.csv"),
        history::history_csv(&state.history).as_bytes(),
    )?;
    // `{:?}` writes an f64 so that it parses back to the same bits (the losses are finite:
    // the loop stops on a non-finite one).
    let text = format!(
        "step = {}\nconfig_key = {:?}\ntrain_seconds = {:?}\nwindows_done = {}\nloss_sum = {:?}\nloss_n = {}\n",
        state.step,
        config_key(c),
        state.train_seconds,
        state.windows_done,
        state.loss_sum,
        state.loss_n
    );
    write(with_ext(&s, "state.toml"), text.as_bytes())
}

/// A checkpoint read back: weights, optimiser and loop state.
pub struct Restored {
    /// The model with the checkpoint's weights.
    pub model: Model,
    /// Adam with the checkpoint's moments.
    pub optim: ModuleOptimizer,
    /// The counters and history.
    pub state: LoopState,
}

/// The latest complete checkpoint in `dir` of configuration `c`, if any. A checkpoint of
/// another configuration is an error naming what to do.
pub fn latest(dir: &Path, c: &TrainConfig, device: &Device) -> Result<Option<Restored>, DataError> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(None);
    };
    let step = entries
        .filter_map(|e| {
            let name = e.ok()?.file_name().to_string_lossy().into_owned();
            name.strip_prefix("step_")?
                .strip_suffix(".state.toml")?
                .parse::<usize>()
                .ok()
        })
        .max();
    let Some(step) = step else { return Ok(None) };
    let s = stem(dir, step);
    let state_path = with_ext(&s, "state.toml");
    let read = |p: &Path| bench_core::fsutil::read_to_string(p).map_err(DataError::io(p, "read"));
    let file: StateFile = toml::from_str(&read(&state_path)?)
        .map_err(|e| DataError::format(state_path.display(), e.to_string().trim_end()))?;
    if file.config_key != config_key(c) {
        return Err(DataError::format(
            state_path.display(),
            "a checkpoint of another configuration (only train.steps may change between a run and its resume); pass --force to start over",
        ));
    }
    let history_path = with_ext(&s, "history.csv");
    let history =
        history::parse_history_csv(&read(&history_path)?, &history_path.display().to_string())?;
    let model_path = with_ext(&s, "bpk");
    let model = Model::new(&c.model, device)
        .try_load_file(&model_path)
        .map_err(|e| {
            DataError::format(
                model_path.display(),
                format!("cannot load the checkpoint: {e:?}"),
            )
        })?;
    let optim_path = with_ext(&s, "optim");
    let optim = AdamConfig::new().init().load(&optim_path).map_err(|e| {
        DataError::format(
            optim_path.display(),
            format!("cannot load the optimiser state: {e:?}"),
        )
    })?;
    Ok(Some(Restored {
        model,
        optim,
        state: LoopState {
            step: file.step,
            train_seconds: file.train_seconds,
            windows_done: file.windows_done,
            loss_sum: file.loss_sum,
            loss_n: file.loss_n,
            history,
        },
    }))
}
