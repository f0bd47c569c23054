//! One demonstration capture, the unit of the paper's route generator: from a spawn
//! point, with the paper's randomised start (dpsi0 ~ U(-3, 3) deg, lateral ~
//! U(-0.25, 0.25) m, longitudinal ~ U(-0.5, 0.5) m), the expert drives a route that takes
//! the planned maneuver at the next fork, at 18 mph with lane changes disabled, while
//! every frame of the sensor rig and the expert's action are recorded; the executed
//! maneuver is then classified from the yaw trajectory (signed extremum of
//! wrap(psi_t - psi_0), 25 deg threshold) so the caller can verify it.

use std::sync::Arc;

use bench_core::contract::{BEV_CELLS, CAMERA_OBS_PX, COMMANDS, WAYPOINTS};
use bench_core::episode::env::{Env, EnvConfig, EpisodeStart, StartPerturbation};
use bench_core::episode::expert::{Expert, ExpertConfig, TARGET_SPEED_MPS};
use bench_core::episode::policy::{Inputs, Policy};
use bench_core::world::map::RoutePath;
use bench_core::world::map::{Maneuver, SpawnPoint};
use bench_core::world::scene::Scene;
use bench_core::world::sim::VehicleSpec;

/// The paper's capture length: 30 s at 20 Hz.
pub const CAPTURE_FRAMES: usize = 600;
/// LiDAR range noise of the demonstrations, metres (standard deviation).
pub const CAPTURE_LIDAR_NOISE_STD_M: f64 = 0.02;

/// How a capture senses and how long it runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaptureConfig {
    /// Frames to record.
    pub frames: usize,
    /// LiDAR range noise, metres (standard deviation).
    pub lidar_noise_std_m: f64,
}

impl Default for CaptureConfig {
    fn default() -> Self {
        Self {
            frames: CAPTURE_FRAMES,
            lidar_noise_std_m: CAPTURE_LIDAR_NOISE_STD_M,
        }
    }
}

/// A recorded capture: per frame, the observation the expert saw (one frame each; the
/// trainer builds K-frame windows from consecutive frames) and the action it took.
#[derive(Debug, Clone, PartialEq)]
pub struct Capture {
    /// The spawn point it started from.
    pub spawn_index: usize,
    /// The maneuver planned at the next fork.
    pub planned: Maneuver,
    /// The maneuver the yaw trajectory shows (None: unclear).
    pub executed: Option<Maneuver>,
    /// The start's perturbation.
    pub start: StartPerturbation,
    /// Frames recorded.
    pub frames: usize,
    /// `[frames, 96, 96, 3]`, 0..=255.
    pub rgb: Vec<u8>,
    /// `[frames, 64, 64]`.
    pub lidar: Vec<f32>,
    /// `[frames, 5]`.
    pub telemetry: Vec<f32>,
    /// `[frames, 25, 3]`.
    pub waypoints: Vec<f32>,
    /// `[frames, 25, 3]`: the waypoint encoding along the expert's route.
    pub route: Vec<f32>,
    /// `[frames, 4]`: the route's one-hot command.
    pub command: Vec<f32>,
    /// `[frames, 3]`: throttle, brake, steer (contract: steer positive = right).
    pub actions: Vec<f32>,
    /// Heading at each frame, radians.
    pub yaw_rad: Vec<f64>,
    /// Contact starts with props.
    pub collisions: usize,
    /// Transitions off the driving lanes.
    pub off_road_events: u32,
}

