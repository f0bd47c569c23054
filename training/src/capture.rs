//! One demonstration capture, the unit of the paper's route generator: from a spawn
//! point, with the paper's randomised start (dpsi0 ~ U(-3, 3) deg, lateral ~
//! U(-0.25, 0.25) m, longitudinal ~ U(-0.5, 0.5) m), the expert drives a route that takes
//! the planned maneuver at the next fork, at 18 mph with lane changes disabled, while
//! every frame of the sensor rig and the expert's action are recorded; the executed
//! maneuver is then classified from the yaw trajectory (signed extremum of
//! wrap(psi_t - psi_0), 25 deg threshold) so the caller can verify it.
//!
//! A recovery-route capture (the seed's later "recovery-route generator") starts instead at
//! one of the recovery protocol's controlled offsets from a straight lane, moving at the
//! protocol's initial speed, and records the expert's correction back to the lane.

use std::sync::Arc;

use bench_core::contract::{self, BEV_CELLS, CAMERA_OBS_PX, COMMANDS, WAYPOINTS};
use bench_core::episode::env::{Env, EnvConfig, EpisodeStart, StartPerturbation};
use bench_core::episode::expert::{Expert, ExpertConfig, TARGET_SPEED_MPS};
use bench_core::episode::policy::{Inputs, Policy};
use bench_core::eval::run::judge::{Judge, Verdict};
use bench_core::eval::run::outcome::Outcome;
use bench_core::eval::run::protocol::RecoverySection;
use bench_core::geom::Pose2;
use bench_core::world::map::{Maneuver, SpawnPoint};
use bench_core::world::map::{Route, RoutePath};
use bench_core::world::routes::RouteCase;
use bench_core::world::scene::Scene;
use bench_core::world::sim::VehicleSpec;
use bench_core::world::traffic::{TrafficConfig, TrafficVehicle};

use crate::error::DataError;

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
    /// Other cars per km of driving lane (reactive; 0: the expert drives alone, as in
    /// the seed).
    pub traffic_per_km: f64,
}

impl Default for CaptureConfig {
    fn default() -> Self {
        Self {
            frames: CAPTURE_FRAMES,
            lidar_noise_std_m: CAPTURE_LIDAR_NOISE_STD_M,
            traffic_per_km: 0.0,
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
    /// The start's perturbation (a recovery capture's offset, internal convention).
    pub start: StartPerturbation,
    /// Where the car stood at the first frame.
    pub start_pose: Pose2,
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
    /// Contact starts with props and other vehicles.
    pub collisions: usize,
    /// Transitions off the driving lanes.
    pub off_road_events: u32,
    /// A recovery capture: when the protocol's held stretch on the lane began, seconds
    /// (None: not recovered within its window, or not a recovery capture).
    pub time_to_recover_s: Option<f64>,
    /// Distance from the route's lane centre after the last frame, metres, positive left.
    pub end_e_y_m: f64,
    /// Heading error against the route after the last frame, radians.
    pub end_e_psi_rad: f64,
}

/// Drive one capture. `Err` if the map offers no route taking `planned` from `spawn`.
pub fn roll_out(
    scene: &Arc<Scene>,
    spawn: &SpawnPoint,
    planned: Maneuver,
    start: &StartPerturbation,
    capture: &CaptureConfig,
    seed: u64,
) -> Result<Capture, DataError> {
    roll_out_with(scene, spawn, planned, start, capture, seed, Sensors::On)
}

/// Whether a capture renders the camera and scans the LiDAR.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sensors {
    /// Every input, recorded.
    On,
    /// No camera and no LiDAR (`rgb` and `lidar` stay empty): the drive, the actions and
    /// every other field are those of [`Sensors::On`], because the expert reads only the
    /// privileged state and the sensors draw from their own noise streams. A capture that
    /// fails verification costs its physics, not its rendering.
    Off,
}

/// [`roll_out`], with or without the camera and LiDAR.
pub fn roll_out_with(
    scene: &Arc<Scene>,
    spawn: &SpawnPoint,
    planned: Maneuver,
    start: &StartPerturbation,
    capture: &CaptureConfig,
    seed: u64,
    sensors: Sensors,
) -> Result<Capture, DataError> {
    let route = scene
        .map
        .plan_route(spawn.at, &[planned], route_length_m(capture))?;
    let drive = Drive {
        route: &route,
        pose: start.apply(&spawn.pose),
        speed_mps: 0.0,
        judge: None,
        sensors,
    };
    drive.run(scene, spawn.index, planned, start, capture, seed)
}

/// A route long enough that it never ends inside a capture of `capture.frames`.
pub fn route_length_m(capture: &CaptureConfig) -> f64 {
    capture.frames as f64 * 0.05 * TARGET_SPEED_MPS + 60.0
}

/// A recovery-route capture: the expert starts on `base`'s route's first lane pose offset by the
/// recovery protocol's (dy, dpsi) (positive to the right, [`contract::recovery_start`]),
/// moving at `initial_speed_mps`, and drives back to its lane; the protocol's rules in
/// `section` judge it as they would judge a policy ([`Capture::time_to_recover_s`]). The
/// offset is recorded as the start perturbation in the internal convention (lateral
/// positive left, heading counter-clockwise): lateral = -dy, dpsi = -dpsi.
pub fn roll_out_recovery(
    scene: &Arc<Scene>,
    base: &RouteCase,
    offset: RecoveryOffset,
    section: &RecoverySection,
    initial_speed_mps: f64,
    capture: &CaptureConfig,
    seed: u64,
) -> Result<Capture, DataError> {
    let lane = RoutePath::new(&scene.map, &base.route).pose_at(0.0);
    let drive = Drive {
        route: &base.route,
        pose: contract::recovery_start(&lane, offset.dy_m, offset.dpsi_deg),
        speed_mps: initial_speed_mps,
        judge: Some(Judge::recovery(section)),
        sensors: Sensors::On,
    };
    let start = StartPerturbation {
        dpsi_deg: -offset.dpsi_deg,
        lateral_m: -offset.dy_m,
        longitudinal_m: 0.0,
    };
    drive.run(
        scene,
        base.spawn.index,
        Maneuver::Straight,
        &start,
        capture,
        seed,
    )
}

/// One of the recovery grid's offsets, the protocol's convention: positive to the RIGHT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryOffset {
    /// Lateral offset, metres, positive to the right.
    pub dy_m: f64,
    /// Heading offset, degrees, positive to the right (clockwise).
    pub dpsi_deg: f64,
}

