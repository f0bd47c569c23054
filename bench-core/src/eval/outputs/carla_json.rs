//! Results in the CARLA Leaderboard 2.x results-JSON format, so CARLA's own tools
//! (`scripts/merge_statistics.py`, whose `StatisticsManager.compute_global_statistics`
//! recomputes the global record) read roadtest runs. Written through serde from structs
//! in CARLA's key order; every rounding and aggregate is the one CARLA's statistics
//! manager applies, so its tool re-derives this file's global record.
//!
//! The mapping:
//! - A route is one (town, route, condition) of the protocol and a repetition one of
//!   its seeds: episode `i` is `RouteScenario_{i / seeds}_rep{i % seeds}` (the
//!   protocol lists seeds innermost), so shards of one run merge with CARLA's tool.
//! - A CARLA route ends at its first deviation or block, so `score_route` is the route
//!   completion before the first intervention and `score_penalty` counts the
//!   collisions before it (0.65 per prop, 0.60 per vehicle; roadtest's driving score).
//!   CARLA's off-lane penalty is not in it: roadtest's driving score has none.
//! - Infraction lists hold every event of the whole episode, so a CARLA tool sees the
//!   failures `episodes.csv` shows: prop collisions -> `collisions_layout` (one message
//!   per contact, with its kind), vehicle contacts -> `collisions_vehicle`, metres off
//!   the driving lanes -> `outside_route_lanes` (one message, CARLA's wording, which its
//!   statistics code parses for the metres; none for runs recorded before `off_road_m`),
//!   deviation interventions (or a terminating deviation) -> `route_dev`, stuck ones ->
//!   `vehicle_blocked`, a time-out -> `route_timeout`. Classes roadtest does not
//!   simulate (pedestrians, traffic lights, stop signs) stay empty.

use serde::Serialize;

use crate::eval::run::outcome::{FailureCause, Outcome};
use crate::eval::run::protocol::Protocol;
use crate::eval::run::record::EpisodeRecord;
use crate::eval::statistics::metrics;

/// CARLA's infraction classes, in its `RouteRecord` order.
const INFRACTIONS: [&str; 12] = [
    "collisions_layout",
    "collisions_pedestrian",
    "collisions_vehicle",
    "red_light",
    "stop_infraction",
    "outside_route_lanes",
    "min_speed_infractions",
    "yield_emergency_vehicle_infractions",
    "scenario_timeouts",
    "route_dev",
    "vehicle_blocked",
    "route_timeout",
];

/// CARLA's 15 global labels and, by key, where each value comes from (the three mean
/// scores, then infraction classes), in `compute_global_statistics`'s order.
const GLOBAL: [(&str, &str); 15] = [
    ("Avg. driving score", "score_composed"),
    ("Avg. route completion", "score_route"),
    ("Avg. infraction penalty", "score_penalty"),
    ("Collisions with pedestrians", "collisions_pedestrian"),
    ("Collisions with vehicles", "collisions_vehicle"),
    ("Collisions with layout", "collisions_layout"),
    ("Red lights infractions", "red_light"),
    ("Stop sign infractions", "stop_infraction"),
    ("Off-road infractions", "outside_route_lanes"),
    ("Route deviations", "route_dev"),
    ("Route timeouts", "route_timeout"),
    ("Agent blocked", "vehicle_blocked"),
    (
        "Yield emergency vehicles infractions",
        "yield_emergency_vehicle_infractions",
    ),
    ("Scenario timeouts", "scenario_timeouts"),
    ("Min speed infractions", "min_speed_infractions"),
];

/// The sensor types of the paper's rig, as CARLA names them.
const SENSORS: [&str; 4] = [
    "sensor.camera.rgb",
    "sensor.lidar.ray_cast",
    "sensor.other.imu",
    "sensor.speedometer",
];