/// Drive one capture. `Err` if the map offers no route taking `planned` from `spawn`.
pub fn roll_out(
    scene: &Arc<Scene>,
    spawn: &SpawnPoint,
    planned: Maneuver,
    start: &StartPerturbation,
    capture: &CaptureConfig,
    seed: u64,
) -> Result<Capture, String> {
    let frames = capture.frames;
    // Long enough that the route never ends inside the capture.
    let length_m = frames as f64 * 0.05 * TARGET_SPEED_MPS + 60.0;
    let route = scene
        .map
        .plan_route(spawn.at, &[planned], length_m)
        .map_err(|e| e.to_string())?;
    let config = EnvConfig {
        inputs: Inputs::ALL,
        history_k: 1,
        vary_lighting: true,
        lidar_noise_std_m: capture.lidar_noise_std_m,
        ..EnvConfig::default()
    };
    let episode = EpisodeStart {
        route: Arc::new(RoutePath::new(&scene.map, &route)),
        pose: start.apply(&spawn.pose),
        speed_mps: 0.0,
        seed,
    };
    let mut env = Env::new(scene.clone(), config, &episode);
    let mut expert = Expert::new(ExpertConfig::default(), &VehicleSpec::default());
    let frame_rgb = CAMERA_OBS_PX * CAMERA_OBS_PX * 3;
    let mut c = Capture {
        spawn_index: spawn.index,
        planned,
        executed: None,
        start: *start,
        frames,
        rgb: Vec::with_capacity(frames * frame_rgb),
        lidar: Vec::with_capacity(frames * BEV_CELLS * BEV_CELLS),
        telemetry: Vec::with_capacity(frames * 5),
        waypoints: Vec::with_capacity(frames * WAYPOINTS * 3),
        route: Vec::with_capacity(frames * WAYPOINTS * 3),
        command: Vec::with_capacity(frames * COMMANDS),
        actions: Vec::with_capacity(frames * 3),
        yaw_rad: Vec::with_capacity(frames),
        collisions: 0,
        off_road_events: 0,
    };
    for _ in 0..frames {
        let o = env.observation();
        c.rgb.extend(
            o.rgb
                .iter()
                .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8),
        );
        c.lidar.extend_from_slice(&o.lidar);
        c.telemetry.extend_from_slice(&o.telemetry);
        c.waypoints.extend_from_slice(&o.waypoints);
        c.route.extend_from_slice(&o.route);
        c.command.extend_from_slice(&o.command);
        c.yaw_rad.push(o.privileged.pose.heading_rad);
        let a = expert.act(&[o]).map_err(|e| e.to_string())?[0];
        c.actions.extend([a.throttle, a.brake, a.steer]);
        env.step(&a);
    }
    c.executed = Maneuver::executed(&c.yaw_rad);
    c.collisions = env.monitor().collisions.len();
    c.off_road_events = env.monitor().off_road_events;
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(frames: usize) -> CaptureConfig {
        CaptureConfig {
            frames,
            ..CaptureConfig::default()
        }
    }
    use rand::SeedableRng;

    fn town_a() -> Arc<Scene> {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/towns/town-a.xodr");
        Arc::new(Scene::new(
            bench_core::world::map::RoadMap::from_file(path).unwrap(),
        ))
    }

    #[test]
    fn the_executed_maneuver_is_the_planned_one_and_captures_repeat() {
        let scene = town_a();
        let spawns = scene.map.spawn_points(&Default::default());
        // For each maneuver, the first spawn point whose next fork offers it.
        let offering = |m: Maneuver| {
            spawns
                .iter()
                .find(|s| {
                    scene
                        .map
                        .fork_ahead(s.at)
                        .is_some_and(|f| f.maneuvers().contains(&m))
                })
                .expect("offered somewhere")
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let start = StartPerturbation::draw(&mut rng);
        assert!(
            start.dpsi_deg.abs() <= 3.0
                && start.lateral_m.abs() <= 0.25
                && start.longitudinal_m.abs() <= 0.5
        );
        for m in [Maneuver::Left, Maneuver::Straight, Maneuver::Right] {
            let c = roll_out(&scene, offering(m), m, &start, &frames(240), 9).unwrap();
            assert_eq!(c.executed, Some(m), "planned {m}");
            assert_eq!((c.collisions, c.off_road_events), (0, 0));
            assert_eq!(c.rgb.len(), 240 * 96 * 96 * 3);
            assert_eq!(
                (c.actions.len(), c.telemetry.len(), c.waypoints.len()),
                (720, 1200, 240 * 75)
            );
            let steer_sum: f32 = c.actions.chunks(3).map(|a| a[2]).sum();
            match m {
                Maneuver::Left => assert!(steer_sum < -1.0, "left is negative contract steer"),
                Maneuver::Right => assert!(steer_sum > 1.0),
                Maneuver::Straight => {}
            }
        }
        let spawn = offering(Maneuver::Left);
        let a = roll_out(&scene, spawn, Maneuver::Left, &start, &frames(60), 9).unwrap();
        let b = roll_out(&scene, spawn, Maneuver::Left, &start, &frames(60), 9).unwrap();
        assert!(a == b, "a capture is a pure function of its inputs");
    }
}
