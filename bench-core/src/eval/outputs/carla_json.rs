//! Results in the CARLA Leaderboard's results-JSON shape (`_checkpoint.global_record`,
//! `records`, `values`/`labels`), so tools written for CARLA read roadtest runs. Scores
//! are percentages as CARLA writes them and CARLA's: a CARLA route ends at its first
//! deviation or block, so `score_route` is the route completion before the first
//! intervention and the penalty counts the collisions before it. A record's status is
//! what ended that CARLA route (the first intervention's cause, else the outcome).
//! Infraction lists hold every event of the whole episode, so a CARLA tool sees the
//! failures `episodes.csv` shows: collisions with props -> `collisions_layout`, off-road
//! events -> `outside_route_lanes`, deviation interventions (or a terminating deviation)
//! -> `route_dev`, stuck ones -> `vehicle_blocked`, a time-out -> `route_timeout`; the
//! global infractions are per km. Classes roadtest does not simulate (pedestrians,
//! vehicles, traffic lights, stop signs) are 0.

use crate::eval::run::outcome::{FailureCause, Outcome};
use crate::eval::run::record::EpisodeRecord;
use crate::eval::statistics::metrics;

fn s(v: &str) -> String {
    let mut out = String::from("\"");
    for c in v.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn n(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else {
        "0.0".into()
    }
}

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

fn status(r: &EpisodeRecord) -> &'static str {
    match r.first_intervention {
        Some(FailureCause::Deviation) => return "Failed - Agent deviated from the route",
        Some(FailureCause::Stuck) => return "Failed - Agent got blocked",
        Some(FailureCause::Collision | FailureCause::OffRoad) => return "Failed",
        None => {}
    }
    match r.outcome {
        Outcome::Completed | Outcome::Recovered => "Completed",
        Outcome::Failed(FailureCause::Stuck) => "Failed - Agent got blocked",
        Outcome::Failed(FailureCause::Deviation) => "Failed - Agent deviated from the route",
        Outcome::Timeout => "Failed - Agent timed out",
        Outcome::PolicyFailure => "Failed - Agent crashed",
        Outcome::NotRecovered
        | Outcome::Failed(FailureCause::Collision | FailureCause::OffRoad) => "Failed",
    }
}

/// An episode's events of infraction class `key`, as CARLA lists them.
fn events(r: &EpisodeRecord, key: &str) -> Vec<String> {
    let n = |count: u64, text: &str| (0..count).map(|_| s(text)).collect::<Vec<_>>();
    let ended = |cause| u64::from(r.outcome == Outcome::Failed(cause));
    match key {
        "collisions_layout" => n(r.collisions, "Agent collided against a static object"),
        "collisions_vehicle" => n(r.collisions_vehicle, "Agent collided against a vehicle"),
        "outside_route_lanes" => n(r.off_road_events, "Agent went off the driving lanes"),
        "route_dev" => n(
            r.interventions_deviation + ended(FailureCause::Deviation),
            "Agent deviated from the route",
        ),
        "vehicle_blocked" => n(
            r.interventions_stuck + ended(FailureCause::Stuck),
            "Agent got blocked",
        ),
        "route_timeout" => n(u64::from(r.outcome == Outcome::Timeout), "Route timeout"),
        _ => Vec::new(),
    }
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64
    } else {
        0.0
    };
    (m, var.sqrt())
}

