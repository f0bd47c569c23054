//! Planar geometry in the internal frame: OpenDRIVE's right-handed world frame, x east,
//! y north, z up, metres; headings counter-clockwise from +x in radians. Everything in
//! bench-core works in this frame; [`crate::contract`] is the one place that converts to
//! the CARLA-style ego frame of the observation contract.

/// A point in the internal frame (x east, y north), metres.
pub type Point2 = nalgebra::Point2<f64>;
/// A vector in the internal frame.
pub type Vector2 = nalgebra::Vector2<f64>;

/// A position and a heading on the ground plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose2 {
    /// Position, metres.
    pub position_m: Point2,
    /// Counter-clockwise from +x (east).
    pub heading_rad: f64,
}

impl Pose2 {
    /// A pose at (`x_m`, `y_m`) with `heading_rad`.
    pub fn new(x_m: f64, y_m: f64, heading_rad: f64) -> Self {
        Self {
            position_m: Point2::new(x_m, y_m),
            heading_rad,
        }
    }

    /// Unit vector along the heading.
    pub fn forward(&self) -> Vector2 {
        Vector2::new(self.heading_rad.cos(), self.heading_rad.sin())
    }

    /// Unit vector 90 degrees to the left of the heading.
    pub fn left(&self) -> Vector2 {
        Vector2::new(-self.heading_rad.sin(), self.heading_rad.cos())
    }

    /// `point` in this pose's frame: (forward, left) in metres.
    pub fn to_local(&self, point: &Point2) -> Vector2 {
        let d = point - self.position_m;
        Vector2::new(d.dot(&self.forward()), d.dot(&self.left()))
    }

    /// The world point at (forward, left) metres in this pose's frame.
    pub fn from_local(&self, forward_m: f64, left_m: f64) -> Point2 {
        self.position_m + self.forward() * forward_m + self.left() * left_m
    }
}

/// Wrap an angle into (-pi, pi].
pub fn wrap_angle_rad(angle_rad: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut a = angle_rad.rem_euclid(TAU);
    if a > PI {
        a -= TAU;
    }
    a
}

/// Heading of a planar vector, counter-clockwise from +x.
pub fn heading_of(v: &Vector2) -> f64 {
    v.y.atan2(v.x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_keeps_range() {
        assert!((wrap_angle_rad(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle_rad(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle_rad(0.5) - 0.5).abs() < 1e-12);
        assert!((wrap_angle_rad(-0.5 - 2.0 * PI) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn local_frame_round_trip() {
        let pose = Pose2::new(10.0, -4.0, PI / 2.0); // facing north
        let p = Point2::new(8.0, 1.0); // 5 m ahead, 2 m to the left (west)
        let local = pose.to_local(&p);
        assert!((local.x - 5.0).abs() < 1e-12 && (local.y - 2.0).abs() < 1e-12);
        let back = pose.from_local(local.x, local.y);
        assert!((back - p).norm() < 1e-12);
    }
}

/// A 3D vector (x, y, z up).
pub type Vector3 = nalgebra::Vector3<f64>;
/// A 3x3 matrix.
pub type Matrix3 = nalgebra::Matrix3<f64>;

/// A rigid frame in the 3D world (internal convention: x east, y north, z up): its
/// origin and its axes as the columns of `axes` (body x forward, y left, z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame3 {
    /// Origin in the world, metres.
    pub origin_m: Vector3,
    /// Axes as columns.
    pub axes: Matrix3,
}

impl Frame3 {
    /// A level frame at height `z_m` above a planar pose.
    pub fn level(pose: &Pose2, z_m: f64) -> Self {
        let (c, s) = (pose.heading_rad.cos(), pose.heading_rad.sin());
        Self {
            origin_m: Vector3::new(pose.position_m.x, pose.position_m.y, z_m),
            axes: Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
        }
    }

    /// A local vector in world coordinates.
    pub fn to_world(&self, local: &Vector3) -> Vector3 {
        self.origin_m + self.axes * local
    }

    /// A world vector in local coordinates.
    pub fn to_local(&self, world: &Vector3) -> Vector3 {
        self.axes.transpose() * (world - self.origin_m)
    }

    /// A sensor rigidly mounted at `offset_m` in this frame, with the same axes.
    pub fn mounted(&self, offset_m: &Vector3) -> Self {
        Self {
            origin_m: self.to_world(offset_m),
            axes: self.axes,
        }
    }
}
