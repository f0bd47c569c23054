//! The trainer's error: a file it reads or writes (dataset, recording, checkpoint,
//! history) named with what is wrong in it, or a capture that could not be driven.

use std::path::{Path, PathBuf};

/// What went wrong in the trainer; every variant names the file, or the recording, at
/// fault.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file or folder could not be read, written or created.
    #[error("{}: cannot {action}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// `read`, `write`, `create`, `rename`.
        action: &'static str,
        /// The system's reason.
        source: std::io::Error,
    },
    /// An output could not be written atomically.
    #[error(transparent)]
    Write(#[from] bench_core::fsutil::WriteError),
    /// A file (or its part: a key, a column, a line, a tensor) is not what it must be.
    #[error("{origin}: {message}")]
    Format {
        /// The file, with the line or tensor where one is at fault.
        origin: String,
        /// What is wrong, and what was expected.
        message: String,
    },
    /// A capture's route cannot be planned from its spawn point.
    #[error("no route: {0}")]
    Route(#[from] bench_core::world::map::RouteError),
    /// The expert gave no action (a bug: it reads only the privileged state).
    #[error("the expert: {0}")]
    Expert(#[from] bench_core::episode::policy::PolicyError),
    /// The worker pool could not be built.
    #[error("worker threads: {0}")]
    Threads(#[from] rayon::ThreadPoolBuildError),
}

impl DataError {
    /// An [`DataError::Io`] maker for `path`: `.map_err(DataError::io(path, "read"))`.
    pub fn io(path: &Path, action: &'static str) -> impl FnOnce(std::io::Error) -> Self + use<> {
        let path = path.to_path_buf();
        move |source| Self::Io {
            path,
            action,
            source,
        }
    }

    /// A [`DataError::Format`] of `origin` (a path, or a path and line).
    pub fn format(origin: impl std::fmt::Display, message: impl Into<String>) -> Self {
        Self::Format {
            origin: origin.to_string(),
            message: message.into(),
        }
    }
}
