//! The interface between the suite and a driving policy: observations in the contract
//! ([`crate::contract`]), actions in the contract's convention, and the batched
//! [`Policy`] trait that the expert, ONNX models and baselines implement.

use std::sync::Arc;

use crate::contract::Input;
use crate::contract::encode::FrameRing;
use crate::geom::{Pose2, Vector2};
use crate::world::map::RoutePath;

/// A policy's command in the contract's convention: throttle and brake in [0, 1], steer
/// in [-1, 1] with positive = RIGHT. The suite clips before actuating.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Action {
    /// Throttle in [0, 1].
    pub throttle: f32,
    /// Brake in [0, 1].
    pub brake: f32,
    /// Steering in [-1, 1], positive to the right.
    pub steer: f32,
}

impl Action {
    /// Whether every component is a finite number (a policy returning NaN or inf fails
    /// its episode rather than being silently clipped).
    pub fn is_finite(&self) -> bool {
        self.throttle.is_finite() && self.brake.is_finite() && self.steer.is_finite()
    }

    /// Clipped to the contract's ranges.
    pub fn clipped(&self) -> Self {
        Self {
            throttle: self.throttle.clamp(0.0, 1.0),
            brake: self.brake.clamp(0.0, 1.0),
            steer: self.steer.clamp(-1.0, 1.0),
        }
    }
}

/// Which of the contract's inputs a policy reads; the environment skips rendering what
/// nobody needs (the expert needs none of them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Inputs {
    /// The camera image.
    pub rgb: bool,
    /// The LiDAR BEV.
    pub lidar: bool,
    /// The telemetry features.
    pub telemetry: bool,
    /// The lane waypoints.
    pub waypoints: bool,
    /// The waypoints along the planned route (v2).
    pub route: bool,
    /// The route's high-level command (v2).
    pub command: bool,
}

impl Inputs {
    /// Every input.
    pub const ALL: Self = Self {
        rgb: true,
        lidar: true,
        telemetry: true,
        waypoints: true,
        route: true,
        command: true,
    };
    /// No input (the expert).
    pub const NONE: Self = Self {
        rgb: false,
        lidar: false,
        telemetry: false,
        waypoints: false,
        route: false,
        command: false,
    };

    /// Exactly the inputs listed.
    pub fn of(inputs: &[Input]) -> Self {
        let has = |i: Input| inputs.contains(&i);
        Self {
            rgb: has(Input::Rgb),
            lidar: has(Input::Lidar),
            telemetry: has(Input::Telemetry),
            waypoints: has(Input::Waypoints),
            route: has(Input::Route),
            command: has(Input::Command),
        }
    }

    /// Whether the policy is told where its route goes (`route` or `command`).
    pub fn knows_route(&self) -> bool {
        self.route || self.command
    }
}

/// What only a privileged driver may read: the true state and the planned route.
#[derive(Debug, Clone)]
pub struct Privileged {
    /// True pose.
    pub pose: Pose2,
    /// True velocity, m/s.
    pub velocity_mps: Vector2,
    /// True speed, m/s.
    pub speed_mps: f64,
    /// True yaw rate, rad/s.
    pub yaw_rate_rad_s: f64,
    /// The planned route.
    pub route: Arc<RoutePath>,
    /// Arc length along `route` of the vehicle's projection.
    pub route_s_m: f64,
    /// Other vehicles ahead on the route (nothing without traffic).
    pub traffic: TrafficAhead,
}

/// What a privileged driver knows of the traffic ahead on its route.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrafficAhead {
    /// The nearest car on the route ahead: bumper-to-bumper gap, m, and its speed, m/s.
    pub leader: Option<(f64, f64)>,
    /// Distance from the front bumper to where the car must wait for a junction that
    /// other cars have reserved, m.
    pub yield_at_m: Option<f64>,
}

/// One environment's observation: K frames of each input, oldest first, flattened
/// channels-last exactly as the contract's tensors without the batch axis (read them with
/// [`Observation::input`]). Inputs the environment was not asked for are empty.
#[derive(Debug, Clone)]
pub struct Observation {
    /// Frames of history.
    pub k: usize,
    /// `[K, 96, 96, 3]` in [0, 1].
    pub rgb: FrameRing,
    /// `[K, 64, 64, 1]`.
    pub lidar: FrameRing,
    /// `[K, 5]`.
    pub telemetry: FrameRing,
    /// `[K, 25, 3]`.
    pub waypoints: FrameRing,
    /// `[K, 25, 3]`, along the planned route.
    pub route: FrameRing,
    /// `[K, 4]`, one-hot.
    pub command: FrameRing,
    /// What only a privileged driver may read.
    pub privileged: Privileged,
    /// Which frames the history holds, so a policy can keep per-frame work (a frame
    /// encoder's output) from one step to the next instead of redoing it.
    pub frames: FrameIds,
}

