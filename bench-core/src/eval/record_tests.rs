//! The episode record: its CSV row, read back, and the columns that follow from its
//! fields.

use super::tests::RECOVERY;
use super::*;
use crate::eval::run::record;

#[test]
fn records_survive_their_csv_row() {
    let p = Protocol::from_toml("r.toml", RECOVERY).unwrap();
    let spec = &p.episodes(&["t,own".into()])[1];
    let mut rec = EpisodeRecord::new(&p, spec, 80.0);
    rec.steps = 37;
    rec.progress_m = 12.5;
    rec.distance_km = 0.01825;
    rec.collisions_building = 1;
    rec.collisions_pole = 2;
    rec.interventions_stuck = 4;
    // Stuck first at 5 m, with one collision before.
    rec.first_intervention = Some(FailureCause::Stuck);
    rec.progress_unassisted_m = 5.0;
    rec.collisions_unassisted = 1;
    rec.recovered = Some(false);
    rec.outcome = Outcome::Failed(FailureCause::Collision);
    rec.failure_reason = "a, \"b\"\nc".into();
    rec.finish();
    let csv = episodes_csv(std::slice::from_ref(&rec));
    let back = parse_episodes_csv(&csv, "e.csv").unwrap();
    assert_eq!(
        back,
        vec![rec.clone()],
        "every field reads back, quoted where needed"
    );
    assert_eq!(back[0].town, "t,own");
    assert_eq!((back[0].collisions, back[0].interventions), (3, 4));
    assert!((back[0].driving_score_assisted - 12.5 / 80.0 * 0.65f64.powi(3)).abs() < 1e-12);
    assert!((back[0].driving_score - 5.0 / 80.0 * 0.65).abs() < 1e-12);
    assert_eq!(back[0].first_intervention, Some(FailureCause::Stuck));
    assert!((back[0].interventions_per_km - 4.0 / 0.01825).abs() < 1e-9);
    assert!(
        parse_episodes_csv("nope\n", "e.csv")
            .unwrap_err()
            .to_string()
            .contains("header")
    );
    // A bad value names the file, the line and the field.
    let bad = csv.replacen(",collision,", ",crashed,", 1);
    let e = parse_episodes_csv(&bad, "e.csv").unwrap_err().to_string();
    assert!(
        e.contains("e.csv line 2") && e.contains("unknown outcome"),
        "{e}"
    );
    // A doctored distance (the rates are recomputed from it) is refused, naming it.
    for bad in ["-1", "inf", "NaN"] {
        let doctored = episodes_csv(&[EpisodeRecord {
            distance_km: 1.0,
            ..rec.clone()
        }])
        .replacen(",1.000000,", &format!(",{bad},"), 1);
        let e = parse_episodes_csv(&doctored, "e.csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("e.csv") && e.contains("`distance_km`") && e.contains("episode 1"),
            "{bad}: {e}"
        );
    }
    let short = format!("{}1,2\n", csv.lines().next().unwrap().to_string() + "\n");
    let e = parse_episodes_csv(&short, "e.csv").unwrap_err().to_string();
    assert!(e.contains("line 2") && e.contains("fields"), "{e}");
}

/// Adding a per-episode metric is one field of [`EpisodeRecord`] and its computation:
/// the header, the row and the reader follow from the declaration.
#[test]
fn the_episode_columns_are_the_record_fields() {
    let header = record::episode_header();
    assert_eq!(
        header,
        "episode,protocol,town,condition,route,seed,dy_m,dpsi_deg,steps,duration_s,route_length_m,progress_m,progress_unassisted_m,route_completion,route_completion_assisted,distance_km,collisions,collisions_building,collisions_wall,collisions_pole,collisions_tree,collisions_unassisted,collisions_vehicle,collisions_vehicle_ego_into,collisions_vehicle_into_ego,collisions_vehicle_unassisted,off_road_events,off_road_m,interventions,interventions_collision,interventions_off_road,interventions_stuck,interventions_deviation,first_intervention,collisions_per_km,collisions_vehicle_per_km,off_road_events_per_km,interventions_per_km,autonomy,driving_score,driving_score_assisted,clamped_steps,recovered,time_to_recover_s,outcome,failure_reason"
    );
    // With no rows, the files are their header alone.
    assert_eq!(episodes_csv(&[]), format!("{header}\n"));
    assert_eq!(
        RecoveryGrid::of(&[], &crate::eval::Aggregate::of(&[], true)).csv(),
        "dy_m,dpsi_deg,trials,successes,rate,rate_lo,rate_hi,median_time_to_recover_s,interval\n"
    );
}

