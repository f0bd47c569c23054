//! One episode's record: raw counts and its per-episode metrics, as one CSV row.
//! Records are always aggregated from their CSV text, so a single run, a resumed run
//! and merged shards give byte-identical summaries.

use super::metrics;
use super::protocol::{EpisodeSpec, Protocol};

#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRecord {
    pub index: usize,
    pub protocol: String,
    pub town: String,
    pub condition: String,
    pub route: usize,
    pub seed: u64,
    pub dy_m: Option<f64>,
    pub dpsi_deg: Option<f64>,
    pub steps: u64,
    pub route_length_m: f64,
    pub progress_m: f64,
    pub distance_m: f64,
    /// Contact starts by prop kind: building, wall, pole, tree.
    pub collisions: [u64; 4],
    pub off_road_events: u64,
    pub interventions: u64,
    /// Interventions by what triggered them: collision, off-road, stuck, deviation.
    pub interventions_by_cause: [u64; 4],
    pub recovered: Option<bool>,
    pub time_to_recover_s: Option<f64>,
    /// completed, timeout, collision, off-road, stuck, deviation, recovered,
    /// not-recovered, policy-failure.
    pub outcome: String,
    pub failure_reason: String,
}

/// The columns of `episodes.csv`, in order.
pub const EPISODE_COLUMNS: &[&str] = &[
    "episode",
    "protocol",
    "town",
    "condition",
    "route",
    "seed",
    "dy_m",
    "dpsi_deg",
    "steps",
    "duration_s",
    "route_length_m",
    "progress_m",
    "route_completion",
    "distance_km",
    "collisions",
    "collisions_building",
    "collisions_wall",
    "collisions_pole",
    "collisions_tree",
    "off_road_events",
    "interventions",
    "interventions_collision",
    "interventions_off_road",
    "interventions_stuck",
    "interventions_deviation",
    "collisions_per_km",
    "off_road_events_per_km",
    "interventions_per_km",
    "autonomy",
    "driving_score",
    "recovered",
    "time_to_recover_s",
    "outcome",
    "failure_reason",
];