/// Names the frames of one observation's history: `history` is unique in the process for
/// every history (re)start (an episode, an intervention), `newest` counts the frames
/// captured since it (0: the history is the first frame repeated K times). Consecutive
/// observations of one environment have the same `history` and `newest` one apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameIds {
    /// The history's id (0: unnamed, never matches a kept state).
    pub history: u64,
    /// The newest frame's index since the history started.
    pub newest: u64,
}

impl FrameIds {
    /// A fresh id for a history that starts now.
    pub fn start() -> Self {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        Self {
            history: NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
            newest: 0,
        }
    }

    /// The ids after one more frame.
    pub fn next(self) -> Self {
        Self {
            newest: self.newest + 1,
            ..self
        }
    }
}

impl Observation {
    /// An observation without frames, for `k` frames of history.
    pub fn empty(k: usize, privileged: Privileged) -> Self {
        Self {
            k,
            rgb: FrameRing::new(k),
            lidar: FrameRing::new(k),
            telemetry: FrameRing::new(k),
            waypoints: FrameRing::new(k),
            route: FrameRing::new(k),
            command: FrameRing::new(k),
            privileged,
            frames: FrameIds::default(),
        }
    }

    /// The history of `input`.
    pub fn ring(&self, input: Input) -> &FrameRing {
        match input {
            Input::Rgb => &self.rgb,
            Input::Lidar => &self.lidar,
            Input::Telemetry => &self.telemetry,
            Input::Waypoints => &self.waypoints,
            Input::Route => &self.route,
            Input::Command => &self.command,
        }
    }

    /// All K frames of `input`, oldest first (empty if the input was not computed).
    pub fn input(&self, input: Input) -> &[f32] {
        self.ring(input).window()
    }

    /// The newest frame of `input` (empty if the input was not computed).
    pub fn newest(&self, input: Input) -> &[f32] {
        let all = self.input(input);
        let n = input.frame_len();
        if all.len() < n {
            &[]
        } else {
            &all[all.len() - n..]
        }
    }
}

/// Why a policy could not produce actions.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyError {
    /// The output is not `[batch, 3]`.
    #[error("the policy's output has shape {actual:?}; expected {expected:?}")]
    Shape {
        /// The contract's shape.
        expected: Vec<usize>,
        /// What the model returned.
        actual: Vec<usize>,
    },
    /// NaN or infinity in an action.
    #[error("the policy returned a non-finite action {0:?}")]
    NonFinite([f32; 3]),
    /// An input the policy reads was not computed.
    #[error("the policy needs input {0}, which this observation lacks")]
    MissingInput(&'static str),
    /// The engine or the policy's code failed.
    #[error("the policy failed: {0}")]
    Failed(String),
}

/// Stops a policy call in flight, from another thread (an engine's terminate flag).
pub type Interrupt = std::sync::Arc<dyn Fn() + Send + Sync>;

/// A driving policy, batched over environments. Slot `i` of a batch is always the same
/// environment within an episode; `reset(slot)` says a new episode starts there.
pub trait Policy: Send {
    /// A short name for reports.
    fn name(&self) -> String;
    /// The contract inputs this policy reads.
    fn inputs(&self) -> Inputs;
    /// Whether the policy is told where its route goes: by the `route` or `command`
    /// input, or (the expert) by privileged access.
    fn knows_route(&self) -> bool {
        self.inputs().knows_route()
    }
    /// Frames of history the policy expects.
    fn history_k(&self) -> usize {
        crate::contract::HISTORY_K
    }
    /// An episode with this seed starts (a hash of what identifies it, never of where it
    /// runs): what a policy that draws random numbers seeds them from, so its episodes
    /// come out the same whatever the jobs and shards. Called before its `reset`.
    fn start_episode(&mut self, _episode_seed: u64) {}
    /// Forget any state kept for `slot` (a new episode starts there).
    fn reset(&mut self, slot: usize);
    /// One action per observation, in order.
    fn act(&mut self, batch: &[&Observation]) -> Result<Vec<Action>, PolicyError>;
    /// How to stop a call of this policy that has run past its limit, where the engine
    /// can (ONNX Runtime's terminate flag); None: the call runs on, abandoned.
    fn interrupter(&self) -> Option<Interrupt> {
        None
    }
}
