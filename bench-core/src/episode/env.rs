//! One closed-loop environment: a physics [`World`], the paper's sensor rig, the
//! observation history and the episode [`Monitor`]. `reset` starts an episode, `step`
//! applies a contract action and advances 50 ms. An environment is deterministic: the
//! same scene, config and [`EpisodeStart`] give bit-identical observations and poses.

use std::sync::Arc;

use crate::contract;
use crate::contract::encode as obs;
use crate::contract::{
    CAMERA_OBS_PX, COMMANDS, Command, HISTORY_K, TELEMETRY_FEATURES, WAYPOINT_SPACING_M, WAYPOINTS,
};
use crate::episode::monitor::{Monitor, MonitorStep};
use crate::episode::policy::{Action, FrameIds, Inputs, Observation, Privileged, TrafficAhead};
use crate::episode::route_context::{ContextFrame, RouteContext, RouteContextPerturb};
use crate::geom::{Point2, Pose2, Vector3};
use crate::world::map::LaneTracker;
use crate::world::map::RoutePath;
use crate::world::scene::PropBox;
use crate::world::scene::Scene;
use crate::world::sensors::{CAMERA_MOUNT_M, Camera, LIDAR_MOUNT_M, Lidar, Lighting, Needed};
use crate::world::sim::{CarBody, CarPlacement, Control, VehicleSpec, VehicleState, World};
use crate::world::traffic::{self, EgoView, Traffic, TrafficConfig};

pub use super::start::StartPerturbation;

/// A car standing still, or a reserved junction's stop line, closer than this ahead of the
/// ego (from its front bumper) holds it up.
pub const HELD_UP_GAP_M: f64 = 10.0;

/// How an environment senses.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvConfig {
    /// Inputs to compute (the union of what the policy and any recorder need).
    pub inputs: Inputs,
    /// Frames of history.
    pub history_k: usize,
    /// Vary lighting with the episode seed (otherwise [`Lighting::default`]).
    pub vary_lighting: bool,
    /// LiDAR range noise, metres (standard deviation; 0 = exact).
    pub lidar_noise_std_m: f64,
    /// Draw the debug waypoints into the RGB image (the paper's privileged-RGB condition).
    pub debug_waypoints: bool,
    /// The episode's route is the policy's to follow: `route` and `command` walk from the
    /// route's own lane while the car is within [`ROUTE_ATTACH_M`] of it. Off (a free
    /// drive), they walk from the tracked lane, as `waypoints` do.
    pub route_known: bool,
    /// The ego vehicle.
    pub vehicle: VehicleSpec,
    /// Other vehicles on the roads (None: the ego drives alone, as in the seed).
    pub traffic: Option<TrafficConfig>,
    /// Noise, lag or withholding of the route context (a study's input ablations).
    pub route_context: RouteContextPerturb,
    /// Draw every pixel of the 224 px picture, for [`Env::rgb_224`]. Otherwise only the
    /// pixels the resize to 96 px reads are drawn (54 % of them); the observation is the
    /// same to the bit either way.
    pub full_camera_image: bool,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            inputs: Inputs::ALL,
            history_k: HISTORY_K,
            vary_lighting: false,
            lidar_noise_std_m: 0.0,
            debug_waypoints: false,
            route_known: true,
            vehicle: VehicleSpec::default(),
            traffic: None,
            route_context: RouteContextPerturb::default(),
            full_camera_image: false,
        }
    }
}

/// Within this distance of its route (about a lane width), a car's `route` walk starts on
/// the route's own lane rather than the tracked one. At a junction's entrance the lanes
/// of every branch overlap, and the tracker may hold a branch the route does not take.
pub const ROUTE_ATTACH_M: f64 = 4.0;

/// Where and how an episode starts.
#[derive(Debug, Clone)]
pub struct EpisodeStart {
    /// The route the episode is measured against.
    pub route: Arc<RoutePath>,
    /// The start pose.
    pub pose: Pose2,
    /// The start speed, m/s, along the heading.
    pub speed_mps: f64,
    /// Seeds everything random in the episode (sensor noise, lighting).
    pub seed: u64,
}

/// One frame of every computed input.
#[derive(Debug, Clone, Default)]
struct Frame {
    rgb: Vec<f32>,
    lidar: Vec<f32>,
    telemetry: [f32; TELEMETRY_FEATURES],
    waypoints: Vec<[f32; 3]>,
    route: Vec<[f32; 3]>,
    command: Option<[f32; COMMANDS]>,
}

