//! A training configuration file (`training/configs/*.toml`): its `[data]`, `[model]` and
//! `[train]` tables, parsed and checked once, errors naming the file and the key.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::batch::Images;
use crate::model::ModelConfig;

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
    pub fn parse(text: &str, source: &str) -> Result<Self, ConfigError> {
        let c: Self = toml::from_str(text).map_err(|e| ConfigError::Format {
            file: source.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        c.model.check().map_err(|e| ConfigError::Key {
            file: source.to_string(),
            key: e.key,
            message: e.message,
        })?;
        let bad = |key: &str, message: &str| ConfigError::Key {
            file: source.to_string(),
            key: key.to_string(),
            message: message.to_string(),
        };
        let t = &c.train;
        for (key, v) in [
            ("train.steps", t.steps),
            ("train.batch", t.batch),
            ("train.run", t.run),
            ("train.eval_every", t.eval_every),
            ("train.eval_batches", t.eval_batches),
            ("train.checkpoint_every", t.checkpoint_every),
        ] {
            if v == 0 {
                return Err(bad(key, "must be at least 1"));
            }
        }
        if !(t.learning_rate > 0.0 && t.learning_rate.is_finite()) {
            return Err(bad("train.learning_rate", "must be a positive number"));
        }
        if !(0.0..1.0).contains(&c.data.val_share) || c.data.val_share == 0.0 {
            return Err(bad("data.val_share", "must be in (0, 1)"));
        }
        if let Some(m) = c.data.minutes
            && !(m > 0.0 && m.is_finite())
        {
            return Err(bad("data.minutes", "must be a positive number"));
        }
        Ok(c)
    }

    /// Read and check a config file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text =
            bench_core::fsutil::read_to_string(path).map_err(|source| ConfigError::Read {
                path: path.to_path_buf(),
                source,
            })?;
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

/// A training config that cannot be used: names the file and, where one key is at fault,
/// the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The system's reason.
        source: std::io::Error,
    },
    /// Not a config: TOML syntax, an unknown key, a wrong type, or a model that cannot be
    /// built (the message names the key).
    #[error("{file}: {message}")]
    Format {
        /// The file (or what stands for it, such as a study's cell).
        file: String,
        /// What is wrong, and what was expected.
        message: String,
    },
    /// A key whose value is out of range.
    #[error("{file}: {key}: {message}")]
    Key {
        /// The file.
        file: String,
        /// The key, as `table.key`.
        key: String,
        /// What was expected.
        message: String,
    },
}
