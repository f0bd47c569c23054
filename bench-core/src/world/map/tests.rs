//! Known-answer tests of the map layer on a 3x2 town whose geometry is computed by hand:
//! nodes at (0,0), (100,0), (200,0), (0,100), (100,100), (200,100); junction radius 12;
//! one 3.5 m lane each way plus 2 m sidewalks. Road 1 runs east from (12,0) to (88,0):
//! its lane -1 (centre y = -1.75) travels east, its lane 1 (y = +1.75) travels west.

use std::f64::consts::{FRAC_PI_4, PI};

use super::*;
use crate::geom::{Pose2, wrap_angle_rad};

fn town() -> (RoadMap, crate::world::towns::Generated) {
    crate::testutil::grid_town()
}

/// The driving lane of road `road` with OpenDRIVE lane id `od`.
fn lane(map: &RoadMap, road: &str, od: i32) -> LaneIx {
    let i = map
        .lanes()
        .iter()
        .position(|l| l.road_od_id == road && l.od_lane_id == od)
        .unwrap();
    LaneIx(i as u32)
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn loads_without_warnings_and_fully_connected() {
    let (map, _) = town();
    assert!(map.warnings.is_empty(), "{:?}", map.warnings);
    assert!(map.repairs.is_empty());
    assert!(close(map.largest_component_share(), 1.0, 1e-12));
    // 7 roads x 2 lanes; junction lanes: corners 2 each, T-junctions 6 each.
    assert_eq!(map.lanes().iter().filter(|l| !l.in_junction()).count(), 14);
    assert_eq!(
        map.lanes().iter().filter(|l| l.in_junction()).count(),
        4 * 2 + 2 * 6
    );
}

#[test]
fn lane_errors_on_forward_lane() {
    let (map, _) = town();
    let east = lane(&map, "1", -1);
    assert!(!map.lane(east).backward);
    assert!(close(map.lane(east).length_m(), 76.0, 1e-3));
    let e = map.lane_errors(east, &Pose2::new(50.0, -1.0, 0.1));
    assert!(close(e.e_y_m, 0.75, 1e-4), "{e:?}"); // y = -1 is left of the eastbound centre
    assert!(close(e.e_psi_rad, 0.1, 1e-6));
    assert!(close(e.at.s_m, 38.0, 1e-3)); // x = 50 is 38 m from the lane's entry at x = 12
}

#[test]
fn lane_errors_on_backward_lane_follow_travel() {
    let (map, _) = town();
    let west = lane(&map, "1", 1);
    assert!(map.lane(west).backward);
    let e = map.lane_errors(west, &Pose2::new(50.0, 2.25, PI - 0.1));
    // Facing west, north (y = 2.25 > 1.75) is on the right: negative e_y.
    assert!(close(e.e_y_m, -0.5, 1e-4), "{e:?}");
    assert!(close(e.e_psi_rad, -0.1, 1e-6));
    // s runs with traffic: entry at x = 88.
    assert!(close(e.at.s_m, 38.0, 1e-3));
    let start = map.pose_at(LanePoint {
        lane: west,
        s_m: 0.0,
    });
    assert!(close(start.position_m.x, 88.0, 1e-3) && close(start.heading_rad.abs(), PI, 1e-6));
}

#[test]
fn next_two_metres_gives_every_branch() {
    let (map, generated) = town();
    let east = lane(&map, "1", -1);
    // 1 m before node 1 (a T-junction with arms W, E, N): straight on and left.
    let branches = map.next(
        LanePoint {
            lane: east,
            s_m: 75.0,
        },
        2.0,
    );
    assert_eq!(branches.len(), 2, "{branches:?}");
    let mut kinds: Vec<Maneuver> = branches
        .iter()
        .map(|b| {
            assert!(close(b.s_m, 1.0, 1e-3));
            generated.intended[&map.lane(b.lane).road_od_id]
        })
        .collect();
    kinds.sort();
    assert_eq!(kinds, vec![Maneuver::Left, Maneuver::Straight]);
    // Mid-lane: one branch, 2 m further.
    let one = map.next(
        LanePoint {
            lane: east,
            s_m: 10.0,
        },
        2.0,
    );
    assert_eq!(
        one,
        vec![LanePoint {
            lane: east,
            s_m: 12.0
        }]
    );
}

#[test]
fn maneuver_labels_match_intended_turns() {
    let (map, generated) = town();
    let east = lane(&map, "1", -1);
    let fork = map
        .fork_ahead(LanePoint {
            lane: east,
            s_m: 20.0,
        })
        .unwrap();
    assert_eq!(fork.label(), "Left+Straight");
    for b in &fork.branches {
        assert_eq!(
            b.maneuver,
            generated.intended[&map.lane(b.first.lane).road_od_id]
        );
    }
    // Road 4 runs north from node 1 to node 4; its lane 1 (x = 98.25) runs south and
    // arrives at node 1 from the north:
    // left is east, right is west.
    let south = lane(&map, "4", 1);
    assert!(close(map.lane(south).points()[0].x, 98.25, 1e-3));
    let fork = map
        .fork_ahead(LanePoint {
            lane: south,
            s_m: 10.0,
        })
        .unwrap();
    assert_eq!(fork.label(), "Left+Right");
    let left = fork
        .branches
        .iter()
        .find(|b| b.maneuver == Maneuver::Left)
        .unwrap();
    assert!(left.delta_heading_rad > 25f64.to_radians());
}

#[test]
fn classification_threshold_is_25_degrees() {
    assert_eq!(Maneuver::classify(26f64.to_radians()), Maneuver::Left);
    assert_eq!(Maneuver::classify(24f64.to_radians()), Maneuver::Straight);
    assert_eq!(Maneuver::classify(-26f64.to_radians()), Maneuver::Right);
    assert_eq!(Maneuver::classify(-24f64.to_radians()), Maneuver::Straight);
}

#[test]
fn executed_maneuver_uses_the_signed_extremum_of_wrapped_yaw() {
    // A right turn starting near +180 degrees wraps through -180: still a right turn.
    let right: Vec<f64> = (0..=90).map(|d| (178.0 - d as f64).to_radians()).collect();
    assert_eq!(Maneuver::executed(&right), Some(Maneuver::Right));
    let left: Vec<f64> = (0..=90)
        .map(|d| wrap_angle_rad((170.0 + d as f64).to_radians()))
        .collect();
    assert_eq!(Maneuver::executed(&left), Some(Maneuver::Left));
    // A lane wobble of +-10 degrees is straight; the larger excursion decides the sign.
    assert_eq!(
        Maneuver::executed(&[0.0, 0.17, -0.1, 0.0]),
        Some(Maneuver::Straight)
    );
    assert_eq!(Maneuver::executed(&[0.0, 0.2, -0.6]), Some(Maneuver::Right));
    assert_eq!(Maneuver::executed(&[]), None);
}

#[test]
fn tracker_follows_the_left_turn_through_the_junction() {
    let (map, generated) = town();
    let east = lane(&map, "1", -1);
    let route = map
        .plan_route(
            LanePoint {
                lane: east,
                s_m: 60.0,
            },
            &[Maneuver::Left],
            60.0,
        )
        .unwrap();
    let turn = route.lanes[1];
    assert_eq!(
        generated.intended[&map.lane(turn).road_od_id],
        Maneuver::Left
    );
    let mut tracker = LaneTracker::at(LanePoint {
        lane: east,
        s_m: 60.0,
    });
    // Drive the left turn's centreline 0.4 m to its outside (the right of travel).
    let mut last = None;
    for p in route.sample(&map, 0.5) {
        let pose = map.pose_at(p);
        let off = Pose2 {
            position_m: pose.from_local(0.0, -0.4),
            heading_rad: pose.heading_rad,
        };
        let e = tracker.update(&map, &off);
        // The first metres of the turn and of the straight lane overlap to within the
        // offset, so only past 6 m is the turn the one geometry can tell.
        if p.lane == turn && p.s_m > 6.0 {
            assert_eq!(e.at.lane, turn, "tracker left the turning lane at {p:?}");
        }
        if e.at.lane == p.lane {
            assert!(close(e.e_y_m, -0.4, 0.02), "at {p:?}: {e:?}");
            assert!(close(e.e_psi_rad, 0.0, 0.03), "at {p:?}: {e:?}");
        }
        last = Some(e);
    }
    assert_eq!(last.unwrap().at.lane, *route.lanes.last().unwrap());
    // Hand-computed point of the turn: arc centre (88, 12), lane radius 12 + 1.75,
    // 45 degrees in; heading 45 degrees.
    let r = 13.75;
    let p = Pose2::new(
        88.0 + r * FRAC_PI_4.sin(),
        12.0 - r * FRAC_PI_4.cos(),
        FRAC_PI_4,
    );
    let e = map.lane_errors(turn, &p);
    assert!(
        close(e.e_y_m, 0.0, 0.02) && close(e.e_psi_rad, 0.0, 0.01),
        "{e:?}"
    );
}

#[test]
fn heading_aware_nearest_picks_the_lane_going_our_way() {
    let (map, _) = town();
    let at = map
        .nearest_waypoint(&Pose2::new(50.0, 0.3, PI), 10.0)
        .unwrap();
    assert_eq!(at.lane, lane(&map, "1", 1)); // westbound although the eastbound centre is as near
    let at = map
        .nearest_waypoint(&Pose2::new(50.0, 0.3, 0.0), 10.0)
        .unwrap();
    assert_eq!(at.lane, lane(&map, "1", -1));
}

#[test]
fn seed_waypoint_walk_is_25_points_2m_apart() {
    let (map, _) = town();
    let east = lane(&map, "1", -1);
    let walk = map.walk(
        LanePoint {
            lane: east,
            s_m: 10.0,
        },
        25,
        2.0,
    );
    assert_eq!(walk.len(), 25);
    for w in walk.windows(2) {
        let d = (map.pose_at(w[1]).position_m - map.pose_at(w[0]).position_m).norm();
        assert!(close(d, 2.0, 0.02), "{d}");
    }
    // 10 m + 24 x 2 m = 58 m, still on the straight lane.
    assert_eq!(
        walk[24],
        LanePoint {
            lane: east,
            s_m: 58.0
        }
    );
}

#[test]
fn surface_under_points() {
    let (map, _) = town();
    assert_eq!(map.surface_at(&Point2::new(50.0, -1.75)), Surface::Driving);
    assert_eq!(map.surface_at(&Point2::new(50.0, -3.4)), Surface::Driving);
    assert_eq!(
        map.surface_at(&Point2::new(50.0, -4.5)),
        Surface::NonDriving("sidewalk")
    );
    assert_eq!(map.surface_at(&Point2::new(50.0, -20.0)), Surface::OffRoad);
}

#[test]
fn spawn_points_are_deterministic_and_indexed() {
    let (map, _) = town();
    let a = map.spawn_points(&SpawnRules::default());
    let b = map.spawn_points(&SpawnRules::default());
    assert_eq!(a, b);
    assert!(a.iter().enumerate().all(|(i, s)| s.index == i));
    assert!(a.iter().all(|s| !map.lane(s.at.lane).in_junction()));
    // 76 m lanes: points at 2, 22, 42, 62 m on each of 14 lanes.
    assert_eq!(a.len(), 14 * 4);
}

#[test]
fn routes_between_all_lanes_and_by_maneuver() {
    let (map, _) = town();
    let n = map.lanes().len() as u32;
    for a in 0..n {
        for b in 0..n {
            let r = map.shortest_route(
                LanePoint {
                    lane: LaneIx(a),
                    s_m: 0.5,
                },
                LanePoint {
                    lane: LaneIx(b),
                    s_m: 0.5,
                },
                false,
            );
            let r = r.unwrap_or_else(|| panic!("no route {a} -> {b}"));
            for w in r.lanes.windows(2) {
                assert!(map.lane(w[0]).successors.contains(&w[1]));
            }
        }
    }
    // Straight along road 1: 26 m to its end, 24 m through node 1, then 10 m on road 3.
    let east = lane(&map, "1", -1);
    let east2 = lane(&map, "3", -1);
    let r = map
        .shortest_route(
            LanePoint {
                lane: east,
                s_m: 50.0,
            },
            LanePoint {
                lane: east2,
                s_m: 10.0,
            },
            false,
        )
        .unwrap();
    assert!(close(r.length_m, 26.0 + 24.0 + 10.0, 0.01), "{r:?}");
    let err = map
        .plan_route(
            LanePoint {
                lane: east,
                s_m: 50.0,
            },
            &[Maneuver::Right],
            100.0,
        )
        .unwrap_err();
    assert!(
        matches!(
            err,
            RouteError::ManeuverUnavailable {
                wanted: Maneuver::Right,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn bad_files_give_clear_errors() {
    let err = RoadMap::from_xml("x", "bad.xodr", "<OpenDRIVE><road id=\"1\"").unwrap_err();
    assert!(
        matches!(err, MapError::Import { .. }) && err.to_string().starts_with("bad.xodr: "),
        "{err}"
    );
    let err = RoadMap::from_xml("x", "empty.xodr", "").unwrap_err();
    assert!(err.to_string().contains("empty.xodr"), "{err}");
    let sidewalk_only = r#"<OpenDRIVE><header revMajor="1" revMinor="4"/>
<road id="1" length="10" junction="-1"><planView><geometry s="0" x="0" y="0" hdg="0" length="10"><line/></geometry></planView>
<lanes><laneSection s="0"><center><lane id="0" type="none"/></center><right><lane id="-1" type="sidewalk"><width sOffset="0" a="2" b="0" c="0" d="0"/></lane></right></laneSection></lanes></road></OpenDRIVE>"#;
    let err = RoadMap::from_xml("x", "walk.xodr", sidewalk_only).unwrap_err();
    assert!(
        matches!(err, MapError::NoDrivingLanes { lanes: 1, .. }),
        "{err}"
    );
    let err = RoadMap::from_file("/nonexistent/dir/map.xodr").unwrap_err();
    assert!(
        matches!(err, MapError::Read { .. })
            && err.to_string().contains("/nonexistent/dir/map.xodr")
    );
}

/// A road whose link names a junction the file lacks loads with a warning naming both,
/// as `towns check` shows it.
#[test]
fn a_link_to_a_missing_junction_is_a_warning_at_load() {
    let xml = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/towns/town-a.xodr"),
    )
    .unwrap();
    let broken = xml.replacen(
        "<successor elementType=\"junction\" elementId=\"1001\"",
        "<successor elementType=\"junction\" elementId=\"9999\"",
        1,
    );
    assert_ne!(broken, xml);
    let map = RoadMap::from_xml("broken", "broken.xodr", &broken).unwrap();
    assert_eq!(
        map.warnings_by_kind().get("MissingLinkTarget"),
        Some(&1),
        "{:?}",
        map.warnings
    );
    assert!(
        map.warnings[0].message.contains("junction 9999"),
        "{:?}",
        map.warnings
    );
}