/// Fixed six decimals (so CSV bytes do not depend on float printing); empty if not finite.
pub(crate) fn f6(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else {
        String::new()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(f6).unwrap_or_default()
}

/// A field safe for our unquoted CSV: no separators, quotes or line breaks.
fn clean(s: &str) -> String {
    s.chars()
        .map(|c| match c {
            ',' => ';',
            '"' => '\'',
            '\n' | '\r' => ' ',
            c => c,
        })
        .collect()
}

impl EpisodeRecord {
    pub fn new(protocol: &Protocol, spec: &EpisodeSpec, route_length_m: f64) -> Self {
        Self {
            index: spec.index,
            protocol: protocol.protocol.name.clone(),
            town: spec.town.clone(),
            condition: spec.condition(),
            route: spec.route,
            seed: spec.seed,
            dy_m: spec.offset.map(|o| o.0),
            dpsi_deg: spec.offset.map(|o| o.1),
            steps: 0,
            route_length_m,
            progress_m: 0.0,
            distance_m: 0.0,
            collisions: [0; 4],
            off_road_events: 0,
            interventions: 0,
            interventions_by_cause: [0; 4],
            recovered: None,
            time_to_recover_s: None,
            outcome: String::new(),
            failure_reason: String::new(),
        }
    }

    pub fn duration_s(&self) -> f64 {
        self.steps as f64 * crate::sim::STEP_S
    }
    pub fn km(&self) -> f64 {
        self.distance_m / 1000.0
    }
    pub fn total_collisions(&self) -> u64 {
        self.collisions.iter().sum()
    }
    pub fn route_completion(&self) -> f64 {
        if self.route_length_m > 0.0 {
            (self.progress_m / self.route_length_m).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }
    pub fn autonomy(&self) -> f64 {
        metrics::autonomy(self.interventions, self.duration_s())
    }
    pub fn driving_score(&self) -> f64 {
        metrics::driving_score(self.route_completion(), self.total_collisions())
    }
    pub fn policy_failed(&self) -> bool {
        self.outcome == "policy-failure"
    }

    /// The record's `episodes.csv` row (no line break).
    pub fn to_csv_row(&self) -> String {
        let km = self.km();
        let c = self.collisions;
        let fields = [
            self.index.to_string(),
            clean(&self.protocol),
            clean(&self.town),
            clean(&self.condition),
            self.route.to_string(),
            self.seed.to_string(),
            opt(self.dy_m),
            opt(self.dpsi_deg),
            self.steps.to_string(),
            f6(self.duration_s()),
            f6(self.route_length_m),
            f6(self.progress_m),
            f6(self.route_completion()),
            f6(km),
            self.total_collisions().to_string(),
            c[0].to_string(),
            c[1].to_string(),
            c[2].to_string(),
            c[3].to_string(),
            self.off_road_events.to_string(),
            self.interventions.to_string(),
            self.interventions_by_cause[0].to_string(),
            self.interventions_by_cause[1].to_string(),
            self.interventions_by_cause[2].to_string(),
            self.interventions_by_cause[3].to_string(),
            f6(metrics::per_km(self.total_collisions(), km)),
            f6(metrics::per_km(self.off_road_events, km)),
            f6(metrics::per_km(self.interventions, km)),
            f6(self.autonomy()),
            f6(self.driving_score()),
            self.recovered
                .map(|r| u8::from(r).to_string())
                .unwrap_or_default(),
            opt(self.time_to_recover_s),
            clean(&self.outcome),
            clean(&self.failure_reason),
        ];
        fields.join(",")
    }

    /// Parse a row written by [`Self::to_csv_row`]; `source` names it in errors.
    pub fn from_csv_row(row: &str, source: &str) -> Result<Self, String> {
        let f: Vec<&str> = row.split(',').collect();
        if f.len() != EPISODE_COLUMNS.len() {
            return Err(format!(
                "{source}: {} fields, expected {}",
                f.len(),
                EPISODE_COLUMNS.len()
            ));
        }
        let col = |name: &str| {
            f[EPISODE_COLUMNS
                .iter()
                .position(|c| *c == name)
                .expect("known column")]
        };
        let err = |name: &str| format!("{source}: column {name}: cannot read {:?}", col(name));
        let int = |name: &str| col(name).parse::<u64>().map_err(|_| err(name));
        let float = |name: &str| col(name).parse::<f64>().map_err(|_| err(name));
        let opt_float = |name: &str| -> Result<Option<f64>, String> {
            let v = col(name);
            if v.is_empty() {
                Ok(None)
            } else {
                v.parse::<f64>().map(Some).map_err(|_| err(name))
            }
        };
        Ok(Self {
            index: int("episode")? as usize,
            protocol: col("protocol").to_string(),
            town: col("town").to_string(),
            condition: col("condition").to_string(),
            route: int("route")? as usize,
            seed: int("seed")?,
            dy_m: opt_float("dy_m")?,
            dpsi_deg: opt_float("dpsi_deg")?,
            steps: int("steps")?,
            route_length_m: float("route_length_m")?,
            progress_m: float("progress_m")?,
            distance_m: float("distance_km")? * 1000.0,
            collisions: [
                int("collisions_building")?,
                int("collisions_wall")?,
                int("collisions_pole")?,
                int("collisions_tree")?,
            ],
            off_road_events: int("off_road_events")?,
            interventions: int("interventions")?,
            interventions_by_cause: [
                int("interventions_collision")?,
                int("interventions_off_road")?,
                int("interventions_stuck")?,
                int("interventions_deviation")?,
            ],
            recovered: match col("recovered") {
                "" => None,
                "1" => Some(true),
                "0" => Some(false),
                _ => return Err(err("recovered")),
            },
            time_to_recover_s: opt_float("time_to_recover_s")?,
            outcome: col("outcome").to_string(),
            failure_reason: col("failure_reason").to_string(),
        })
    }
}

/// `episodes.csv` text: the header and one row per record, sorted by episode index.
pub fn episodes_csv(records: &[EpisodeRecord]) -> String {
    let mut sorted: Vec<&EpisodeRecord> = records.iter().collect();
    sorted.sort_by_key(|r| r.index);
    let mut out = EPISODE_COLUMNS.join(",");
    out.push('\n');
    for r in sorted {
        out.push_str(&r.to_csv_row());
        out.push('\n');
    }
    out
}

/// Records from `episodes.csv`-shaped text (the header must match).
pub fn parse_episodes_csv(text: &str, source: &str) -> Result<Vec<EpisodeRecord>, String> {
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    if header != EPISODE_COLUMNS.join(",") {
        return Err(format!(
            "{source}: not an episodes file of this roadtest version (header differs)"
        ));
    }
    lines
        .filter(|l| !l.is_empty())
        .enumerate()
        .map(|(i, l)| EpisodeRecord::from_csv_row(l, &format!("{source} line {}", i + 2)))
        .collect()
}
