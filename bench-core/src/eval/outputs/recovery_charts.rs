//! The recovery grid's three pictures, each a [`Chart`](crate::viz::Chart) written as
//! PNG and SVG: the heat map of rates by (dy, dpsi), the recovery curve (rate against dy,
//! one line per dpsi, with each cell's Wilson band) and the time-to-recover
//! distribution (share of trials recovered within t, one line per dpsi).

use crate::eval::run::protocol::RecoverySection;
use crate::eval::statistics::recovery::RecoveryGrid;
use crate::viz::{HeatCell, Heatmap, Legend, LineChart, Series};

/// What "recovered" means, for the small print under each picture.
fn definition(rule: &RecoverySection) -> String {
    format!(
        "recovered: within {} s of the offset start, |e_y| < {} m and |e_psi| < {} deg held for {} s, no collision; offsets positive to the right",
        rule.window_s, rule.e_y_tol_m, rule.e_psi_tol_deg, rule.hold_s
    )
}

fn headline(grid: &RecoveryGrid) -> String {
    let o = &grid.overall;
    format!(
        "{:.3} [{:.3}, {:.3}] over {} trials",
        o.rate.value, o.rate.lo, o.rate.hi, o.trials
    )
}

fn signed(v: f64) -> String {
    format!("{v:+}")
}

impl RecoveryGrid {
    /// Rates by offset: columns dy, rows dpsi (most negative at the bottom), each cell
    /// with its rate and successes/trials.
    pub fn heatmap(&self, name: &str, rule: &RecoverySection) -> Heatmap {
        let cells = self
            .cells
            .iter()
            .filter_map(|c| {
                let col = self.dys_m.iter().position(|d| *d == c.dy_m)?;
                let row = self.dpsis_deg.iter().position(|d| *d == c.dpsi_deg)?;
                Some(HeatCell {
                    col,
                    row,
                    value: c.rate.value,
                    label: format!("{:.0} %", 100.0 * c.rate.value),
                    detail: format!("{}/{}", c.successes, c.trials),
                })
            })
            .collect();
        Heatmap {
            title: format!("{name}: recovery rate by offset, {}", headline(self)),
            x_label: "lateral offset dy (m)".into(),
            y_label: "heading offset dpsi (deg)".into(),
            columns: self.dys_m.iter().copied().map(signed).collect(),
            rows: self.dpsis_deg.iter().copied().map(signed).collect(),
            scale_label: "recovery rate".into(),
            cells,
            note: definition(rule),
        }
    }

    /// Recovery rate against dy, one line per dpsi, each point's 95 % Wilson band.
    pub fn curve(&self, name: &str, rule: &RecoverySection) -> LineChart {
        let series: Vec<Series> = self
            .dpsis_deg
            .iter()
            .map(|&dpsi| {
                let cells: Vec<_> = self.cells.iter().filter(|c| c.dpsi_deg == dpsi).collect();
                Series {
                    name: format!("dpsi {dpsi:+} deg"),
                    points: cells.iter().map(|c| (c.dy_m, c.rate.value)).collect(),
                    band: cells
                        .iter()
                        .map(|c| (c.dy_m, c.rate.lo, c.rate.hi))
                        .collect(),
                    steps: false,
                    markers: true,
                }
            })
            .collect();
        let (lo, hi) = match (self.dys_m.first(), self.dys_m.last()) {
            (Some(lo), Some(hi)) if hi > lo => (*lo, *hi),
            _ => (-1.0, 1.0),
        };
        let pad = 0.04 * (hi - lo);
        LineChart {
            title: format!("{name}: recovery curve, {}", headline(self)),
            x_label: "lateral offset dy (m)".into(),
            y_label: "recovery rate (95 % Wilson band per offset)".into(),
            x_range: (lo - pad)..(hi + pad),
            y_range: 0.0..1.04,
            y_log: false,
            x_log: false,
            series,
            legend: Legend::LowerMiddle,
            note: definition(rule),
            size_px: None,
        }
    }

