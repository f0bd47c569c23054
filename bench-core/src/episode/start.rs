//! The randomised start of a capture or a route episode: offsets from a start pose.

use crate::geom::Pose2;

/// The paper's randomised start (its route generator's, used by the route protocols
/// too): heading, lateral (positive to the left, internal frame) and longitudinal offsets
/// from a start pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartPerturbation {
    /// Heading offset, degrees, counter-clockwise.
    pub dpsi_deg: f64,
    /// Lateral offset, metres, positive to the left.
    pub lateral_m: f64,
    /// Longitudinal offset, metres, positive forward.
    pub longitudinal_m: f64,
}

impl StartPerturbation {
    /// The paper's half-ranges: dpsi ~ U(-3, 3) deg, lateral ~ U(-0.25, 0.25) m,
    /// longitudinal ~ U(-0.5, 0.5) m.
    pub const HALF_RANGE: Self = Self {
        dpsi_deg: 3.0,
        lateral_m: 0.25,
        longitudinal_m: 0.5,
    };

    /// No perturbation.
    pub const NONE: Self = Self {
        dpsi_deg: 0.0,
        lateral_m: 0.0,
        longitudinal_m: 0.0,
    };

    /// Draw the paper's perturbation (heading, then lateral, then longitudinal).
    pub fn draw(rng: &mut impl rand::Rng) -> Self {
        let h = Self::HALF_RANGE;
        Self {
            dpsi_deg: rng.random_range(-h.dpsi_deg..=h.dpsi_deg),
            lateral_m: rng.random_range(-h.lateral_m..=h.lateral_m),
            longitudinal_m: rng.random_range(-h.longitudinal_m..=h.longitudinal_m),
        }
    }

    /// The perturbed start pose.
    pub fn apply(&self, pose: &Pose2) -> Pose2 {
        Pose2 {
            position_m: pose.from_local(self.longitudinal_m, self.lateral_m),
            heading_rad: pose.heading_rad + self.dpsi_deg.to_radians(),
        }
    }
}