/// How a capture's episode begins and whether a recovery judge watches it.
struct Drive<'a> {
    route: &'a Route,
    pose: Pose2,
    speed_mps: f64,
    judge: Option<Judge>,
    sensors: Sensors,
}

impl Drive<'_> {
    fn run(
        mut self,
        scene: &Arc<Scene>,
        spawn_index: usize,
        planned: Maneuver,
        start: &StartPerturbation,
        capture: &CaptureConfig,
        seed: u64,
    ) -> Result<Capture, DataError> {
        let frames = capture.frames;
        let sensed = self.sensors == Sensors::On;
        let config = env_config(scene, capture, sensed);
        let episode = EpisodeStart {
            route: Arc::new(RoutePath::new(&scene.map, self.route)),
            pose: self.pose,
            speed_mps: self.speed_mps,
            seed,
        };
        let mut env = Env::new(scene.clone(), config, &episode);
        let mut expert = Expert::new(ExpertConfig::default(), &VehicleSpec::default());
        let mut c = Capture::empty(
            spawn_index,
            planned,
            start,
            env.observation().privileged.pose,
            frames,
            sensed,
        );
        let mut judged = false;
        for t in 0..frames {
            let o = env.observation();
            if sensed {
                c.rgb.extend(
                    o.rgb
                        .iter()
                        .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8),
                );
                c.lidar.extend_from_slice(&o.lidar);
            }
            c.telemetry.extend_from_slice(&o.telemetry);
            c.waypoints.extend_from_slice(&o.waypoints);
            c.route.extend_from_slice(&o.route);
            c.command.extend_from_slice(&o.command);
            c.yaw_rad.push(o.privileged.pose.heading_rad);
            let a = expert.act(&[o])?[0];
            c.actions.extend([a.throttle, a.brake, a.steer]);
            let step = env.step(&a);
            (c.end_e_y_m, c.end_e_psi_rad) = (step.route_e_y_m, step.route_e_psi_rad);
            if let Some(judge) = self.judge.as_mut().filter(|_| !judged) {
                // The first verdict counts, as in a trial; the capture drives on.
                if let Verdict::End(outcome) = judge.judge(t, &step, false) {
                    judged = true;
                    if outcome == Outcome::Recovered {
                        c.time_to_recover_s = judge.time_to_recover_s();
                    }
                }
            }
        }
        c.executed = Maneuver::executed(&c.yaw_rad);
        c.collisions = env.monitor().collisions.len() + env.monitor().vehicle_collisions.len();
        c.off_road_events = env.monitor().off_road_events;
        Ok(c)
    }
}

/// The environment a capture drives in: every input but the camera and the LiDAR
/// unless `sensed`, history 1, lighting varied, and traffic at the capture's density.
fn env_config(scene: &Scene, capture: &CaptureConfig, sensed: bool) -> EnvConfig {
    EnvConfig {
        inputs: Inputs {
            rgb: sensed,
            lidar: sensed,
            ..Inputs::ALL
        },
        history_k: 1,
        vary_lighting: true,
        lidar_noise_std_m: capture.lidar_noise_std_m,
        traffic: (capture.traffic_per_km > 0.0).then(|| TrafficConfig {
            count: (capture.traffic_per_km * scene.map.driving_length_m() / 1000.0).round()
                as usize,
            reactive: true,
            vehicle: TrafficVehicle::default(),
        }),
        ..EnvConfig::default()
    }
}

