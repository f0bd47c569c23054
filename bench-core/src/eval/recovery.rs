//! The recovery grid: success rate and time-to-recover per (dy, dpsi) offset, as one
//! value that feeds `recovery.csv`, the SVG and PNG pictures and the terminal table. A
//! cell's interval is Wilson's over its trials (one per base point and seed, so per
//! cell); the grid's `all` row carries the run's headline interval, which resamples base
//! points ([`super::bootstrap`]).

use std::collections::BTreeMap;

use serde::Serialize;

use super::metrics::{self, CONFIDENCE, Estimate};
use super::record::{EpisodeRecord, csv_text, ser_f6};
use super::summary::Aggregate;
use crate::viz;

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
                let times: Vec<f64> = rs.iter().filter_map(|r| r.time_to_recover_s).collect();
                RecoveryCell {
                    dy_m: dy as f64 / 1000.0,
                    dpsi_deg: dpsi as f64 / 1000.0,
                    trials: rs.len() as u64,
                    successes,
                    rate: metrics::wilson(successes, rs.len() as u64, CONFIDENCE),
                    median_time_to_recover_s: metrics::median(&times),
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

    /// The heat map as PNG: rows dpsi (top = most negative), columns dy.
    pub fn png(&self) -> Result<Vec<u8>, viz::VizError> {
        let (cols, rows) = (self.dys_m.len(), self.dpsis_deg.len());
        let mut values = vec![f64::NAN; cols * rows];
        for (j, dpsi) in self.dpsis_deg.iter().enumerate() {
            for (i, dy) in self.dys_m.iter().enumerate() {
                if let Some(c) = self.cell(*dy, *dpsi) {
                    values[j * cols + i] = c.rate.value;
                }
            }
        }
        viz::heatmap_png(cols, rows, &values, &rate_rgb)
    }

    /// The heat map as SVG, each cell labelled with rate and trials.
    pub fn svg(&self, title: &str) -> String {
        recovery_svg(title, self)
    }
}

/// The recovery heatmap as SVG: rows dpsi (top = most negative), columns dy, each cell
/// coloured by its rate and labelled with rate and trials.
fn recovery_svg(title: &str, grid: &RecoveryGrid) -> String {
    let (dys, dpsis, cells) = (&grid.dys_m, &grid.dpsis_deg, &grid.cells);
    let (cw, ch, left, top) = (90.0, 56.0, 110.0, 60.0);
    let w = left + cw * dys.len() as f64 + 20.0;
    let h = top + ch * dpsis.len() as f64 + 50.0;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.0}\" height=\"{h:.0}\" font-family=\"sans-serif\" font-size=\"13\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{left}\" y=\"24\" font-size=\"15\">{}</text>\n",
        xml(title)
    );
    for (i, dy) in dys.iter().enumerate() {
        s.push_str(&format!(
            "<text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"middle\">dy {dy:+} m</text>\n",
            left + cw * (i as f64 + 0.5),
            top - 8.0
        ));
    }
    for (j, dpsi) in dpsis.iter().enumerate() {
        s.push_str(&format!(
            "<text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"end\">dpsi {dpsi:+} deg</text>\n",
            left - 8.0,
            top + ch * (j as f64 + 0.5) + 4.0
        ));
    }
    for c in cells {
        let i = dys.iter().position(|d| *d == c.dy_m).expect("axis");
        let j = dpsis.iter().position(|d| *d == c.dpsi_deg).expect("axis");
        let [r, g, b] = rate_rgb(c.rate.value);
        let (x, y) = (left + cw * i as f64, top + ch * j as f64);
        s.push_str(&format!(
            "<rect x=\"{x:.0}\" y=\"{y:.0}\" width=\"{cw:.0}\" height=\"{ch:.0}\" fill=\"rgb({r},{g},{b})\" stroke=\"white\"/>\n\
             <text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"middle\">{:.0} %</text>\n\
             <text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"middle\" font-size=\"11\">{}/{}</text>\n",
            x + cw / 2.0,
            y + ch / 2.0,
            100.0 * c.rate.value,
            x + cw / 2.0,
            y + ch / 2.0 + 16.0,
            c.successes,
            c.trials
        ));
    }
    s.push_str(&format!(
        "<text x=\"{left}\" y=\"{:.0}\" font-size=\"11\">recovery rate: within 5 s reach |e_y| &lt; 0.5 m and |e_psi| &lt; 5 deg, hold 1 s, no collision; offsets positive to the right</text>\n</svg>\n",
        h - 18.0
    ));
    s
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Red (0) through yellow to green (1).
pub fn rate_rgb(rate: f64) -> [u8; 3] {
    if !rate.is_finite() {
        return [200, 200, 200];
    }
    let r = rate.clamp(0.0, 1.0);
    let (lo, mid, hi) = (
        [215.0, 70.0, 60.0],
        [240.0, 210.0, 90.0],
        [70.0, 170.0, 90.0],
    );
    let (a, b, t) = if r < 0.5 {
        (lo, mid, r * 2.0)
    } else {
        (mid, hi, r * 2.0 - 1.0)
    };
    [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * t).round() as u8)
}
