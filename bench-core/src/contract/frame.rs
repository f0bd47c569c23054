//! The boundary between the internal frame and the observation contract, whose ego
//! frame follows CARLA (where the paper's policy was trained): x forward, y to the
//! RIGHT, z up; steering positive = right.
//!
//! Internally everything is OpenDRIVE's right-handed frame (y to the left, headings
//! counter-clockwise, a left turn is a positive heading change). This module is the only
//! place that flips the sign; every encoder and every policy adapter goes through it.

use crate::geom::{Point2, Pose2};

/// A world point in the contract's ego frame: (x forward, y right), metres.
pub fn world_to_ego(ego: &Pose2, point: &Point2) -> [f64; 2] {
    let local = ego.to_local(point);
    [local.x, -local.y]
}

/// A contract-frame ego point (x forward, y right) back in the world frame.
#[cfg(test)]
pub fn ego_to_world(ego: &Pose2, ego_point: [f64; 2]) -> Point2 {
    ego.from_local(ego_point[0], -ego_point[1])
}

/// Contract steering (positive = right, [-1, 1]) to the internal convention
/// (positive = left, the sign of the resulting yaw rate).
pub fn steer_to_internal(steer_contract: f64) -> f64 {
    -steer_contract
}

/// Internal steering (positive = left) to the contract's (positive = right).
pub fn steer_to_contract(steer_internal: f64) -> f64 {
    -steer_internal
}

/// A lateral velocity in the ego frame, internal (positive left) to contract (positive right).
pub fn lateral_to_contract(lateral_left_mps: f64) -> f64 {
    -lateral_left_mps
}

/// CARLA's yaw in degrees (clockwise seen from above, since its y points the other way)
/// for an internal heading in radians.
pub fn heading_to_carla_yaw_deg(heading_rad: f64) -> f64 {
    -heading_rad.to_degrees()
}

/// The paper's recovery start: from a lane pose (x0, y0, psi0) in CARLA's frame,
/// (x0 - dy sin psi0, y0 + dy cos psi0, psi0 + dpsi), with dy and dpsi positive to the
/// RIGHT (CARLA's y and yaw). In the internal frame that is `dy` along the pose's
/// right-hand vector and a clockwise (negative) heading change of `dpsi`.
pub fn recovery_start(lane: &Pose2, dy_right_m: f64, dpsi_right_deg: f64) -> Pose2 {
    Pose2 {
        position_m: lane.from_local(0.0, -dy_right_m),
        heading_rad: crate::geom::wrap_angle_rad(lane.heading_rad - dpsi_right_deg.to_radians()),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn recovery_start_follows_the_seed_formula_in_carla_coordinates() {
        // A lane pose facing internal north (CARLA yaw -90 deg); 2 m to the right is east.
        let lane = Pose2::new(10.0, 5.0, FRAC_PI_2);
        let p = recovery_start(&lane, 2.0, 15.0);
        assert!((p.position_m.x - 12.0).abs() < 1e-12 && (p.position_m.y - 5.0).abs() < 1e-12);
        // The paper's formula in CARLA coordinates (y flipped, yaw clockwise).
        let (x0c, y0c, psi0c) = (10.0, -5.0, heading_to_carla_yaw_deg(FRAC_PI_2).to_radians());
        let (xc, yc) = (x0c - 2.0 * psi0c.sin(), y0c + 2.0 * psi0c.cos());
        assert!((p.position_m.x - xc).abs() < 1e-12 && (p.position_m.y + yc).abs() < 1e-12);
        let yaw = heading_to_carla_yaw_deg(p.heading_rad);
        assert!((yaw - (-90.0 + 15.0)).abs() < 1e-9, "{yaw}");
    }

    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn point_to_the_right_has_positive_y() {
        // Ego at the origin facing east; a point 3 m south is on its right.
        let ego = Pose2::new(0.0, 0.0, 0.0);
        let [x, y] = world_to_ego(&ego, &Point2::new(2.0, -3.0));
        assert!((x - 2.0).abs() < 1e-12);
        assert!((y - 3.0).abs() < 1e-12);
    }

    #[test]
    fn rotated_ego_frame() {
        // Facing north: east is to the right.
        let ego = Pose2::new(1.0, 1.0, FRAC_PI_2);
        let [x, y] = world_to_ego(&ego, &Point2::new(4.0, 6.0));
        assert!((x - 5.0).abs() < 1e-12, "forward {x}");
        assert!((y - 3.0).abs() < 1e-12, "right {y}");
        let back = ego_to_world(&ego, [x, y]);
        assert!((back - Point2::new(4.0, 6.0)).norm() < 1e-12);
    }

    #[test]
    fn steering_and_yaw_flip_sign() {
        assert_eq!(steer_to_internal(0.3), -0.3);
        assert_eq!(steer_to_contract(steer_to_internal(-0.7)), -0.7);
        assert_eq!(lateral_to_contract(1.5), -1.5);
        assert!((heading_to_carla_yaw_deg(FRAC_PI_2) + 90.0).abs() < 1e-12);
    }
}
