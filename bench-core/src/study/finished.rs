//! A study's finished cells as the statistics read them: each done cell's episodes per
//! evaluation, grouped into settings. What [`super::results`] and the computations it
//! calls ([`super::effects`], [`super::contrasts`]) share.

use std::collections::BTreeMap;
use std::path::Path;

use super::StudyError;
use super::across_models::SeedEstimate;
use super::plan::{CELL_DONE, Cell, Study, eval_labels};
use crate::eval::{EpisodeRecord, parse_episodes_csv};

/// A finished cell's episodes, by evaluation label.
pub struct Finished<'a> {
    /// The cell.
    pub cell: &'a Cell,
    /// Its episodes per evaluation label.
    pub runs: BTreeMap<String, Vec<EpisodeRecord>>,
}

/// A setting and its finished models, in the study's order.
pub type Setting<'a> = (&'a Cell, Vec<&'a Finished<'a>>);

/// Per-setting estimates by (setting, evaluation label, metric).
pub type Estimates = BTreeMap<(String, String, &'static str), SeedEstimate>;

/// Headline metrics per evaluation label.
pub type Heads = Vec<(String, &'static [&'static str])>;

/// The finished cells of `study` in its folder `out`, with their episodes.
pub fn load<'a>(study: &'a Study, out: &Path) -> Result<Vec<Finished<'a>>, StudyError> {
    let labels = eval_labels(study);
    let mut done = Vec::new();
    for cell in &study.cells {
        let dir = out.join("cells").join(&cell.name);
        if !dir.join(CELL_DONE).exists() {
            continue;
        }
        let mut runs = BTreeMap::new();
        for label in &labels {
            let path = dir.join("eval").join(label).join("episodes.csv");
            let text = crate::fsutil::read_to_string(&path).map_err(StudyError::read(&path))?;
            let records = parse_episodes_csv(&text, &path.display().to_string())?;
            runs.insert(label.clone(), records);
        }
        done.push(Finished { cell, runs });
    }
    Ok(done)
}

/// A stable stream number for a setting's resampling.
pub(crate) fn stream(parts: &[&str]) -> u64 {
    crate::seed::fnv1a(parts.join("\u{1f}").as_bytes())
}
