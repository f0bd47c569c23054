//! Results in the CARLA Leaderboard's results-JSON shape (`_checkpoint.global_record`,
//! `records`, `values`/`labels`), so tools written for CARLA read roadtest runs. Scores
//! are percentages as CARLA writes them; the global infractions are per km. Mapped:
//! collisions with props -> `collisions_layout`, off-road events ->
//! `outside_route_lanes`; classes roadtest does not simulate (pedestrians, vehicles,
//! traffic lights, stop signs) are 0. Interventions have no CARLA field.

use super::metrics;
use super::outcome::{FailureCause, Outcome};
use super::record::EpisodeRecord;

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
    let composed: Vec<f64> = rs.iter().map(|r| 100.0 * r.driving_score).collect();
    let route: Vec<f64> = rs.iter().map(|r| 100.0 * r.route_completion).collect();
    let penalty: Vec<f64> = rs
        .iter()
        .map(|r| metrics::driving_score(1.0, r.collisions))
        .collect();
    let (cm, cs) = mean_std(&composed);
    let (rm, rsd) = mean_std(&route);
    let (pm, ps) = mean_std(&penalty);
    let game_s: f64 = rs.iter().map(|r| r.duration_s).sum();
    let global_inf: Vec<String> = INFRACTIONS
        .iter()
        .map(|k| {
            let v = match *k {
                "collisions_layout" => metrics::per_km(collisions, km),
                "outside_route_lanes" => metrics::per_km(off_road, km),
                _ => 0.0,
            };
            format!("{}: {}", s(k), n(v))
        })
        .collect();
    let mut records_json = Vec::new();
    for r in &rs {
        let inf: Vec<String> = INFRACTIONS
            .iter()
            .map(|k| {
                let items: Vec<String> = match *k {
                    "collisions_layout" => (0..r.collisions)
                        .map(|_| s("Agent collided against a static object"))
                        .collect(),
                    "outside_route_lanes" => (0..r.off_road_events)
                        .map(|_| s("Agent went off the driving lanes"))
                        .collect(),
                    _ => Vec::new(),
                };
                format!("{}: [{}]", s(k), items.join(", "))
            })
            .collect();
        records_json.push(format!(
            "{{\"index\": {}, \"route_id\": {}, \"status\": {}, \"num_infractions\": {}, \"infractions\": {{{}}}, \"scores\": {{\"score_route\": {}, \"score_penalty\": {}, \"score_composed\": {}}}, \"meta\": {{\"route_length\": {}, \"duration_game\": {}, \"duration_system\": 0.0}}, \"town_name\": {}, \"condition\": {}, \"seed\": {}}}",
            r.index,
            s(&format!("RouteScenario_{}", r.index)),
            s(status(r)),
            r.collisions + r.off_road_events,
            inf.join(", "),
            n(100.0 * r.route_completion),
            n(metrics::driving_score(1.0, r.collisions)),
            n(100.0 * r.driving_score),
            n(r.route_length_m),
            n(r.duration_s),
            s(&r.town),
            s(&r.condition),
            r.seed
        ));
    }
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
        a.distance_km = 1.0;
        a.outcome = Outcome::Completed;
        a.finish();
        let mut b = EpisodeRecord::new(&p, &specs[1], 100.0);
        b.progress_m = 50.0;
        b.distance_km = 1.0;
        b.collisions_wall = 1;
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
}