#[derive(Serialize)]
struct Results {
    #[serde(rename = "_checkpoint")]
    checkpoint: Checkpoint,
    entry_status: &'static str,
    eligible: bool,
    sensors: [&'static str; 4],
    values: Vec<String>,
    labels: Vec<&'static str>,
}

#[derive(Serialize)]
struct Checkpoint {
    global_record: GlobalRecord,
    progress: [usize; 2],
    records: Vec<RouteRecord>,
}

/// An ordered map of infraction class -> `T` (serde writes a `Vec` of pairs as a list).
struct Classes<T>(Vec<(&'static str, T)>);

impl<T: Serialize> Serialize for Classes<T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

#[derive(Serialize)]
struct RouteRecord {
    index: usize,
    route_id: String,
    status: String,
    num_infractions: usize,
    infractions: Classes<Vec<String>>,
    scores: RouteScores,
    meta: RouteMeta,
}

#[derive(Serialize)]
struct RouteScores {
    score_route: f64,
    score_penalty: f64,
    score_composed: f64,
}

#[derive(Serialize)]
struct RouteMeta {
    route_length: f64,
    duration_game: f64,
    duration_system: f64,
}

#[derive(Serialize)]
struct GlobalRecord {
    index: i64,
    route_id: i64,
    status: &'static str,
    infractions: Classes<f64>,
    scores_mean: MeanScores,
    scores_std_dev: MeanScores,
    meta: GlobalMeta,
}

#[derive(Serialize, Clone, Copy, Default)]
struct MeanScores {
    score_composed: f64,
    score_route: f64,
    score_penalty: f64,
}

#[derive(Serialize)]
struct GlobalMeta {
    total_length: f64,
    duration_game: f64,
    duration_system: f64,
    /// (route id, index, status) of every failed route.
    exceptions: Vec<(String, usize, String)>,
}

/// Python's `round(v, digits)` for the magnitudes here (correctly rounded decimal).
fn round(v: f64, digits: usize) -> f64 {
    if !v.is_finite() {
        return 0.0;
    }
    format!("{v:.digits$}").parse().unwrap_or(0.0)
}

/// Python's `str(float)`: the shortest text that reads back, with `.0` on whole
/// numbers and an exponent below 1e-4 or from 1e16 (CARLA writes `values` this way).
pub fn py_float(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        return if v.is_sign_negative() { "-0.0" } else { "0.0" }.into();
    }
    if (1e-4..1e16).contains(&a) {
        let t = format!("{v}");
        return if t.contains('.') { t } else { format!("{t}.0") };
    }
    let t = format!("{v:e}");
    let (mantissa, exp) = t.split_once('e').expect("exponent form");
    let (sign, digits) = exp.strip_prefix('-').map_or(("+", exp), |d| ("-", d));
    format!("{mantissa}e{sign}{digits:0>2}")
}

/// What ended a CARLA route that did not reach its end ("Failed - ...").
fn failure_message(r: &EpisodeRecord) -> Option<&'static str> {
    match (r.first_intervention, r.outcome) {
        (Some(FailureCause::Deviation), _) | (None, Outcome::Failed(FailureCause::Deviation)) => {
            Some("Agent deviated from the route")
        }
        (Some(FailureCause::Stuck), _) | (None, Outcome::Failed(FailureCause::Stuck)) => {
            Some("Agent got blocked")
        }
        (Some(_), _) => None,
        (None, Outcome::Timeout) => Some("Agent timed out"),
        (None, Outcome::PolicyFailure) => Some("Agent crashed"),
        (None, _) => None,
    }
}

/// An episode's events of infraction class `key`, in CARLA's wording.
fn events(r: &EpisodeRecord, key: &str) -> Vec<String> {
    let n = |count: u64, text: &str| (0..count).map(|_| text.to_string()).collect::<Vec<_>>();
    let ended = |cause| u64::from(r.outcome == Outcome::Failed(cause));
    let contact = |kind: &str| format!("Agent collided against object with type={kind}");
    match key {
        "collisions_layout" => [
            (r.collisions_building, "static.building"),
            (r.collisions_wall, "static.wall"),
            (r.collisions_pole, "static.pole"),
            (r.collisions_tree, "static.vegetation"),
        ]
        .iter()
        .flat_map(|&(count, kind)| n(count, &contact(kind)))
        .collect(),
        "collisions_vehicle" => n(r.collisions_vehicle, &contact("vehicle")),
        "outside_route_lanes" => match r.off_road_m.filter(|&m| m > 0.0) {
            Some(m) => {
                let driven_m = 1000.0 * r.distance_km;
                let percent = (100.0 * m / driven_m.max(m)).min(100.0);
                vec![format!(
                    "Agent went outside its route lanes for about {} meters ({}% of the completed route)",
                    py_float(round(m, 3)),
                    py_float(round(percent, 2))
                )]
            }
            None => Vec::new(),
        },
        "route_dev" => n(
            r.interventions_deviation + ended(FailureCause::Deviation),
            "Agent deviated from the route",
        ),
        "vehicle_blocked" => n(
            r.interventions_stuck + ended(FailureCause::Stuck),
            "Agent got blocked",
        ),
        "route_timeout" => n(u64::from(r.outcome == Outcome::Timeout), "Route timeout."),
        _ => Vec::new(),
    }
}

/// One episode's route record, the `index`-th in CARLA's order.
fn route_record(r: &EpisodeRecord, index: usize, seeds: usize) -> RouteRecord {
    let infractions: Vec<(&'static str, Vec<String>)> =
        INFRACTIONS.iter().map(|&k| (k, events(r, k))).collect();
    let num_infractions = infractions.iter().map(|(_, v)| v.len()).sum();
    let score_route = 100.0 * r.route_completion;
    let score_penalty = metrics::driving_score(
        1.0,
        r.collisions_unassisted,
        r.collisions_vehicle_unassisted,
    );
    let status = if round(score_route, 6) >= 100.0 {
        if num_infractions > 0 {
            "Completed"
        } else {
            "Perfect"
        }
        .to_string()
    } else {
        match failure_message(r) {
            Some(m) => format!("Failed - {m}"),
            None => "Failed".to_string(),
        }
    };
    RouteRecord {
        index,
        route_id: format!("RouteScenario_{}_rep{}", r.index / seeds, r.index % seeds),
        status,
        num_infractions,
        infractions: Classes(infractions),
        scores: RouteScores {
            score_route: round(score_route, 6),
            score_penalty: round(score_penalty, 6),
            score_composed: round((score_route * score_penalty).max(0.0), 6),
        },
        meta: RouteMeta {
            route_length: round(r.route_length_m, 3),
            duration_game: round(r.duration_s, 3),
            duration_system: 0.0,
        },
    }
}

/// The global record over `records`, as `compute_global_statistics` makes it.
fn global_record(records: &[RouteRecord]) -> GlobalRecord {
    let total = records.len().max(1) as f64;
    let mut mean = MeanScores::default();
    let mut meta = GlobalMeta {
        total_length: 0.0,
        duration_game: 0.0,
        duration_system: 0.0,
        exceptions: Vec::new(),
    };
    let mut status = "Perfect";
    for r in records {
        mean.score_route += r.scores.score_route / total;
        mean.score_penalty += r.scores.score_penalty / total;
        mean.score_composed += r.scores.score_composed / total;
        meta.total_length += r.meta.route_length;
        meta.duration_game += r.meta.duration_game;
        if r.status.contains("Failed") {
            meta.exceptions
                .push((r.route_id.clone(), r.index, r.status.clone()));
            status = "Failed";
        } else if status == "Perfect" && r.status != "Perfect" {
            status = "Completed";
        }
    }
    let mean = MeanScores {
        score_composed: round(mean.score_composed, 6),
        score_route: round(mean.score_route, 6),
        score_penalty: round(mean.score_penalty, 6),
    };
    let mut std = MeanScores::default();
    if records.len() > 1 {
        for r in records {
            std.score_composed += (r.scores.score_composed - mean.score_composed).powi(2);
            std.score_route += (r.scores.score_route - mean.score_route).powi(2);
            std.score_penalty += (r.scores.score_penalty - mean.score_penalty).powi(2);
        }
        let sd = |sum: f64| round((sum / (total - 1.0)).sqrt(), 3);
        std = MeanScores {
            score_composed: sd(std.score_composed),
            score_route: sd(std.score_route),
            score_penalty: sd(std.score_penalty),
        };
    }
    // CARLA's km: the route length completed, not the odometer.
    let mut km = 0.0;
    let mut sums = [0.0; INFRACTIONS.len()];
    for r in records {
        km += r.meta.route_length / 1000.0 * r.scores.score_route / 100.0;
        for (sum, (key, list)) in sums.iter_mut().zip(&r.infractions.0) {
            *sum += match *key {
                // CARLA reads the metres from the message (word 8), in km.
                "outside_route_lanes" => list.first().map_or(0.0, |m| {
                    m.split(' ')
                        .nth(8)
                        .and_then(|w| w.parse::<f64>().ok())
                        .unwrap_or(0.0)
                        / 1000.0
                }),
                _ => list.len() as f64,
            };
        }
    }
    let km = km.max(0.001);
    let infractions = INFRACTIONS
        .iter()
        .zip(sums)
        .map(|(&k, sum)| {
            let v = if k == "outside_route_lanes" {
                sum
            } else {
                sum / km
            };
            (k, round(v, 3))
        })
        .collect();
    GlobalRecord {
        index: -1,
        route_id: -1,
        status,
        infractions: Classes(infractions),
        scores_mean: mean,
        scores_std_dev: std,
        meta,
    }
}

/// The results JSON of `records`, episodes of `protocol`.
pub fn carla_json(protocol: &Protocol, records: &[EpisodeRecord]) -> String {
    let seeds = protocol.protocol.seeds.len().max(1);
    // Episode order is CARLA's (route, repetition) order: seeds are innermost.
    let mut episodes: Vec<&EpisodeRecord> = records.iter().collect();
    episodes.sort_by_key(|r| r.index);
    let rs: Vec<RouteRecord> = (episodes.iter().enumerate())
        .map(|(i, r)| route_record(r, i, seeds))
        .collect();
    let global = global_record(&rs);
    let value = |key: &str| match key {
        "score_composed" => global.scores_mean.score_composed,
        "score_route" => global.scores_mean.score_route,
        "score_penalty" => global.scores_mean.score_penalty,
        _ => (global.infractions.0.iter())
            .find(|(k, _)| *k == key)
            .map_or(0.0, |(_, v)| *v),
    };
    let results = Results {
        entry_status: "Finished",
        eligible: true,
        sensors: SENSORS,
        values: GLOBAL.iter().map(|(_, k)| py_float(value(k))).collect(),
        labels: GLOBAL.iter().map(|(l, _)| *l).collect(),
        checkpoint: Checkpoint {
            progress: [rs.len(), rs.len()],
            global_record: global,
            records: rs,
        },
    };
    // Four spaces, as CARLA's `save_dict` indents.
    let mut out = Vec::new();
    let fmt = serde_json::ser::PrettyFormatter::with_indent(b"    ");
    let mut ser = serde_json::Serializer::with_formatter(&mut out, fmt);
    results.serialize(&mut ser).expect("plain data serialises");
    out.push(b'\n');
    String::from_utf8(out).expect("serde_json writes UTF-8")
}

#[cfg(test)]
#[path = "carla_json_tests.rs"]
mod tests;
