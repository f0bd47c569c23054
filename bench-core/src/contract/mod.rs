//! The observation contract `roadtest.obs.v1`, in one place: its name, the inputs a
//! policy may take (names, shapes, dtype), the action it returns, the one conversion
//! between the internal frame and the contract's CARLA-style ego frame ([`frame`]) and
//! the encoders that produce each input ([`encode`]). `policies`, `training` and the CLI
//! read these declarations instead of repeating them; `docs/evaluation.md` describes them
//! for people.
//!
//! Every input is float32 `[B, K, ...]`: the batch, K frames of history (oldest first),
//! then the per-frame dims of [`Input::frame_dims`]. The action is float32 `[B, 3]`:
//! throttle and brake in [0, 1], steer in [-1, 1] with positive = right.

pub mod encode;
pub mod frame;

pub use frame::{
    heading_to_carla_yaw_deg, lateral_to_contract, recovery_start, steer_to_contract,
    steer_to_internal, world_to_ego,
};

/// The contract's name, as manifests, run files and model metadata write it.
pub const NAME: &str = "roadtest.obs.v1";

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
}

impl Input {
    /// Every input, in the contract's order.
    pub const ALL: [Self; 4] = [Self::Rgb, Self::Lidar, Self::Telemetry, Self::Waypoints];

    /// The input's name (its ONNX input name by default).
    pub fn name(self) -> &'static str {
        match self {
            Self::Rgb => "rgb",
            Self::Lidar => "lidar",
            Self::Telemetry => "telemetry",
            Self::Waypoints => "waypoints",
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
            Self::Waypoints => &[WAYPOINTS, 3],
        }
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
            ]
        );
        assert_eq!(Input::parse("lidar"), Some(Input::Lidar));
        assert_eq!(Input::parse("sonar"), None);
        assert_eq!(Input::Waypoints.frame_len(), 75);
    }
}