/// One closed-loop environment.
pub struct Env {
    scene: Arc<Scene>,
    config: EnvConfig,
    world: World,
    camera: Camera,
    lidar: Lidar,
    lighting: Lighting,
    tracker: Option<LaneTracker>,
    monitor: Monitor,
    observation: Observation,
    /// World points of the last waypoint walk (for debug dots and pictures).
    waypoints_world: Vec<Point2>,
    /// World points of the last route walk, and the command it gave.
    route_world: Vec<Point2>,
    command: Command,
    /// The next capture starts a new history (an episode or an intervention began).
    fresh_history: bool,
    /// The other vehicles, and their boxes for the sensors.
    traffic: Option<Traffic>,
    car_boxes: Vec<PropBox>,
    /// The route context's perturbation (noise stream, lag queue).
    route_context: RouteContext,
}

impl Env {
    /// An environment with an episode already started at `start`.
    pub fn new(scene: Arc<Scene>, config: EnvConfig, start: &EpisodeStart) -> Self {
        let world = World::new(scene.clone(), &config.vehicle, &start.pose, start.speed_mps);
        let monitor = Monitor::new(start.route.clone(), &scene.map, &start.pose);
        let observation = Observation::empty(
            config.history_k,
            privileged(&world.state(), &start.route, monitor.route_s_m()),
        );
        let route_context = RouteContext::new(config.route_context.clone(), 0);
        let mut camera = Camera::default();
        if !config.full_camera_image {
            let read = obs::resize_support(camera.px, CAMERA_OBS_PX);
            camera.draw_only(Needed {
                rows: read.clone(),
                cols: read,
            });
        }
        let mut env = Self {
            lidar: Lidar::new(config.lidar_noise_std_m, 0),
            scene,
            config,
            world,
            camera,
            lighting: Lighting::default(),
            tracker: None,
            monitor,
            observation,
            waypoints_world: Vec::new(),
            route_world: Vec::new(),
            command: Command::FollowLane,
            fresh_history: true,
            traffic: None,
            car_boxes: Vec::new(),
            route_context,
        };
        env.begin(start);
        env
    }

    /// Start a new episode: a fresh world, monitor, history and noise streams.
    pub fn reset(&mut self, start: &EpisodeStart) {
        self.world = World::new(
            self.scene.clone(),
            &self.config.vehicle,
            &start.pose,
            start.speed_mps,
        );
        self.monitor = Monitor::new(start.route.clone(), &self.scene.map, &start.pose);
        self.begin(start);
    }

    /// Everything of a reset but the world and monitor, which the caller has just built.
    fn begin(&mut self, start: &EpisodeStart) {
        self.traffic = self.config.traffic.clone().map(|cfg| {
            let seed = crate::seed::stream(start.seed, 3);
            Traffic::new(self.scene.clone(), cfg, seed, &start.pose.position_m)
        });
        self.place_cars();
        self.lidar.reseed(crate::seed::stream(start.seed, 1));
        self.route_context
            .reseed(crate::seed::stream(start.seed, 4));
        self.lighting = if self.config.vary_lighting {
            Lighting::from_seed(crate::seed::stream(start.seed, 2))
        } else {
            Lighting::default()
        };
        self.tracker = LaneTracker::acquire(&self.scene.map, &start.pose);
        self.restart_history();
        self.capture();
    }

    /// A safety driver's intervention: the car is put back on its route where it had
    /// progressed to, at rest, facing along the route.
    pub fn intervene_on_route(&mut self) {
        let back = self.monitor.path().pose_at(self.monitor.progress_m);
        self.intervene(&back, 0.0);
    }

    /// A free drive's intervention: the car is put back at rest on the lane it was
    /// tracked on (the nearest lane facing its way, if it had lost every lane), facing
    /// along it; the episode route is not consulted.
    pub fn intervene_on_lane(&mut self) {
        let state = self.world.state();
        let map = &self.scene.map;
        // The tracker only follows the car when a policy reads lane inputs: catch it up.
        let tracked = self.tracker.as_mut().map(|t| {
            t.update(map, &state.pose);
            t.at
        });
        let at = tracked.or_else(|| map.nearest_waypoint(&state.pose, 50.0));
        match at {
            Some(at) => {
                let pose = map.pose_at(at);
                self.intervene(&pose, 0.0);
            }
            None => self.intervene_on_route(),
        }
    }