/// The results JSON of `records` (sorted by episode index).
pub fn carla_json(records: &[EpisodeRecord]) -> String {
    let mut rs: Vec<&EpisodeRecord> = records.iter().collect();
    rs.sort_by_key(|r| r.index);
    let km: f64 = rs.iter().map(|r| r.distance_km).sum();
    let collisions: u64 = rs.iter().map(|r| r.collisions).sum();
    let off_road: u64 = rs.iter().map(|r| r.off_road_events).sum();
    // Each record's events of each infraction class, listed once for both records and totals.
    let lists: Vec<Vec<Vec<String>>> = rs
        .iter()
        .map(|r| INFRACTIONS.iter().map(|k| events(r, k)).collect())
        .collect();
    let composed: Vec<f64> = rs.iter().map(|r| 100.0 * r.driving_score).collect();
    let route: Vec<f64> = rs.iter().map(|r| 100.0 * r.route_completion).collect();
    let penalty: Vec<f64> = rs
        .iter()
        .map(|r| {
            metrics::driving_score(
                1.0,
                r.collisions_unassisted,
                r.collisions_vehicle_unassisted,
            )
        })
        .collect();
    let (cm, cs) = mean_std(&composed);
    let (rm, rsd) = mean_std(&route);
    let (pm, ps) = mean_std(&penalty);
    let game_s: f64 = rs.iter().map(|r| r.duration_s).sum();
    let global_inf: Vec<String> = INFRACTIONS
        .iter()
        .enumerate()
        .map(|(i, k)| {
            let count: u64 = lists.iter().map(|l| l[i].len() as u64).sum();
            format!("{}: {}", s(k), n(metrics::per_km(count, km)))
        })
        .collect();
    let records_json: Vec<String> = (rs.iter().zip(&lists))
        .map(|(r, lists)| record_json(r, lists))
        .collect();
    let all_ok = rs.iter().all(|r| status(r) == "Completed");
    let labels = [
        "Avg. driving score",
        "Avg. route completion",
        "Avg. infraction penalty",
        "Collisions with layout",
        "Off-road infractions",
    ];
    let values = [
        n(cm),
        n(rm),
        n(pm),
        n(metrics::per_km(collisions, km)),
        n(metrics::per_km(off_road, km)),
    ];
    format!(
        "{{\n  \"_checkpoint\": {{\n    \"global_record\": {{\"index\": -1, \"route_id\": -1, \"status\": {}, \"infractions\": {{{}}}, \"scores_mean\": {{\"score_composed\": {}, \"score_route\": {}, \"score_penalty\": {}}}, \"scores_std_dev\": {{\"score_composed\": {}, \"score_route\": {}, \"score_penalty\": {}}}, \"meta\": {{\"total_length\": {}, \"duration_game\": {}, \"duration_system\": 0.0, \"exceptions\": []}}}},\n    \"progress\": [{}, {}],\n    \"records\": [\n      {}\n    ]\n  }},\n  \"entry_status\": \"Finished\",\n  \"eligible\": true,\n  \"sensors\": [\"sensor.camera.rgb\", \"sensor.lidar.ray_cast\", \"sensor.other.imu\", \"sensor.speedometer\"],\n  \"values\": [{}],\n  \"labels\": [{}]\n}}\n",
        s(if all_ok { "Completed" } else { "Failed" }),
        global_inf.join(", "),
        n(cm),
        n(rm),
        n(pm),
        n(cs),
        n(rsd),
        n(ps),
        n(1000.0 * km),
        n(game_s),
        rs.len(),
        rs.len(),
        records_json.join(",\n      "),
        values.iter().map(|v| s(v)).collect::<Vec<_>>().join(", "),
        labels.iter().map(|l| s(l)).collect::<Vec<_>>().join(", ")
    )
}

