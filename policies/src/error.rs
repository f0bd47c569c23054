//! Errors of a policy's files (its `policy.toml`, reference `.npy` arrays): each names the
//! file and, where one key is at fault, the key.

use std::path::PathBuf;

/// A policy file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The system's reason.
        source: std::io::Error,
    },
    /// The file is not the format it must be (TOML, `.npy`).
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, and what was expected.
        message: String,
    },
    /// A key has a value the contract does not accept.
    #[error("{}: key `{key}`: {message}", path.display())]
    Key {
        /// The file.
        path: PathBuf,
        /// The key, as `table.key`.
        key: String,
        /// What is wrong, and what was expected.
        message: String,
    },
}

/// A `.npy` file's bytes that are not a float32 array in C order.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct NpyError(pub String);

/// A model graph that cannot be loaded, does not fit the contract, or fails to run.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ModelError {
    /// A graph's declared inputs or outputs do not fit the contract or its manifest.
    #[error("{}: {message}", path.display())]
    Contract {
        /// The graph file.
        path: PathBuf,
        /// Which tensor is at fault, and what was expected.
        message: String,
    },
    /// An engine cannot read, optimise or plan the graph file.
    #[error("{}: {message}", path.display())]
    Load {
        /// The graph file.
        path: PathBuf,
        /// The engine's reason.
        message: String,
    },
    /// The engine itself is unavailable (ONNX Runtime's library).
    #[error("{0}")]
    Engine(String),
    /// A run of a loaded graph failed.
    #[error("{0}")]
    Run(String),
}

impl ModelError {
    /// A [`ModelError::Contract`] for the graph at `path`.
    pub fn contract(path: &std::path::Path, message: impl Into<String>) -> Self {
        Self::Contract {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    /// A [`ModelError::Load`] for the graph at `path`.
    pub fn load(path: &std::path::Path, message: impl Into<String>) -> Self {
        Self::Load {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// A failed run of a graph fails the episode it was asked for.
impl From<ModelError> for bench_core::episode::policy::PolicyError {
    fn from(e: ModelError) -> Self {
        Self::Failed(e.to_string())
    }
}