    /// A safety driver's intervention: the car is put back at `pose` (at `speed_mps`),
    /// contacts are forgotten and the history restarts as after a reset.
    pub fn intervene(&mut self, pose: &Pose2, speed_mps: f64) {
        self.world.teleport(pose, speed_mps);
        self.monitor.reset_to(&self.scene.map, pose);
        self.tracker = LaneTracker::acquire(&self.scene.map, pose);
        self.restart_history();
        self.capture();
    }

    /// What the policy sees now.
    pub fn observation(&self) -> &Observation {
        &self.observation
    }

    /// The vehicle's true state.
    pub fn state(&self) -> VehicleState {
        self.world.state()
    }

    /// The episode's measurements so far.
    pub fn monitor(&self) -> &Monitor {
        &self.monitor
    }

    /// The town.
    pub fn scene(&self) -> &Arc<Scene> {
        &self.scene
    }

    /// The current 224x224 camera image (before the resize), if the camera is on. Only
    /// the pixels the resize reads are current unless the config asked for
    /// [`EnvConfig::full_camera_image`].
    pub fn rgb_224(&self) -> &[f32] {
        if self.config.inputs.rgb {
            self.camera.image()
        } else {
            &[]
        }
    }

    /// What a video of the episode shows from the car now: the whole 224 px camera image
    /// from the policy's camera mount (the policy's 96 px frame is a resize of these very
    /// pixels) and the LiDAR's bird's-eye view: the policy's own where it reads the LiDAR,
    /// else a noiseless scan. Drawn with the caller's `camera` and `lidar`, so the
    /// episode's own sensors (their pixel masks, their noise streams) are not touched and
    /// the episode drives on exactly as it would unfilmed.
    pub fn film(&self, camera: &mut Camera, lidar: &mut Lidar) -> (Vec<f32>, Vec<f32>) {
        let state = self.world.state();
        let cam = state.frame.mounted(&Vector3::from(CAMERA_MOUNT_M));
        let dots = (self.config.debug_waypoints && self.config.inputs.rgb)
            .then_some(&self.waypoints_world[..]);
        let rgb = camera
            .render_with(&self.scene, &self.car_boxes, &cam, &self.lighting, dots)
            .to_vec();
        let bev = if self.config.inputs.lidar {
            self.observation
                .newest(crate::contract::Input::Lidar)
                .to_vec()
        } else {
            let sensor = state.frame.mounted(&Vector3::from(LIDAR_MOUNT_M));
            obs::lidar_bev(lidar.scan_with(&self.scene, &self.car_boxes, &sensor))
        };
        (rgb, bev)
    }

    /// World positions of the current frame's 25 lane waypoints.
    pub fn waypoints_world(&self) -> &[Point2] {
        &self.waypoints_world
    }

    /// World positions of the current frame's 25 route waypoints (empty unless `route` or
    /// `command` is computed).
    pub fn route_world(&self) -> &[Point2] {
        &self.route_world
    }

    /// The current frame's command (follow-lane unless `route` or `command` is computed).
    pub fn command(&self) -> Command {
        self.command
    }

    /// The other vehicles, if the episode has traffic.
    pub fn traffic(&self) -> Option<&Traffic> {
        self.traffic.as_ref()
    }

    /// What the traffic sees of the ego now.
    pub fn ego_view(&self) -> EgoView {
        let state = self.world.state();
        let v = &self.config.vehicle;
        EgoView {
            pose: state.pose,
            speed_mps: state.speed_mps,
            half_length_m: 0.5 * v.length_m,
            half_width_m: 0.5 * v.width_m,
            route_ahead: self
                .monitor
                .path()
                .lanes_ahead(self.monitor.route_s_m(), traffic::LOOKAHEAD_M),
        }
    }

    /// The traffic ahead on the route, for a privileged driver.
    fn traffic_ahead(&self) -> TrafficAhead {
        let Some(t) = &self.traffic else {
            return TrafficAhead::default();
        };
        let ego = self.ego_view();
        TrafficAhead {
            leader: t
                .car_ahead(&ego.route_ahead, ego.half_length_m, None)
                .map(|l| (l.gap_m, l.speed_mps)),
            yield_at_m: t.yield_point(&ego.route_ahead, ego.half_length_m),
        }
    }

