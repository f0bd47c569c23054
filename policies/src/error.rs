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
