use super::*;

fn protocol(seeds: &str, on_failure: &str, per_town: usize) -> Protocol {
    Protocol::from_toml(
        "p.toml",
        &format!("[protocol]\nname = \"p\"\nkind = \"routes\"\ntowns = [\"t\"]\nseeds = {seeds}\nepisode_s = 10.0\ninitial_speed_mps = 0.0\non_failure = \"{on_failure}\"\n[routes]\nper_town = {per_town}\nlength_m = 100.0\n"),
    )
    .unwrap()
}

fn parse(j: &str) -> serde_json::Value {
    serde_json::from_str(j).unwrap_or_else(|e| panic!("{e}: {j}"))
}

#[test]
fn python_floats_read_as_python_writes_them() {
    for (v, want) in [
        (0.0, "0.0"),
        (1.0, "1.0"),
        (66.25, "66.25"),
        (0.1, "0.1"),
        (100.0, "100.0"),
        (0.0001, "0.0001"),
        (0.00001, "1e-05"),
        (1e16, "1e+16"),
        (-2.5, "-2.5"),
    ] {
        assert_eq!(py_float(v), want, "{v}");
    }
    assert_eq!(round(2.6754, 3), 2.675);
}

#[test]
fn global_record_is_carlas_means_and_infractions_per_completed_km() {
    let p = protocol("[0]", "terminate", 2);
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
    let j = parse(&carla_json(&p, &[b, a]));
    let g = &j["_checkpoint"]["global_record"];
    // Composed: (100 + 50 x 0.65) / 2 = 66.25; route: 75; penalty (1 + 0.65) / 2.
    assert_eq!(g["scores_mean"]["score_composed"], 66.25);
    assert_eq!(g["scores_mean"]["score_route"], 75.0);
    assert_eq!(g["scores_mean"]["score_penalty"], 0.825);
    // One wall over CARLA's km: 0.1 km x 100 % + 0.1 km x 50 % = 0.15 km.
    assert_eq!(g["infractions"]["collisions_layout"], 6.667);
    assert_eq!(g["status"], "Failed");
    assert_eq!(g["meta"]["exceptions"][0][0], "RouteScenario_1_rep0");
    assert_eq!(j["_checkpoint"]["progress"], serde_json::json!([2, 2]));
    let records = j["_checkpoint"]["records"].as_array().unwrap();
    let ids: Vec<&str> = records
        .iter()
        .map(|r| r["route_id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["RouteScenario_0_rep0", "RouteScenario_1_rep0"]);
    assert_eq!(records[0]["status"], "Perfect", "no infraction at all");
    assert_eq!(records[1]["status"], "Failed");
    assert_eq!(
        records[1]["infractions"]["collisions_layout"][0],
        "Agent collided against object with type=static.wall"
    );
    let labels = j["labels"].as_array().unwrap();
    let values = j["values"].as_array().unwrap();
    assert_eq!((labels.len(), values.len()), (15, 15));
    assert_eq!(labels[5], "Collisions with layout");
    assert_eq!(values[..3], ["66.25", "75.0", "0.825"]);
    assert_eq!(values[5], "6.667");
}

#[test]
fn seeds_are_repetitions_of_a_route() {
    let p = protocol("[3, 7]", "terminate", 2);
    let specs = p.episodes(&["t".into()]);
    let records: Vec<EpisodeRecord> = specs
        .iter()
        .rev()
        .map(|s| {
            let mut r = EpisodeRecord::new(&p, s, 100.0);
            r.outcome = Outcome::Timeout;
            r.finish();
            r
        })
        .collect();
    let j = parse(&carla_json(&p, &records));
    let records = j["_checkpoint"]["records"].as_array().unwrap();
    let ids: Vec<(&str, u64)> = records
        .iter()
        .map(|r| {
            (
                r["route_id"].as_str().unwrap(),
                r["index"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        ids,
        [
            ("RouteScenario_0_rep0", 0),
            ("RouteScenario_0_rep1", 1),
            ("RouteScenario_1_rep0", 2),
            ("RouteScenario_1_rep1", 3)
        ]
    );
    assert_eq!(records[0]["status"], "Failed - Agent timed out");
    assert_eq!(
        records[0]["infractions"]["route_timeout"][0],
        "Route timeout."
    );
}

#[test]
fn off_lane_metres_are_in_the_words_carla_parses() {
    let p = protocol("[0]", "terminate", 1);
    let specs = p.episodes(&["t".into()]);
    let mut r = EpisodeRecord::new(&p, &specs[0], 100.0);
    r.progress_m = 100.0;
    r.progress_unassisted_m = 100.0;
    r.distance_km = 0.2;
    r.off_road_events = 1;
    r.off_road_m = Some(12.3456);
    r.outcome = Outcome::Completed;
    r.finish();
    let j = parse(&carla_json(&p, &[r]));
    let record = &j["_checkpoint"]["records"][0];
    let message = record["infractions"]["outside_route_lanes"][0]
        .as_str()
        .unwrap();
    assert_eq!(
        message,
        "Agent went outside its route lanes for about 12.346 meters (6.17% of the completed route)"
    );
    // CARLA's compute_global_statistics: word 8 of the first message, in km, summed.
    assert_eq!(message.split(' ').nth(8), Some("12.346"));
    assert_eq!(
        j["_checkpoint"]["global_record"]["infractions"]["outside_route_lanes"],
        0.012
    );
    assert_eq!(
        record["status"], "Completed",
        "completed, with an infraction"
    );
}

#[test]
fn interventions_are_carla_infractions_and_end_the_carla_route() {
    let p = protocol("[0]", "intervene", 1);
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
    assert!((r.driving_score - 0.4 * 0.65).abs() < 1e-12);
    assert!((r.driving_score_assisted - 0.9 * 0.65 * 0.65).abs() < 1e-12);
    let j = parse(&carla_json(&p, &[r]));
    let record = &j["_checkpoint"]["records"][0];
    assert_eq!(record["status"], "Failed - Agent deviated from the route");
    assert_eq!(record["num_infractions"], 5);
    assert_eq!(
        record["scores"],
        serde_json::json!({"score_route": 40.0, "score_penalty": 0.65, "score_composed": 26.0})
    );
    // One deviation over CARLA's km: 0.1 km x 40 %.
    assert_eq!(
        j["_checkpoint"]["global_record"]["infractions"]["route_dev"],
        25.0
    );
}