    /// Give the physics the cars' next poses and the sensors their boxes.
    fn place_cars(&mut self) {
        let Some(t) = &self.traffic else {
            self.car_boxes.clear();
            return;
        };
        let v = &t.config().vehicle;
        let body = CarBody {
            half_length_m: 0.5 * v.length_m,
            half_width_m: 0.5 * v.width_m,
            bottom_m: traffic::BODY_BOTTOM_M,
            top_m: traffic::BODY_BOTTOM_M + v.height_m,
        };
        let at: Vec<CarPlacement> = t
            .cars()
            .iter()
            .map(|c| CarPlacement {
                pose: c.pose,
                speed_mps: c.speed_mps,
            })
            .collect();
        self.world.move_cars(&body, &at);
        self.car_boxes = t.boxes();
    }

    /// Apply a contract action (clipped; steer positive = right) for one 50 ms step.
    pub fn step(&mut self, action: &Action) -> MonitorStep {
        let a = action.clipped();
        let control = Control {
            throttle: a.throttle as f64,
            brake: a.brake as f64,
            steer_left: contract::steer_to_internal(a.steer as f64),
        };
        if self.traffic.is_some() {
            let ego = self.ego_view();
            if let Some(t) = self.traffic.as_mut() {
                t.step(Some(&ego));
            }
            self.place_cars();
        }
        let events = self.world.step(&control);
        let state = self.world.state();
        let mut report = self.monitor.observe(&self.scene.map, &state, &events);
        self.capture();
        // The capture has just measured the traffic ahead of this very state.
        report.held_up_by_traffic = held_up_by_traffic(&self.observation.privileged.traffic);
        report
    }

    /// Forget the observation's frames: the next capture starts a new history.
    fn restart_history(&mut self) {
        self.fresh_history = true;
        self.route_context.restart();
        let o = &mut self.observation;
        for ring in [
            &mut o.rgb,
            &mut o.lidar,
            &mut o.telemetry,
            &mut o.waypoints,
            &mut o.route,
            &mut o.command,
        ] {
            ring.reset();
        }
    }

    /// Sense the current state and push it into the observation's history.
    fn capture(&mut self) {
        let state = self.world.state();
        self.locate(&state);
        let mut frame = self.sense(&state);
        let context = self.context_frame(&state);
        (frame.waypoints, frame.route, frame.command) =
            (context.waypoints, context.route, context.command);
        self.push(frame, &state);
    }

    /// The world-frame waypoints (lane ahead) and route points, and the route command,
    /// of `state`: what the context inputs and the debug dots encode.
    fn locate(&mut self, state: &VehicleState) {
        let map = &self.scene.map;
        let inputs = self.config.inputs;
        let need_waypoints = inputs.waypoints || (inputs.rgb && self.config.debug_waypoints);
        let need_route = inputs.route || inputs.command;
        self.waypoints_world.clear();
        self.route_world.clear();
        self.command = Command::FollowLane;
        let at = if need_waypoints || need_route {
            if self.tracker.is_none() {
                self.tracker = LaneTracker::acquire(map, &state.pose);
            }
            self.tracker.as_mut().map(|t| {
                t.update(map, &state.pose);
                t.at
            })
        } else {
            None
        };
        // Far from every lane the waypoints collapse onto the ego (d -> 0).
        let here = std::iter::repeat_n(state.pose.position_m, WAYPOINTS);
        if need_waypoints {
            match at {
                Some(at) => self.waypoints_world.extend(
                    map.walk(at, WAYPOINTS, WAYPOINT_SPACING_M)
                        .iter()
                        .map(|lp| map.pose_at(*lp).position_m),
                ),
                None => self.waypoints_world.extend(here.clone()),
            }
        }
        if need_route {
            // The monitor has just projected this very state onto the route.
            let path = self.monitor.path();
            let s_m = self.monitor.route_s_m();
            let on_route =
                self.config.route_known && self.monitor.route_e_y_m().abs() <= ROUTE_ATTACH_M;
            let start = if on_route {
                Some(path.lane_point_at(s_m))
            } else {
                at
            };
            match start {
                Some(at) => {
                    let walk = map.route_walk(path, s_m, at, WAYPOINTS, WAYPOINT_SPACING_M);
                    self.route_world
                        .extend(walk.points.iter().map(|lp| map.pose_at(*lp).position_m));
                    self.command = obs::command(&walk);
                }
                None => self.route_world.extend(here),
            }
        }
    }

