//! The observation contract `roadtest.obs.v2`, in one place: its name, the inputs a
//! policy may take (names, shapes, dtype), the action it returns, the one conversion
//! between the internal frame and the contract's CARLA-style ego frame ([`frame`]) and
//! the encoders that produce each input ([`encode`]). `policies`, `training` and the CLI
//! read these declarations instead of repeating them; `docs/evaluation.md` describes them
//! for people.
//!
//! v2 is v1 plus two optional inputs that tell a policy its route: `route` (the waypoint
//! encoding walked along the episode's planned route) and `command` (a one-hot high-level
//! command for the route's next fork). A v1 model is a valid v2 model: the ONNX input
//! names decide what a policy receives.
//!
//! Every input is float32 `[B, K, ...]`: the batch, K frames of history (oldest first),
//! then the per-frame dims of [`Input::frame_dims`]. The action is float32 `[B, 3]`:
//! throttle and brake in [0, 1], steer in [-1, 1] with positive = right.

pub mod command;
pub mod encode;
pub mod frame;

pub use command::Command;

pub use frame::{
    heading_to_carla_yaw_deg, lateral_to_contract, recovery_start, steer_to_contract,
    steer_to_internal, world_to_ego,
};

/// The contract's name, as manifests, run files and model metadata write it.
pub const NAME: &str = "roadtest.obs.v2";
/// The first contract (no `route`, no `command`); its policies run unchanged under v2.
pub const NAME_V1: &str = "roadtest.obs.v1";

/// Frames of history a policy sees by default (0.25 s at 20 Hz).
pub const HISTORY_K: usize = 5;
/// Telemetry features per frame.
pub const TELEMETRY_FEATURES: usize = 5;
/// Lane waypoints per frame, and their spacing along the lane.
pub const WAYPOINTS: usize = 25;
/// Spacing of the lane waypoints, metres.
pub const WAYPOINT_SPACING_M: f64 = 2.0;
/// LiDAR bird's-eye-view histogram size (cells per side).
pub const BEV_CELLS: usize = 64;
/// The BEV's forward extent, metres (sensor frame, x forward).
pub const BEV_X_MAX_M: f64 = 30.0;
/// The BEV's half-width, metres (sensor frame, y right).
pub const BEV_Y_HALF_M: f64 = 10.0;
/// The camera renders at this size (pixels per side) ...
pub const CAMERA_RENDER_PX: usize = 224;
/// ... and is resized to this for the policy.
pub const CAMERA_OBS_PX: usize = 96;
/// The output's name and its per-sample width (throttle, brake, steer).
pub const ACTION: &str = "action";
/// Values of the action output per sample.
pub const ACTION_WIDTH: usize = 3;
/// Values of the one-hot command per frame.
pub const COMMANDS: usize = 4;
/// How far ahead along the route a fork sets the command, metres: about 3.5 s at the
/// expert's 8 m/s, so the command changes before the expert starts to slow for the turn
/// (the seed's 16 m maneuver look-ahead measures the turn itself, not when to announce it).
pub const COMMAND_LOOKAHEAD_M: f64 = 30.0;
/// The element type of every input and of the output, as ONNX names it.
pub const DTYPE: &str = "float32";

/// One of the contract's inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Input {
    /// The camera image, RGB in [0, 1], channels last.
    Rgb,
    /// The LiDAR bird's-eye-view histogram.
    Lidar,
    /// The paper's five telemetry features.
    Telemetry,
    /// The first-successor lane waypoints, (x/d, y/d, min(d, 50)/50) each.
    Waypoints,
    /// The same encoding walked along the episode's planned route (v2).
    Route,
    /// The one-hot high-level command for the route's next fork (v2).
    Command,
}

impl Input {
    /// Every input, in the contract's order.
    pub const ALL: [Self; 6] = [
        Self::Rgb,
        Self::Lidar,
        Self::Telemetry,
        Self::Waypoints,
        Self::Route,
        Self::Command,
    ];

    /// The input's name (its ONNX input name by default).
    pub fn name(self) -> &'static str {
        match self {
            Self::Rgb => "rgb",
            Self::Lidar => "lidar",
            Self::Telemetry => "telemetry",
            Self::Waypoints => "waypoints",
            Self::Route => "route",
            Self::Command => "command",
        }
    }

    /// The input called `name`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|i| i.name() == name)
    }

    /// The dims of one frame (without batch and history).
    pub fn frame_dims(self) -> &'static [usize] {
        match self {
            Self::Rgb => &[CAMERA_OBS_PX, CAMERA_OBS_PX, 3],
            Self::Lidar => &[BEV_CELLS, BEV_CELLS, 1],
            Self::Telemetry => &[TELEMETRY_FEATURES],
            Self::Waypoints | Self::Route => &[WAYPOINTS, 3],
            Self::Command => &[COMMANDS],
        }
    }

    /// Whether the input tells a policy where its route goes (a policy with neither
    /// cannot know which branch a route protocol expects).
    pub fn knows_route(self) -> bool {
        matches!(self, Self::Route | Self::Command)
    }

    /// The first contract version that has this input.
    pub fn since(self) -> &'static str {
        if self.knows_route() { NAME } else { NAME_V1 }
    }

    /// Values in one frame.
    pub fn frame_len(self) -> usize {
        self.frame_dims().iter().product()
    }

    /// The shape without batch: `[k, frame dims...]`.
    pub fn dims(self, k: usize) -> Vec<usize> {
        let mut d = vec![k];
        d.extend_from_slice(self.frame_dims());
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_declare_their_names_and_shapes() {
        let shapes: Vec<(&str, Vec<usize>)> =
            Input::ALL.iter().map(|i| (i.name(), i.dims(5))).collect();
        assert_eq!(
            shapes,
            vec![
                ("rgb", vec![5, 96, 96, 3]),
                ("lidar", vec![5, 64, 64, 1]),
                ("telemetry", vec![5, 5]),
                ("waypoints", vec![5, 25, 3]),
                ("route", vec![5, 25, 3]),
                ("command", vec![5, 4]),
            ]
        );
        assert_eq!(Input::parse("lidar"), Some(Input::Lidar));
        assert_eq!(Input::parse("sonar"), None);
        assert_eq!(Input::Waypoints.frame_len(), 75);
    }
}