    /// The distribution of time-to-recover: for each dpsi, the share of its trials
    /// recovered within t. A line ends below 1 by the share that never recovered.
    pub fn time_to_recover(&self, name: &str, rule: &RecoverySection) -> LineChart {
        let series: Vec<Series> = self
            .dpsis_deg
            .iter()
            .map(|&dpsi| {
                let cells: Vec<_> = self.cells.iter().filter(|c| c.dpsi_deg == dpsi).collect();
                let trials: u64 = cells.iter().map(|c| c.trials).sum();
                let mut times: Vec<f64> = cells
                    .iter()
                    .flat_map(|c| c.times_to_recover_s.iter().copied())
                    .collect();
                times.sort_by(f64::total_cmp);
                let share = |k: usize| k as f64 / trials.max(1) as f64;
                let points = std::iter::once((0.0, 0.0))
                    .chain(times.iter().enumerate().map(|(k, t)| (*t, share(k + 1))))
                    .chain(std::iter::once((rule.window_s, share(times.len()))))
                    .collect();
                Series {
                    name: format!("dpsi {dpsi:+} deg ({trials} trials)"),
                    points,
                    steps: true,
                    ..Series::default()
                }
            })
            .collect();
        LineChart {
            title: format!(
                "{name}: time to recover, median {:.2} s",
                self.overall.median_time_to_recover_s
            ),
            x_label: "time since the offset start (s)".into(),
            y_label: "share of trials recovered".into(),
            x_range: 0.0..rule.window_s,
            y_range: 0.0..1.04,
            y_log: false,
            x_log: false,
            series,
            legend: Legend::LowerRight,
            note: definition(rule),
            size_px: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::statistics::metrics;
    use crate::eval::statistics::recovery::RecoveryCell;

    fn cell(dy_m: f64, dpsi_deg: f64, successes: u64, times: &[f64]) -> RecoveryCell {
        RecoveryCell {
            dy_m,
            dpsi_deg,
            trials: 4,
            successes,
            rate: metrics::wilson(successes, 4, 0.95),
            median_time_to_recover_s: metrics::median(times),
            times_to_recover_s: times.to_vec(),
        }
    }

    fn grid() -> RecoveryGrid {
        let cells = vec![
            cell(-1.0, 0.0, 4, &[1.0, 1.5, 2.0, 2.5]),
            cell(1.0, 0.0, 2, &[0.5, 3.0]),
        ];
        let overall = RecoveryCell {
            dy_m: f64::NAN,
            dpsi_deg: f64::NAN,
            ..cell(0.0, 0.0, 6, &[])
        };
        RecoveryGrid {
            dys_m: vec![-1.0, 1.0],
            dpsis_deg: vec![0.0],
            cells,
            overall: RecoveryCell {
                trials: 8,
                ..overall
            },
            overall_interval: "cluster-bootstrap",
        }
    }

    fn rule() -> RecoverySection {
        RecoverySection {
            dy_m: vec![-1.0, 1.0],
            dpsi_deg: vec![0.0],
            window_s: 5.0,
            hold_s: 1.0,
            e_y_tol_m: 0.5,
            e_psi_tol_deg: 5.0,
        }
    }

    #[test]
    fn the_curve_has_one_line_per_heading_with_each_cells_wilson_band() {
        let c = grid().curve("p", &rule());
        assert_eq!(c.series.len(), 1);
        let s = &c.series[0];
        assert_eq!(s.points, vec![(-1.0, 1.0), (1.0, 0.5)]);
        let w = metrics::wilson(2, 4, 0.95);
        assert_eq!(s.band[1], (1.0, w.lo, w.hi));
        assert!(c.title.contains("8 trials"), "{}", c.title);
    }

    #[test]
    fn the_time_distribution_counts_failures_and_reaches_the_window() {
        let c = grid().time_to_recover("p", &rule());
        let s = &c.series[0];
        // 6 of 8 trials recovered, at these times, in order; then flat to the window.
        let ys: Vec<f64> = s.points.iter().map(|p| p.1).collect();
        assert_eq!(ys, vec![0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.75]);
        let xs: Vec<f64> = s.points.iter().map(|p| p.0).collect();
        assert_eq!(xs, vec![0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 5.0]);
        assert!(s.steps);
    }

    #[test]
    fn the_heatmap_puts_each_cell_at_its_offset_with_its_words() {
        let h = grid().heatmap("p", &rule());
        assert_eq!(h.columns, vec!["-1", "+1"]);
        assert_eq!(h.rows, vec!["+0"]);
        assert_eq!(h.cells[1].col, 1);
        assert_eq!(h.cells[1].label, "50 %");
        assert_eq!(h.cells[1].detail, "2/4");
        assert!(h.note.contains("within 5 s"), "{}", h.note);
    }
}
