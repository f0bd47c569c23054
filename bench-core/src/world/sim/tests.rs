//! Physics sanity on the hand-computable grid town (see `testutil`): the sedan settles,
//! drives straight, steers the way the sign says, records what it hits, and keeps
//! driving on the ground beside the road.

use std::sync::Arc;

use super::*;
use crate::geom::{Point2, Pose2, wrap_angle_rad};
use crate::world::map::Surface;
use crate::world::scene::{Prop, PropBox, PropKind, Scene, place_props};

fn scene(props: Vec<Prop>) -> Arc<Scene> {
    Arc::new(Scene::with_props(crate::testutil::grid_town().0, props))
}

fn run(world: &mut World, control: Control, steps: usize) -> Vec<(usize, PropKind)> {
    let mut hits = Vec::new();
    for _ in 0..steps {
        hits.extend(world.step(&control).collisions);
    }
    hits
}

const EAST_LANE: Pose2 = Pose2 {
    position_m: Point2::new(20.0, -1.75),
    heading_rad: 0.0,
};

#[test]
fn settles_at_rest_on_its_wheels() {
    let mut w = World::new(scene(vec![]), &VehicleSpec::default(), &EAST_LANE, 0.0);
    run(&mut w, Control::default(), 40);
    let s = w.state();
    assert!(s.speed_mps < 0.05, "{}", s.speed_mps);
    assert!(
        s.frame.origin_m.z.abs() < 0.05,
        "ground origin z {}",
        s.frame.origin_m.z
    );
    assert!((s.frame.axes[(2, 2)] - 1.0).abs() < 1e-3, "stays level");
    assert!((s.pose.position_m - EAST_LANE.position_m).norm() < 0.05);
}

#[test]
fn throttle_drives_straight_and_brake_stops() {
    let mut w = World::new(scene(vec![]), &VehicleSpec::default(), &EAST_LANE, 0.0);
    let throttle = Control {
        throttle: 0.5,
        ..Control::default()
    };
    run(&mut w, throttle, 60);
    let s = w.state();
    // 0.5 x 6400 N on 1600 kg, less rolling resistance and drag: about 1.8 m/s^2.
    assert!(s.speed_mps > 4.0 && s.speed_mps < 6.5, "{}", s.speed_mps);
    assert!((s.pose.position_m.y - EAST_LANE.position_m.y).abs() < 0.02);
    assert!(wrap_angle_rad(s.pose.heading_rad).abs() < 1e-3);
    assert!(s.velocity_mps.x > 0.0 && s.acceleration_mps2.x > 1.0);
    run(
        &mut w,
        Control {
            brake: 1.0,
            ..Control::default()
        },
        60,
    );
    assert!(w.state().speed_mps < 0.1);
}

#[test]
fn positive_steer_left_turns_left_at_the_bicycle_model_rate() {
    let spec = VehicleSpec::default();
    let mut w = World::new(scene(vec![]), &spec, &EAST_LANE, 6.0);
    let steer = 0.2;
    run(
        &mut w,
        Control {
            throttle: 0.1,
            steer_left: steer,
            ..Control::default()
        },
        30,
    );
    let s = w.state();
    assert!(s.yaw_rate_rad_s > 0.0 && s.pose.position_m.y > EAST_LANE.position_m.y);
    let expected = s.speed_mps * (steer * spec.max_steer_rad()).tan() / spec.wheelbase_m;
    assert!(
        (s.yaw_rate_rad_s - expected).abs() < 0.2 * expected,
        "yaw rate {} vs kinematic {expected}",
        s.yaw_rate_rad_s
    );
    let mut right = World::new(scene(vec![]), &spec, &EAST_LANE, 6.0);
    run(
        &mut right,
        Control {
            steer_left: -steer,
            ..Control::default()
        },
        30,
    );
    assert!(right.state().yaw_rate_rad_s < 0.0);
}

#[test]
fn hitting_a_wall_records_one_collision_of_its_kind() {
    let wall = Prop {
        kind: PropKind::Wall,
        boxes: vec![PropBox {
            center_m: Point2::new(40.0, -1.75),
            heading_rad: std::f64::consts::FRAC_PI_2,
            half_length_m: 3.0,
            half_width_m: 0.2,
            bottom_m: 0.0,
            top_m: 2.0,
            rgb: [0.5, 0.5, 0.5],
        }],
    };
    let mut w = World::new(scene(vec![wall]), &VehicleSpec::default(), &EAST_LANE, 8.0);
    let hits = run(
        &mut w,
        Control {
            throttle: 0.3,
            ..Control::default()
        },
        60,
    );
    assert_eq!(hits, vec![(0, PropKind::Wall)], "one contact start");
    assert!(w.in_contact() || w.state().speed_mps < 2.0);
    assert!(
        w.state().pose.position_m.x < 40.0,
        "the wall stopped the car"
    );
}

#[test]
fn a_car_that_leaves_the_road_keeps_driving_beside_it() {
    let map_scene = scene(vec![]);
    let south = Pose2::new(50.0, -1.75, -std::f64::consts::FRAC_PI_2);
    let mut w = World::new(map_scene.clone(), &VehicleSpec::default(), &south, 5.0);
    run(
        &mut w,
        Control {
            throttle: 0.3,
            ..Control::default()
        },
        80,
    );
    let s = w.state();
    assert!(s.pose.position_m.y < -20.0, "{:?}", s.pose.position_m);
    assert_eq!(
        map_scene.map.surface_at(&s.pose.position_m),
        Surface::OffRoad
    );
    assert!(s.speed_mps > 4.0 && s.frame.origin_m.z.abs() < 0.05);
    // ... and can turn round and come back.
    run(
        &mut w,
        Control {
            throttle: 0.3,
            steer_left: 1.0,
            ..Control::default()
        },
        60,
    );
    assert!(w.state().yaw_rate_rad_s.abs() > 0.3);
}

#[test]
fn the_same_inputs_give_bit_identical_trajectories() {
    let sc = Arc::new(Scene::new(crate::testutil::grid_town().0));
    let drive = move || {
        let mut w = World::new(sc.clone(), &VehicleSpec::default(), &EAST_LANE, 3.0);
        (0..100)
            .map(|i| {
                let c = Control {
                    throttle: 0.4,
                    steer_left: 0.3 * (i as f64 * 0.1).sin(),
                    brake: 0.0,
                };
                w.step(&c);
                w.state()
            })
            .collect::<Vec<_>>()
    };
    let (a, b) = (drive(), std::thread::spawn(drive.clone()).join().unwrap());
    assert_eq!(a, b);
}

#[test]
fn props_stand_off_road_and_are_placed_deterministically() {
    let map = crate::testutil::grid_town().0;
    let props = place_props(&map);
    assert!(props.len() > 20, "{} props", props.len());
    assert_eq!(props, place_props(&map));
    // Everything a car could touch stands off the road (a crown may overhang a sidewalk).
    for p in &props {
        for b in p.boxes.iter().filter(|b| b.bottom_m < 2.0) {
            for c in b.corners() {
                assert_eq!(
                    map.surface_at(&c),
                    Surface::OffRoad,
                    "{:?} corner {c:?}",
                    p.kind
                );
            }
        }
    }
    let kinds: std::collections::BTreeSet<_> = props.iter().map(|p| p.kind).collect();
    assert_eq!(kinds.len(), 4, "{kinds:?}");
}
