//! The files of a study's report, each sink formatting the one [`StudyResults`]:
//!
//! - [`Csv`]: `cells.csv` (a row per cell, evaluation and metric: the run's own estimate),
//!   `settings.csv` (per setting: the mean over training seeds with its hierarchical
//!   interval), `power_law.csv` (where the study varies data minutes),
//!   `perturb_effects.csv` (where it evaluates perturbations) and `differences.csv` (each
//!   setting against the reference).
//! - [`Charts`]: `EVAL-METRIC.png/.svg` (a headline metric against minutes on a log axis),
//!   `offsets-EVAL.png/.svg` (recovery rate by |offset|) and
//!   `perturb-PROTOCOL-METRIC.png/.svg` (settings x perturbations).
//! - [`Markdown`]: `report.md`, the headline metrics as tables.
//! - [`Html`]: `report.html`, those tables and the charts as one self-contained page.
//!
//! A new table is a field of [`StudyResults`] (computed once) and a few lines in the sink
//! that shows it; no sink computes a statistic.

mod charts;
mod html;
mod markdown;
mod tables;

use super::StudyError;
use super::results::StudyResults;
use crate::eval::run::record::f6;

/// A report's named files, in order.
pub type Files = Vec<(String, Vec<u8>)>;

/// One kind of output of a study's report.
pub trait Sink {
    /// The files this sink makes of `results`: (file name, bytes).
    fn files(&self, results: &StudyResults) -> Result<Files, StudyError>;
}

/// The CSV tables.
pub struct Csv;
/// The charts, each as PNG and SVG.
pub struct Charts;
/// `report.md`.
pub struct Markdown;
/// `report.html`.
pub struct Html;

/// Every sink a report writes, in the order it writes them.
pub const SINKS: [&dyn Sink; 4] = [&Csv, &Charts, &Markdown, &Html];

/// A CSV number: six decimals, empty for NaN.
fn num(v: f64) -> String {
    if v.is_nan() { String::new() } else { f6(v) }
}

/// A signed effect to three decimals; one too small for them in two significant digits,
/// so a tiny but one-signed effect does not read as "-0.000".
fn signed(v: f64) -> String {
    if v != 0.0 && v.abs() < 5e-4 {
        format!("{v:+.1e}")
    } else if v == 0.0 {
        "0.000".into()
    } else {
        format!("{v:+.3}")
    }
}

#[cfg(test)]
mod tests {
    use super::signed;

    #[test]
    fn effects_are_signed_and_tiny_ones_keep_their_sign() {
        assert_eq!(signed(0.0421), "+0.042");
        assert_eq!(signed(-0.349), "-0.349");
        assert_eq!(signed(0.0), "0.000");
        assert_eq!(signed(-2.1e-5), "-2.1e-5");
        assert_eq!(signed(3e-4), "+3.0e-4");
    }
}
