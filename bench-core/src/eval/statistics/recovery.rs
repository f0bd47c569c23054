//! The recovery grid: success rate and time-to-recover per (dy, dpsi) offset, as one
//! value that feeds `recovery.csv`, the charts (`recovery_charts`) and the
//! terminal table. A
//! cell's interval is Wilson's over its trials (one per base point and seed, so per
//! cell); the grid's `all` row carries the run's headline interval, which resamples base
//! points ([`super::bootstrap`]).

use std::collections::BTreeMap;

use serde::Serialize;

use super::metrics::{self, CONFIDENCE, Estimate};
use super::summary::Aggregate;
use crate::eval::run::record::{EpisodeRecord, csv_text, ser_f6};

/// One cell of the recovery grid.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoveryCell {
    /// Lateral offset, m, positive to the right.
    pub dy_m: f64,
    /// Heading offset, deg, positive to the right.
    pub dpsi_deg: f64,
    /// Trials at this offset.
    pub trials: u64,
    /// Trials that recovered.
    pub successes: u64,
    /// successes / trials with its Wilson interval.
    pub rate: Estimate,
    /// Median time-to-recover of the successes, s.
    pub median_time_to_recover_s: f64,
    /// Time-to-recover of each success, s, ascending.
    pub times_to_recover_s: Vec<f64>,
}

/// A `recovery.csv` row.
#[derive(Serialize, Default)]
struct RecoveryRow {
    #[serde(serialize_with = "ser_f6")]
    dy_m: f64,
    #[serde(serialize_with = "ser_f6")]
    dpsi_deg: f64,
    trials: u64,
    successes: u64,
    #[serde(serialize_with = "ser_f6")]
    rate: f64,
    #[serde(serialize_with = "ser_f6")]
    rate_lo: f64,
    #[serde(serialize_with = "ser_f6")]
    rate_hi: f64,
    #[serde(serialize_with = "ser_f6")]
    median_time_to_recover_s: f64,
    interval: &'static str,
}

/// The grid: its axes (sorted) and its cells (sorted by dy, then dpsi).
#[derive(Debug, Clone, PartialEq)]
pub struct RecoveryGrid {
    /// Distinct lateral offsets, ascending.
    pub dys_m: Vec<f64>,
    /// Distinct heading offsets, ascending.
    pub dpsis_deg: Vec<f64>,
    /// Every cell with at least one trial.
    pub cells: Vec<RecoveryCell>,
    /// All trials (its offsets NaN), with the run's headline interval.
    pub overall: RecoveryCell,
    /// How the overall interval was made (`summary.csv`'s `interval`).
    pub overall_interval: &'static str,
}

/// How a cell's interval is made, as `recovery.csv` writes it.
pub const CELL_INTERVAL: &str = "wilson-per-cell";

impl RecoveryGrid {
    /// The grid of the recovery trials among `records`; `overall` aggregates them all.
    pub fn of(records: &[EpisodeRecord], overall: &Aggregate) -> Self {
        let mut groups: BTreeMap<(i64, i64), Vec<&EpisodeRecord>> = BTreeMap::new();
        for r in records {
            if let (Some(dy), Some(dpsi), Some(_)) = (r.dy_m, r.dpsi_deg, r.recovered) {
                // Keys in thousandths, so the map orders them numerically.
                groups
                    .entry(((dy * 1000.0).round() as i64, (dpsi * 1000.0).round() as i64))
                    .or_default()
                    .push(r);
            }
        }
        let cells: Vec<RecoveryCell> = groups
            .into_iter()
            .map(|((dy, dpsi), rs)| {
                let successes = rs.iter().filter(|r| r.recovered == Some(true)).count() as u64;
                let mut times: Vec<f64> = rs.iter().filter_map(|r| r.time_to_recover_s).collect();
                times.sort_by(f64::total_cmp);
                RecoveryCell {
                    dy_m: dy as f64 / 1000.0,
                    dpsi_deg: dpsi as f64 / 1000.0,
                    trials: rs.len() as u64,
                    successes,
                    rate: metrics::wilson(successes, rs.len() as u64, CONFIDENCE),
                    median_time_to_recover_s: metrics::median(&times),
                    times_to_recover_s: times,
                }
            })
            .collect();
        let mut dys_m: Vec<f64> = cells.iter().map(|c| c.dy_m).collect();
        let mut dpsis_deg: Vec<f64> = cells.iter().map(|c| c.dpsi_deg).collect();
        for v in [&mut dys_m, &mut dpsis_deg] {
            v.sort_by(f64::total_cmp);
            v.dedup();
        }
        let trials = overall
            .value("recovery_rate")
            .and_then(|v| v.count)
            .unwrap_or(0);
        let rate = overall.estimate("recovery_rate");
        Self {
            dys_m,
            dpsis_deg,
            cells,
            overall: RecoveryCell {
                dy_m: f64::NAN,
                dpsi_deg: f64::NAN,
                trials,
                successes: records.iter().filter(|r| r.recovered == Some(true)).count() as u64,
                rate,
                median_time_to_recover_s: overall.estimate("time_to_recover_median_s").value,
                times_to_recover_s: Vec::new(),
            },
            overall_interval: overall.interval.as_str(),
        }
    }

    /// The cell at (dy, dpsi), if it had trials.
    pub fn cell(&self, dy_m: f64, dpsi_deg: f64) -> Option<&RecoveryCell> {
        self.cells
            .iter()
            .find(|c| c.dy_m == dy_m && c.dpsi_deg == dpsi_deg)
    }

    /// `recovery.csv`.
    pub fn csv(&self) -> String {
        let row = |c: &RecoveryCell, interval| RecoveryRow {
            dy_m: c.dy_m,
            dpsi_deg: c.dpsi_deg,
            trials: c.trials,
            successes: c.successes,
            rate: c.rate.value,
            rate_lo: c.rate.lo,
            rate_hi: c.rate.hi,
            median_time_to_recover_s: c.median_time_to_recover_s,
            interval,
        };
        let rows =
            self.cells.iter().map(|c| row(c, CELL_INTERVAL)).chain(
                (self.overall.trials > 0).then(|| row(&self.overall, self.overall_interval)),
            );
        csv_text(rows, RecoveryRow::default())
    }

    /// The terminal table: successes/trials per cell, rows dpsi, columns dy.
    pub fn table(&self) -> String {
        let mut s = String::from(
            "recovery rate (successes/trials) by offset; dy, dpsi positive to the right\n",
        );
        s.push_str(&format!("{:>12}", "dpsi \\ dy"));
        for dy in &self.dys_m {
            s.push_str(&format!("{:>12}", format!("{dy:+} m")));
        }
        s.push('\n');
        for dpsi in &self.dpsis_deg {
            s.push_str(&format!("{:>12}", format!("{dpsi:+} deg")));
            for dy in &self.dys_m {
                let text = self
                    .cell(*dy, *dpsi)
                    .map_or("-".to_string(), |c| format!("{}/{}", c.successes, c.trials));
                s.push_str(&format!("{text:>12}"));
            }
            s.push('\n');
        }
        s
    }
}
