//! The one error type of the TOML files the suite reads (protocols, town specs, vehicle
//! specs), and reading them: every message names the file, and the key where one is at
//! fault, with what was expected.

use std::path::Path;

/// Why a configuration file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file (or folder) cannot be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: String,
        /// The system's reason.
        source: std::io::Error,
    },
    /// The text is not TOML of the expected shape (unknown key, wrong type, missing table).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// What the TOML parser said.
        message: String,
    },
    /// A key holds a value the suite cannot use.
    #[error("{path}: key `{key}`: {message}")]
    Value {
        /// The file.
        path: String,
        /// The dotted key, e.g. `recovery.dy_m`.
        key: String,
        /// What was expected.
        message: String,
    },
}

impl ConfigError {
    /// A bad value of `key` in `path`.
    pub fn value(path: &str, key: &str, message: impl Into<String>) -> Self {
        Self::Value {
            path: path.to_string(),
            key: key.to_string(),
            message: message.into(),
        }
    }
}

/// The text of `path`.
pub fn read(path: &Path) -> Result<String, ConfigError> {
    crate::fsutil::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.display().to_string(),
        source,
    })
}

/// `text` (from `path`) parsed as `T`.
pub fn parse<T: serde::de::DeserializeOwned>(path: &str, text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_string(),
        message: e.to_string().trim_end().to_string(),
    })
}
