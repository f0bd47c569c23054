//! Studies: a grid of train-and-evaluate cells and what their finished runs say together.
//!
//! 1. [`plan`] — the study file (`scenarios/studies/NAME.toml`) and its expansion into
//!    cells (one model each), the cells' folder layout and their evaluation labels.
//! 2. [`results`] — one value, [`StudyResults`], computed once from the finished cells:
//!    each cell's own estimates, the per-setting estimates across training seeds, the
//!    power-law fits against data minutes, recovery by offset, the paired effects of
//!    evaluation-time perturbations ([`effects`]) and each setting against the reference
//!    ([`contrasts`]). The statistics across trained models are [`across_models`].
//! 3. [`sinks`] — the files a report writes from that one value: CSV tables, charts and
//!    `report.md`, each a [`Sink`] (one measurement, many reports).
//! 4. [`configs`] — the training config and perturbed protocols a cell runs with.
//! 5. [`reuse`] — a finished cell's model given to a cell with the same training.
//! 6. [`commands`] — the `roadtest` commands a cell runs (collect, train, evaluate) and
//!    the `cell.toml` that marks it done.
//!
//! Must not touch: training, collection and evaluation themselves (a study's cells run as
//! the `roadtest` binary's own subcommands, in child processes the CLI starts), command-line
//! parsing and printing.

pub mod across_models;
pub mod commands;
pub mod configs;
pub mod contrasts;
pub mod effects;
pub mod finished;
pub mod plan;
pub mod results;
pub mod reuse;
pub mod sinks;

use std::path::{Path, PathBuf};

pub use finished::Finished;
pub use plan::{CELL_DONE, Cell, NO_PERTURB, Study, eval_label, eval_labels, progress};
pub use results::StudyResults;
pub use sinks::{Charts, Csv, Markdown, SINKS, Sink};

/// Why a study's report or reuse could not be made; names the file or the setting.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A file of a finished cell could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file could not be written or copied.
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        /// The file or folder.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A report file could not be written.
    #[error(transparent)]
    Output(#[from] crate::fsutil::WriteError),
    /// A cell's `episodes.csv` does not parse.
    #[error(transparent)]
    Records(#[from] crate::eval::run::record::RecordError),
    /// The statistics refused the data (models of a setting disagree in their episodes).
    #[error("{0}")]
    Statistics(String),
    /// A config text is not TOML.
    #[error("{0}")]
    Config(String),
    /// A chart could not be drawn.
    #[error(transparent)]
    Chart(#[from] crate::viz::VizError),
    /// A CSV table could not be written.
    #[error("writing a CSV table: {0}")]
    Csv(String),
}

impl StudyError {
    pub(crate) fn read(path: &Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Read {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn write(path: &Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Write {
            path: path.to_path_buf(),
            source,
        }
    }
}

impl From<csv::Error> for StudyError {
    fn from(e: csv::Error) -> Self {
        Self::Csv(e.to_string())
    }
}

/// What a written report holds: the files, in the order the sinks wrote them, and how many
/// cells it joined.
pub struct Written {
    /// Finished cells joined.
    pub cells_done: usize,
    /// Every file written, as paths under the report folder.
    pub files: Vec<String>,
}

/// Compute the report of `study` (its folder `out`) once and write every sink's files into
/// `dir`.
pub fn write_report(study: &Study, out: &Path, dir: &Path) -> Result<Written, StudyError> {
    let finished = finished::load(study, out)?;
    let results = StudyResults::compute(study, &finished)?;
    let mut files = Vec::new();
    for sink in SINKS {
        for (name, bytes) in sink.files(&results)? {
            let path = dir.join(&name);
            crate::fsutil::write(&path, &bytes)?;
            files.push(path.display().to_string());
        }
    }
    Ok(Written {
        cells_done: finished.len(),
        files,
    })
}
