//! Aggregation of episode records into `summary.csv` (per condition, with intervals) and
//! `recovery.csv` (per dy, dpsi), and the headline numbers CI thresholds and the
//! leaderboard read. Fractions and rates are in [0, 1]; columns carry their units.

use std::collections::BTreeMap;

use super::metrics::{self, CONFIDENCE, Estimate};
use super::record::{EpisodeRecord, f6};

fn est(e: Estimate) -> [String; 3] {
    [f6(e.value), f6(e.lo), f6(e.hi)]
}

/// A t interval of a fraction, clipped to [0, 1] where it can lie.
fn unit(e: Estimate) -> Estimate {
    Estimate {
        value: e.value,
        lo: e.lo.max(0.0),
        hi: e.hi.min(1.0),
    }
}

/// Aggregates of a group of episodes.
#[derive(Debug, Clone)]
pub struct Aggregate {
    pub episodes: usize,
    pub policy_failures: usize,
    pub km: f64,
    pub route_completion: Estimate,
    pub driving_score: Estimate,
    pub autonomy: Estimate,
    pub completed: Estimate,
    pub collisions: u64,
    pub collisions_per_km: Estimate,
    pub off_road_events: u64,
    pub off_road_per_km: Estimate,
    pub interventions: u64,
    pub interventions_per_km: Estimate,
    pub recovery_trials: u64,
    pub recovery: Estimate,
    pub time_to_recover_median_s: f64,
}

impl Aggregate {
    pub fn of(records: &[&EpisodeRecord]) -> Self {
        let km: f64 = records.iter().map(|r| r.km()).sum();
        let vals =
            |f: fn(&EpisodeRecord) -> f64| records.iter().map(|r| f(r)).collect::<Vec<f64>>();
        let sum = |f: fn(&EpisodeRecord) -> u64| records.iter().map(|r| f(r)).sum::<u64>();
        let collisions = sum(EpisodeRecord::total_collisions);
        let off_road = sum(|r| r.off_road_events);
        let interventions = sum(|r| r.interventions);
        let completed = records.iter().filter(|r| r.outcome == "completed").count() as u64;
        let trials: Vec<&&EpisodeRecord> =
            records.iter().filter(|r| r.recovered.is_some()).collect();
        let successes = trials.iter().filter(|r| r.recovered == Some(true)).count() as u64;
        let times: Vec<f64> = trials.iter().filter_map(|r| r.time_to_recover_s).collect();
        Self {
            episodes: records.len(),
            policy_failures: records.iter().filter(|r| r.policy_failed()).count(),
            km,
            route_completion: unit(metrics::t_interval(
                &vals(EpisodeRecord::route_completion),
                CONFIDENCE,
            )),
            driving_score: unit(metrics::t_interval(
                &vals(EpisodeRecord::driving_score),
                CONFIDENCE,
            )),
            autonomy: unit(metrics::t_interval(
                &vals(EpisodeRecord::autonomy),
                CONFIDENCE,
            )),
            completed: metrics::wilson(completed, records.len() as u64, CONFIDENCE),
            collisions,
            collisions_per_km: metrics::garwood(collisions, km, CONFIDENCE),
            off_road_events: off_road,
            off_road_per_km: metrics::garwood(off_road, km, CONFIDENCE),
            interventions,
            interventions_per_km: metrics::garwood(interventions, km, CONFIDENCE),
            recovery_trials: trials.len() as u64,
            recovery: metrics::wilson(successes, trials.len() as u64, CONFIDENCE),
            time_to_recover_median_s: metrics::median(&times),
        }
    }

    /// A headline metric by name, for `--fail-under` and the leaderboard.
    pub fn metric(&self, name: &str) -> Option<f64> {
        Some(match name {
            "route_completion" => self.route_completion.value,
            "driving_score" => self.driving_score.value,
            "autonomy" => self.autonomy.value,
            "completed_rate" => self.completed.value,
            "recovery_rate" => self.recovery.value,
            _ => return None,
        })
    }
}

/// Metric names `metric()` knows.
pub const HEADLINE_METRICS: &[&str] = &[
    "route_completion",
    "driving_score",
    "autonomy",
    "completed_rate",
    "recovery_rate",
];