/// A run written before traffic (no `collisions_vehicle*` columns, no `off_road_m`) still
/// reads, as zeros and empty;
/// vehicle collisions enter the driving score at CARLA's 0.60.
#[test]
fn episodes_from_before_traffic_read_and_vehicle_collisions_are_penalised() {
    let mut r = EpisodeRecord {
        route_length_m: 100.0,
        progress_m: 100.0,
        progress_unassisted_m: 100.0,
        distance_km: 0.1,
        collisions_pole: 1,
        collisions_unassisted: 1,
        collisions_vehicle_ego_into: 1,
        collisions_vehicle_into_ego: 1,
        collisions_vehicle_unassisted: 2,
        ..EpisodeRecord::default()
    };
    r.finish();
    assert_eq!(r.collisions_vehicle, 2);
    assert!((r.collisions_vehicle_per_km - 20.0).abs() < 1e-9);
    assert!(
        (r.driving_score - 0.65 * 0.6 * 0.6).abs() < 1e-12,
        "{}",
        r.driving_score
    );
    let mut alone = EpisodeRecord {
        collisions_vehicle_ego_into: 0,
        collisions_vehicle_into_ego: 0,
        collisions_vehicle_unassisted: 0,
        ..r.clone()
    };
    alone.finish();
    let text = episodes_csv(&[alone]);
    // Drop columns, as an older roadtest wrote the file.
    let without = |drop: &dyn Fn(&str) -> bool| -> String {
        let keep: Vec<bool> = text
            .lines()
            .next()
            .unwrap()
            .split(',')
            .map(|c| !drop(c))
            .collect();
        text.lines()
            .map(|l| {
                l.split(',')
                    .zip(&keep)
                    .filter(|(_, k)| **k)
                    .map(|(c, _)| c)
                    .collect::<Vec<_>>()
                    .join(",")
                    + "\n"
            })
            .collect()
    };
    let before_traffic = without(&|c| c.starts_with("collisions_vehicle") || c == "off_road_m");
    let before_off_road_m = without(&|c| c == "off_road_m");
    for old in [before_traffic, before_off_road_m] {
        let back = record::parse_episodes_csv(&old, "old.csv").unwrap();
        assert_eq!((back[0].collisions_vehicle, back[0].off_road_m), (0, None));
        assert_eq!(episodes_csv(&back), text, "it reads back to today's file");
    }
}

/// `collisions` is every contact: props and vehicles (CARLA's sense); the driving score
/// still weighs them apart.
#[test]
fn collisions_count_props_and_vehicles() {
    let mut r = EpisodeRecord {
        route_length_m: 100.0,
        progress_m: 100.0,
        progress_unassisted_m: 100.0,
        distance_km: 0.5,
        collisions_wall: 1,
        collisions_unassisted: 1,
        collisions_vehicle_ego_into: 2,
        collisions_vehicle_unassisted: 2,
        ..EpisodeRecord::default()
    };
    r.finish();
    assert_eq!((r.collisions, r.collisions_vehicle), (3, 2));
    assert!((r.collisions_per_km - 6.0).abs() < 1e-12, "3 over 0.5 km");
    assert!((r.collisions_vehicle_per_km - 4.0).abs() < 1e-12);
    assert!((r.driving_score - 0.65 * 0.6 * 0.6).abs() < 1e-12);
    assert!((r.driving_score_assisted - 0.65 * 0.6 * 0.6).abs() < 1e-12);
}

/// Counts that contradict each other are refused, naming the episode and the column.
#[test]
fn inconsistent_counts_are_refused() {
    let good = EpisodeRecord {
        index: 4,
        route_length_m: 100.0,
        progress_m: 60.0,
        progress_unassisted_m: 60.0,
        distance_km: 0.06,
        collisions_pole: 1,
        collisions_unassisted: 1,
        off_road_m: Some(10.0),
        ..EpisodeRecord::default()
    };
    let text = episodes_csv(std::slice::from_ref(&good));
    assert!(record::parse_episodes_csv(&text, "e.csv").is_ok());
    for (bad, column) in [
        (
            EpisodeRecord {
                collisions_unassisted: 2,
                ..good.clone()
            },
            "collisions_unassisted",
        ),
        (
            EpisodeRecord {
                collisions_vehicle_unassisted: 1,
                ..good.clone()
            },
            "collisions_vehicle_unassisted",
        ),
        (
            EpisodeRecord {
                progress_unassisted_m: 61.0,
                ..good.clone()
            },
            "progress_unassisted_m",
        ),
        (
            EpisodeRecord {
                off_road_m: Some(61.0),
                ..good.clone()
            },
            "off_road_m",
        ),
        (
            EpisodeRecord {
                off_road_m: Some(-1.0),
                ..good.clone()
            },
            "off_road_m",
        ),
        (
            EpisodeRecord {
                interventions_stuck: 1,
                ..good.clone()
            },
            "first_intervention",
        ),
        (
            EpisodeRecord {
                first_intervention: Some(FailureCause::Stuck),
                ..good.clone()
            },
            "first_intervention",
        ),
    ] {
        let text = episodes_csv(&[bad]);
        let e = record::parse_episodes_csv(&text, "e.csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("e.csv") && e.contains("episode 4") && e.contains(&format!("`{column}`")),
            "{column}: {e}"
        );
    }
}