    /// The sensor inputs of `state`: camera, LiDAR and telemetry (the context inputs are
    /// [`Self::context_frame`]'s).
    fn sense(&mut self, state: &VehicleState) -> Frame {
        let inputs = self.config.inputs;
        let mut frame = Frame::default();
        if inputs.rgb {
            let cam = state.frame.mounted(&Vector3::from(CAMERA_MOUNT_M));
            let dots = self
                .config
                .debug_waypoints
                .then_some(&self.waypoints_world[..]);
            let px = self.camera.px;
            let img =
                self.camera
                    .render_with(&self.scene, &self.car_boxes, &cam, &self.lighting, dots);
            frame.rgb = obs::resize_bilinear(img, px, CAMERA_OBS_PX);
        }
        if inputs.lidar {
            let sensor = state.frame.mounted(&Vector3::from(LIDAR_MOUNT_M));
            let points = self.lidar.scan_with(&self.scene, &self.car_boxes, &sensor);
            frame.lidar = obs::lidar_bev(points);
        }
        if inputs.telemetry {
            frame.telemetry = obs::telemetry(
                &state.velocity_mps,
                &state.acceleration_mps2,
                state.pose.heading_rad,
            );
        }
        frame
    }

    /// The context inputs of `state` as the route context delivers them (noisy, maybe
    /// late or dropped).
    fn context_frame(&mut self, state: &VehicleState) -> ContextFrame {
        let inputs = self.config.inputs;
        let mut context = ContextFrame::default();
        if inputs.waypoints {
            let points = self.route_context.noisy(&self.waypoints_world);
            context.waypoints = obs::encode_waypoints(&state.pose, &points);
        }
        if inputs.route {
            let points = self.route_context.noisy(&self.route_world);
            context.route = obs::encode_waypoints(&state.pose, &points);
        }
        if inputs.command {
            context.command = Some(self.command.one_hot());
        }
        self.route_context.deliver(context)
    }

    /// Push `frame` into the observation's history; the privileged state is `state`'s.
    fn push(&mut self, frame: Frame, state: &VehicleState) {
        let inputs = self.config.inputs;
        let traffic_ahead = self.traffic_ahead();
        let o = &mut self.observation;
        o.frames = if std::mem::take(&mut self.fresh_history) {
            FrameIds::start()
        } else {
            o.frames.next()
        };
        if inputs.rgb {
            o.rgb.push(&frame.rgb);
        }
        if inputs.lidar {
            o.lidar.push(&frame.lidar);
        }
        if inputs.telemetry {
            o.telemetry.push(&frame.telemetry);
        }
        if inputs.waypoints {
            o.waypoints.push(frame.waypoints.as_flattened());
        }
        if inputs.route {
            o.route.push(frame.route.as_flattened());
        }
        if let Some(command) = &frame.command {
            o.command.push(command);
        }
        o.privileged = privileged(state, self.monitor.path(), self.monitor.route_s_m());
        o.privileged.traffic = traffic_ahead;
    }
}

/// Whether traffic holds the ego up: a car standing still just ahead on its route, or
/// a junction that cars have reserved just ahead. Waiting there is not being stuck.
fn held_up_by_traffic(ahead: &TrafficAhead) -> bool {
    let queued = ahead.leader.is_some_and(|(gap_m, speed_mps)| {
        gap_m < HELD_UP_GAP_M && speed_mps < super::monitor::STUCK_MPS
    });
    let yielding = ahead.yield_at_m.is_some_and(|d| d < HELD_UP_GAP_M);
    queued || yielding
}

fn privileged(state: &VehicleState, route: &Arc<RoutePath>, route_s_m: f64) -> Privileged {
    Privileged {
        pose: state.pose,
        velocity_mps: state.velocity_mps,
        speed_mps: state.speed_mps,
        yaw_rate_rad_s: state.yaw_rate_rad_s,
        route: route.clone(),
        route_s_m,
        traffic: TrafficAhead::default(),
    }
}