pub const SUMMARY_COLUMNS: &[&str] = &[
    "protocol",
    "condition",
    "episodes",
    "policy_failures",
    "km",
    "route_completion",
    "route_completion_lo",
    "route_completion_hi",
    "driving_score",
    "driving_score_lo",
    "driving_score_hi",
    "autonomy",
    "autonomy_lo",
    "autonomy_hi",
    "completed_rate",
    "completed_rate_lo",
    "completed_rate_hi",
    "collisions",
    "collisions_per_km",
    "collisions_per_km_lo",
    "collisions_per_km_hi",
    "off_road_events",
    "off_road_events_per_km",
    "off_road_events_per_km_lo",
    "off_road_events_per_km_hi",
    "interventions",
    "interventions_per_km",
    "interventions_per_km_lo",
    "interventions_per_km_hi",
    "recovery_trials",
    "recovery_rate",
    "recovery_rate_lo",
    "recovery_rate_hi",
    "time_to_recover_median_s",
];

/// Records grouped by condition, in order of their first episode; then "all".
pub fn by_condition(records: &[EpisodeRecord]) -> Vec<(String, Vec<&EpisodeRecord>)> {
    let mut sorted: Vec<&EpisodeRecord> = records.iter().collect();
    sorted.sort_by_key(|r| r.index);
    let mut groups: Vec<(String, Vec<&EpisodeRecord>)> = Vec::new();
    for r in &sorted {
        match groups.iter_mut().find(|(c, _)| *c == r.condition) {
            Some((_, g)) => g.push(r),
            None => groups.push((r.condition.clone(), vec![r])),
        }
    }
    groups.push(("all".to_string(), sorted));
    groups
}

pub fn summary_csv(protocol: &str, records: &[EpisodeRecord]) -> String {
    let mut out = SUMMARY_COLUMNS.join(",");
    out.push('\n');
    for (condition, group) in by_condition(records) {
        let a = Aggregate::of(&group);
        let mut row = vec![
            protocol.to_string(),
            condition,
            a.episodes.to_string(),
            a.policy_failures.to_string(),
            f6(a.km),
        ];
        row.extend(est(a.route_completion));
        row.extend(est(a.driving_score));
        row.extend(est(a.autonomy));
        row.extend(est(a.completed));
        row.push(a.collisions.to_string());
        row.extend(est(a.collisions_per_km));
        row.push(a.off_road_events.to_string());
        row.extend(est(a.off_road_per_km));
        row.push(a.interventions.to_string());
        row.extend(est(a.interventions_per_km));
        row.push(a.recovery_trials.to_string());
        row.extend(est(a.recovery));
        row.push(f6(a.time_to_recover_median_s));
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

/// One cell of the recovery grid.
#[derive(Debug, Clone)]
pub struct RecoveryCell {
    pub dy_m: f64,
    pub dpsi_deg: f64,
    pub trials: u64,
    pub successes: u64,
    pub rate: Estimate,
    pub median_time_to_recover_s: f64,
}

/// Recovery trials by (dy, dpsi), sorted by dy then dpsi.
pub fn recovery_cells(records: &[EpisodeRecord]) -> Vec<RecoveryCell> {
    let mut cells: BTreeMap<(i64, i64), Vec<&EpisodeRecord>> = BTreeMap::new();
    for r in records {
        if let (Some(dy), Some(dpsi), Some(_)) = (r.dy_m, r.dpsi_deg, r.recovered) {
            // Keys in thousandths, so the map orders them numerically.
            cells
                .entry(((dy * 1000.0).round() as i64, (dpsi * 1000.0).round() as i64))
                .or_default()
                .push(r);
        }
    }
    cells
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
        .collect()
}

pub fn recovery_csv(cells: &[RecoveryCell]) -> String {
    let mut out = String::from(
        "dy_m,dpsi_deg,trials,successes,rate,rate_lo,rate_hi,median_time_to_recover_s\n",
    );
    for c in cells {
        let [v, lo, hi] = est(c.rate);
        out.push_str(&format!(
            "{},{},{},{},{v},{lo},{hi},{}\n",
            f6(c.dy_m),
            f6(c.dpsi_deg),
            c.trials,
            c.successes,
            f6(c.median_time_to_recover_s)
        ));
    }
    out
}

/// The recovery heatmap as SVG: rows dpsi (top = most negative), columns dy, each cell
/// coloured by its rate and labelled with rate and trials.
pub fn recovery_svg(title: &str, cells: &[RecoveryCell]) -> String {
    let (dys, dpsis) = axes(cells);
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

/// Sorted distinct dy and dpsi values of the grid.
pub fn axes(cells: &[RecoveryCell]) -> (Vec<f64>, Vec<f64>) {
    let mut dys: Vec<f64> = cells.iter().map(|c| c.dy_m).collect();
    let mut dpsis: Vec<f64> = cells.iter().map(|c| c.dpsi_deg).collect();
    for v in [&mut dys, &mut dpsis] {
        v.sort_by(f64::total_cmp);
        v.dedup();
    }
    (dys, dpsis)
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