impl Capture {
    /// A capture of `frames` frames about to be recorded (room reserved for each tensor;
    /// none for the camera and LiDAR unless `sensed`).
    fn empty(
        spawn_index: usize,
        planned: Maneuver,
        start: &StartPerturbation,
        start_pose: Pose2,
        frames: usize,
        sensed: bool,
    ) -> Self {
        let frame_rgb = CAMERA_OBS_PX * CAMERA_OBS_PX * 3;
        Capture {
            spawn_index,
            planned,
            executed: None,
            start: *start,
            start_pose,
            frames,
            rgb: Vec::with_capacity(if sensed { frames * frame_rgb } else { 0 }),
            lidar: Vec::with_capacity(if sensed {
                frames * BEV_CELLS * BEV_CELLS
            } else {
                0
            }),
            telemetry: Vec::with_capacity(frames * bench_core::contract::TELEMETRY_FEATURES),
            waypoints: Vec::with_capacity(frames * WAYPOINTS * 3),
            route: Vec::with_capacity(frames * WAYPOINTS * 3),
            command: Vec::with_capacity(frames * COMMANDS),
            actions: Vec::with_capacity(frames * 3),
            yaw_rad: Vec::with_capacity(frames),
            collisions: 0,
            off_road_events: 0,
            time_to_recover_s: None,
            end_e_y_m: f64::NAN,
            end_e_psi_rad: f64::NAN,
        }
    }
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

    #[test]
    fn a_capture_without_sensors_drives_the_same_drive() {
        let scene = town_a();
        let spawn = &scene.map.spawn_points(&Default::default())[3];
        let start = StartPerturbation {
            dpsi_deg: 2.0,
            lateral_m: -0.2,
            longitudinal_m: 0.3,
        };
        // With traffic too: the other cars are placed for the sensors but move on their own.
        for traffic_per_km in [0.0, 15.0] {
            let cfg = CaptureConfig {
                traffic_per_km,
                ..frames(160)
            };
            let m = crate::collect::feasible(&scene, spawn)[0];
            let on = roll_out_with(&scene, spawn, m, &start, &cfg, 11, Sensors::On).unwrap();
            let off = roll_out_with(&scene, spawn, m, &start, &cfg, 11, Sensors::Off).unwrap();
            assert_eq!(on.rgb.len(), 160 * 96 * 96 * 3);
            assert!(off.rgb.is_empty() && off.lidar.is_empty());
            let blind = Capture {
                rgb: Vec::new(),
                lidar: Vec::new(),
                ..on.clone()
            };
            assert!(blind == off, "traffic {traffic_per_km}: the drives differ");
        }
    }

    #[test]
    fn a_recovery_capture_starts_at_its_offset_and_ends_on_the_lane() {
        let scene = town_a();
        let base = &bench_core::world::routes::recovery_set(&scene.map, 1, 120.0)[0];
        let section = RecoverySection {
            dy_m: vec![2.0],
            dpsi_deg: vec![15.0],
            window_s: 5.0,
            hold_s: 1.0,
            e_y_tol_m: 0.5,
            e_psi_tol_deg: 5.0,
        };
        let offset = RecoveryOffset {
            dy_m: 2.0,
            dpsi_deg: 15.0,
        };
        let c = roll_out_recovery(&scene, base, offset, &section, 8.05, &frames(120), 4).unwrap();
        // 2 m to the right of the lane's first pose, heading 15 deg further right.
        let lane = RoutePath::new(&scene.map, &base.route).pose_at(0.0);
        let local = lane.to_local(&c.start_pose.position_m);
        assert!(
            local.x.abs() < 1e-5 && (local.y + 2.0).abs() < 1e-5,
            "{local:?}"
        );
        let turned = bench_core::geom::wrap_angle_rad(c.start_pose.heading_rad - lane.heading_rad);
        assert!((turned + 15f64.to_radians()).abs() < 1e-6, "{turned}");
        assert_eq!(
            c.yaw_rad[0], c.start_pose.heading_rad,
            "the first frame is the start"
        );
        assert_eq!((c.start.lateral_m, c.start.dpsi_deg), (-2.0, -15.0));
        // The expert is back within the protocol's window and ends on the lane.
        let t = c.time_to_recover_s.expect("recovered");
        assert!(t > 0.0 && t <= 5.0, "{t}");
        assert!(c.end_e_y_m.abs() < 0.5 && c.end_e_psi_rad.abs() < 5f64.to_radians());
        assert_eq!(c.collisions, 0);
        // Heading away from the lane, it steers left first: negative contract steer.
        let first_second: f32 = c.actions.chunks(3).take(20).map(|a| a[2]).sum();
        assert!(first_second < -0.5, "{first_second}");
        // A start the expert cannot recover from within a window of 0.5 s is not recovered.
        let short = RecoverySection {
            window_s: 0.5,
            ..section
        };
        let c = roll_out_recovery(&scene, base, offset, &short, 8.05, &frames(40), 4).unwrap();
        assert_eq!(c.time_to_recover_s, None);
    }
}
