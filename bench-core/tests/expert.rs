//! The expert autopilot's acceptance check: 20 routes with turns on each built-in
//! training town and on two CARLA maps, 60 s each, with zero collisions, zero off-road
//! events and the vehicle centre within 0.5 m of the route's lane centre at least 95 %
//! of the time. CARLA maps are skipped (with a message) where ../shared is absent.

use std::path::PathBuf;
use std::sync::Arc;

use bench_core::episode::env::{Env, EnvConfig, EpisodeStart};
use bench_core::episode::expert::{Expert, ExpertConfig};
use bench_core::episode::policy::{Inputs, Policy};
use bench_core::world::map::RoadMap;
use bench_core::world::map::RoutePath;
use bench_core::world::routes::route_set;
use bench_core::world::scene::Scene;
use bench_core::world::sim::VehicleSpec;

const STEPS_60_S: usize = 1200;

struct Tally {
    steps: usize,
    within_half_metre: usize,
    collisions: usize,
    off_road_events: u32,
    turns: usize,
    distance_m: f64,
}

fn drive_routes(map: RoadMap) -> Tally {
    let scene = Arc::new(Scene::new(map));
    let cases = route_set(&scene.map, 20, 600.0);
    assert_eq!(cases.len(), 20, "{}: 20 routes", scene.map.name);
    let mut t = Tally {
        steps: 0,
        within_half_metre: 0,
        collisions: 0,
        off_road_events: 0,
        turns: 0,
        distance_m: 0.0,
    };
    let mut expert = Expert::new(ExpertConfig::default(), &VehicleSpec::default());
    for case in &cases {
        t.turns += case
            .maneuvers
            .iter()
            .filter(|m| m.to_string() != "straight")
            .count();
        let start = EpisodeStart {
            route: Arc::new(RoutePath::new(&scene.map, &case.route)),
            pose: case.spawn.pose,
            speed_mps: 0.0,
            seed: case.index as u64,
        };
        let config = EnvConfig {
            inputs: Inputs::NONE,
            ..EnvConfig::default()
        };
        let mut env = Env::new(scene.clone(), config, &start);
        expert.reset(0);
        for _ in 0..STEPS_60_S {
            let action = expert.act(&[env.observation()]).unwrap()[0];
            let step = env.step(&action);
            t.steps += 1;
            t.within_half_metre += usize::from(step.route_e_y_m.abs() < 0.5);
        }
        let m = env.monitor();
        t.collisions += m.collisions.len();
        t.off_road_events += m.off_road_events;
        t.distance_m += m.distance_m;
        assert!(
            m.distance_m > 300.0,
            "{} route {}: only {:.0} m in 60 s",
            scene.map.name,
            case.index,
            m.distance_m
        );
    }
    t
}

fn check(name: &str, t: &Tally) {
    let share = t.within_half_metre as f64 / t.steps as f64;
    eprintln!(
        "{name}: {} steps, {:.1} km, {} turns, {} collisions, {} off-road events, {:.2} % within 0.5 m",
        t.steps,
        t.distance_m / 1000.0,
        t.turns,
        t.collisions,
        t.off_road_events,
        100.0 * share
    );
    assert!(t.turns >= 20, "{name}: routes include turns");
    assert_eq!(t.collisions, 0, "{name}");
    assert_eq!(t.off_road_events, 0, "{name}");
    assert!(share >= 0.95, "{name}: {share}");
}

#[test]
fn expert_drives_twenty_routes_on_each_training_town() {
    let towns = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/towns");
    for town in ["town-a", "town-b"] {
        let map = RoadMap::from_file(towns.join(format!("{town}.xodr"))).unwrap();
        check(town, &drive_routes(map));
    }
}

#[test]
fn expert_drives_twenty_routes_on_two_carla_maps() {
    let dir = std::env::var_os("ROADTEST_CARLA_MAPS")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/carla-maps")
        });
    if !dir.join("Town01.xodr").exists() {
        eprintln!(
            "SKIPPED: no CARLA maps at {} (set ROADTEST_CARLA_MAPS)",
            dir.display()
        );
        return;
    }
    for town in ["Town01", "Town02"] {
        let map = RoadMap::from_file(dir.join(format!("{town}.xodr"))).unwrap();
        check(town, &drive_routes(map));
    }
}