/// One episode's record in CARLA's shape; `lists` holds its events per infraction class.
fn record_json(r: &EpisodeRecord, lists: &[Vec<String>]) -> String {
    let inf: Vec<String> = INFRACTIONS
        .iter()
        .zip(lists)
        .map(|(k, items)| format!("{}: [{}]", s(k), items.join(", ")))
        .collect();
    format!(
        "{{\"index\": {}, \"route_id\": {}, \"status\": {}, \"num_infractions\": {}, \"infractions\": {{{}}}, \"scores\": {{\"score_route\": {}, \"score_penalty\": {}, \"score_composed\": {}}}, \"meta\": {{\"route_length\": {}, \"duration_game\": {}, \"duration_system\": 0.0}}, \"town_name\": {}, \"condition\": {}, \"seed\": {}}}",
        r.index,
        s(&format!("RouteScenario_{}", r.index)),
        s(status(r)),
        lists.iter().map(Vec::len).sum::<usize>(),
        inf.join(", "),
        n(100.0 * r.route_completion),
        n(metrics::driving_score(
            1.0,
            r.collisions_unassisted,
            r.collisions_vehicle_unassisted,
        )),
        n(100.0 * r.driving_score),
        n(r.route_length_m),
        n(r.duration_s),
        s(&r.town),
        s(&r.condition),
        r.seed
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn global_record_scores_are_percent_and_infractions_per_km() {
        let p = crate::eval::Protocol::from_toml(
            "p.toml",
            "[protocol]\nname = \"p\"\nkind = \"routes\"\ntowns = [\"t\"]\nseeds = [0]\nepisode_s = 10.0\ninitial_speed_mps = 0.0\non_failure = \"terminate\"\n[routes]\nper_town = 2\nlength_m = 100.0\n",
        )
        .unwrap();
        let specs = p.episodes(&["t".into()]);
        let mut a = EpisodeRecord::new(&p, &specs[0], 100.0);
        a.progress_m = 100.0;
        a.progress_unassisted_m = 100.0;
        a.distance_km = 1.0;
        a.outcome = Outcome::Completed;
        a.finish();
        let mut b = EpisodeRecord::new(&p, &specs[1], 100.0);
        b.progress_m = 50.0;
        b.progress_unassisted_m = 50.0;
        b.distance_km = 1.0;
        b.collisions_wall = 1;
        b.collisions_unassisted = 1;
        b.outcome = Outcome::Failed(FailureCause::Collision);
        b.finish();
        let j = carla_json(&[b, a]);
        // Composed: (100 + 50 x 0.65) / 2 = 66.25; route: 75; penalty (1 + 0.65) / 2.
        assert!(j.contains("\"scores_mean\": {\"score_composed\": 66.250000, \"score_route\": 75.000000, \"score_penalty\": 0.825000}"), "{j}");
        assert!(
            j.contains("\"collisions_layout\": 0.500000"),
            "1 collision over 2 km"
        );
        assert!(j.contains("\"progress\": [2, 2]") && j.contains("\"status\": \"Failed\""));
        let first = j.find("RouteScenario_0").unwrap();
        assert!(
            first < j.find("RouteScenario_1").unwrap(),
            "records in episode order"
        );
        assert!(j.contains("\"collisions_layout\": [\"Agent collided against a static object\"]"));
    }

    #[test]
    fn interventions_are_carla_infractions_and_end_the_carla_route() {
        let p = crate::eval::Protocol::from_toml(
            "p.toml",
            "[protocol]\nname = \"p\"\nkind = \"routes\"\ntowns = [\"t\"]\nseeds = [0]\nepisode_s = 10.0\ninitial_speed_mps = 0.0\non_failure = \"intervene\"\n[routes]\nper_town = 1\nlength_m = 100.0\n",
        )
        .unwrap();
        let specs = p.episodes(&["t".into()]);
        // Deviated at 40 m after one collision, put back, later blocked, then a second
        // collision and time ran out at 90 m.
        let mut r = EpisodeRecord::new(&p, &specs[0], 100.0);
        r.progress_m = 90.0;
        r.progress_unassisted_m = 40.0;
        r.collisions_pole = 2;
        r.collisions_unassisted = 1;
        r.interventions_deviation = 1;
        r.interventions_stuck = 1;
        r.first_intervention = Some(FailureCause::Deviation);
        r.distance_km = 0.1;
        r.outcome = Outcome::Timeout;
        r.finish();
        assert!((r.route_completion - 0.4).abs() < 1e-12);
        assert!((r.route_completion_assisted - 0.9).abs() < 1e-12);
        assert!((r.driving_score - 0.4 * 0.65).abs() < 1e-12);
        assert!((r.driving_score_assisted - 0.9 * 0.65 * 0.65).abs() < 1e-12);
        let j = carla_json(&[r]);
        for want in [
            "\"status\": \"Failed - Agent deviated from the route\"",
            "\"num_infractions\": 5",
            "\"route_dev\": [\"Agent deviated from the route\"]",
            "\"vehicle_blocked\": [\"Agent got blocked\"]",
            "\"route_timeout\": [\"Route timeout\"]",
            "\"score_route\": 40.000000, \"score_penalty\": 0.650000, \"score_composed\": 26.000000",
            // Global infractions per km: one deviation over 0.1 km.
            "\"route_dev\": 10.000000",
        ] {
            assert!(j.contains(want), "{want} in {j}");
        }
    }
}
