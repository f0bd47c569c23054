//! The paper's LiDAR: 32 channels from +10 to -30 deg, 50 m range, 2,500 points per
//! 20 Hz frame (one revolution per tick), mounted at (0, 0, 2.4) m. The flat ground is
//! hit analytically; props are ray-cast with parry3d, each ray only against the boxes
//! whose azimuth span contains it. Points come back in the contract's sensor frame
//! (x forward, y right, z up), ready for [`crate::contract::encode::lidar_bev`].

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::math::{Pose, Rot3, Vec3};
use rapier3d::parry::query::{Ray, RayCast};
use rapier3d::parry::shape::Cuboid;

use crate::contract;
use crate::geom::{Frame3, Point2, Vector3, wrap_angle_rad};
use crate::world::scene::{PropBox, Scene};

/// Mount point in the vehicle frame, metres.
pub const LIDAR_MOUNT_M: [f64; 3] = [0.0, 0.0, 2.4];
/// Vertical channels.
pub const LIDAR_CHANNELS: usize = 32;
/// Maximum range, metres.
pub const LIDAR_RANGE_M: f64 = 50.0;
/// Points per scan.
pub const LIDAR_POINTS: usize = 2500;
/// Elevation of the top channel.
pub const LIDAR_UPPER_DEG: f64 = 10.0;
/// Elevation of the bottom channel.
pub const LIDAR_LOWER_DEG: f64 = -30.0;
const AZIMUTH_BINS: usize = 720;

/// The ray-cast LiDAR with its noise stream and point buffer.
pub struct Lidar {
    /// Unit ray directions in the sensor frame (x forward, y left, z up).
    rays: Vec<Vector3>,
    /// Range noise: standard deviation in metres (0 = exact).
    pub noise_std_m: f64,
    rng: ChaCha8Rng,
    near: Vec<(u32, u8)>,
    /// Per azimuth bin, indices into `boxes`.
    bins: Vec<Vec<u16>>,
    /// The boxes in range, posed relative to the sensor, with the horizontal distance
    /// to their nearest possible point (centre distance less circumradius), metres.
    boxes: Vec<(Cuboid, Pose, f64)>,
    points: Vec<[f32; 3]>,
}

impl Default for Lidar {
    fn default() -> Self {
        Self::new(0.0, 0)
    }
}

impl Lidar {
    /// A LiDAR with range noise `noise_std_m`, its noise seeded by `seed`.
    pub fn new(noise_std_m: f64, seed: u64) -> Self {
        // Ray i fires on channel i mod 32 at azimuth 2 pi i / N: the sweep turns once per
        // frame with the channels interleaved, so every channel covers the whole circle.
        let rays = (0..LIDAR_POINTS)
            .map(|i| {
                let ch = i % LIDAR_CHANNELS;
                let el = (LIDAR_UPPER_DEG
                    - (LIDAR_UPPER_DEG - LIDAR_LOWER_DEG) * ch as f64
                        / (LIDAR_CHANNELS - 1) as f64)
                    .to_radians();
                let az = std::f64::consts::TAU * i as f64 / LIDAR_POINTS as f64;
                Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin())
            })
            .collect();
        Self {
            rays,
            noise_std_m,
            rng: ChaCha8Rng::seed_from_u64(seed),
            near: Vec::new(),
            bins: vec![Vec::new(); AZIMUTH_BINS],
            boxes: Vec::new(),
            points: Vec::with_capacity(LIDAR_POINTS),
        }
    }

    /// Restart the noise stream (at an episode reset).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }

    fn bin_of(az_rad: f64) -> usize {
        let t = az_rad.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
        ((t * AZIMUTH_BINS as f64) as usize).min(AZIMUTH_BINS - 1)
    }

    /// The azimuth bin of a ray direction, from [`atan2_approx`] (2,500 libm `atan2`s
    /// were a sixth of a scan). Exact in effect: a box is listed in every bin within one
    /// bin (0.5 deg) of its azimuth span, the approximation is off by about 1e-5 rad, so
    /// every box a ray can hit is in the bin picked, and extra boxes only miss.
    #[inline]
    fn ray_bin(d: &Vector3) -> usize {
        if reference() {
            return Self::bin_of(d.y.atan2(d.x));
        }
        let mut t = atan2_approx(d.y, d.x) / std::f64::consts::TAU;
        if t < 0.0 {
            t += 1.0;
        }
        ((t * AZIMUTH_BINS as f64) as usize).min(AZIMUTH_BINS - 1)
    }

    fn gather_boxes(&mut self, scene: &Scene, movers: &[PropBox], sensor: &Frame3) {
        let eye = Point2::new(sensor.origin_m.x, sensor.origin_m.y);
        scene.grid.near(&eye, LIDAR_RANGE_M, &mut self.near);
        self.boxes.clear();
        for bin in &mut self.bins {
            bin.clear();
        }
        let near = std::mem::take(&mut self.near);
        let boxes = near
            .iter()
            .map(|&(pi, bi)| &scene.props[pi as usize].boxes[bi as usize])
            .chain(movers);
        for b in boxes {
            let to = b.center_m - eye;
            if to.norm() - b.radius_m() > LIDAR_RANGE_M {
                continue;
            }
            let k = self.boxes.len() as u16;
            let half_h = 0.5 * (b.top_m - b.bottom_m);
            let shape = Cuboid::new(Vec3::new(
                b.half_length_m as f32,
                b.half_width_m as f32,
                half_h as f32,
            ));
            // Box poses relative to the sensor origin keep f32 precision in big towns.
            let pose = Pose::from_parts(
                Vec3::new(
                    to.x as f32,
                    to.y as f32,
                    (b.bottom_m + half_h - sensor.origin_m.z) as f32,
                ),
                Rot3::from_rotation_z(b.heading_rad as f32),
            );
            let centre_az = to.y.atan2(to.x);
            let inside = to.norm() <= b.radius_m();
            let (mut lo, mut hi) = (0.0f64, 0.0f64);
            for c in b.corners() {
                let d = wrap_angle_rad((c.y - eye.y).atan2(c.x - eye.x) - centre_az);
                lo = lo.min(d);
                hi = hi.max(d);
            }
            self.boxes.push((shape, pose, to.norm() - b.radius_m()));
            if inside {
                self.bins.iter_mut().for_each(|bin| bin.push(k));
                continue;
            }
            let step = std::f64::consts::TAU / AZIMUTH_BINS as f64;
            let n = ((hi - lo) / step).ceil() as usize + 2;
            let first = Self::bin_of(centre_az + lo - step);
            for j in 0..=n {
                self.bins[(first + j) % AZIMUTH_BINS].push(k);
            }
        }
        self.near = near;
    }

    /// One revolution from `sensor` (x forward, y left, z up in the world). Returns the
    /// returns within range, in the contract's sensor frame (x forward, y right, z up).
    pub fn scan(&mut self, scene: &Scene, sensor: &Frame3) -> &[[f32; 3]] {
        self.scan_with(scene, &[], sensor)
    }

    /// [`Self::scan`] with `movers` (other vehicles' boxes) hit like props.
    pub fn scan_with(&mut self, scene: &Scene, movers: &[PropBox], sensor: &Frame3) -> &[[f32; 3]] {
        self.gather_boxes(scene, movers, sensor);
        self.points.clear();
        let oz = sensor.origin_m.z;
        for i in 0..self.rays.len() {
            let d = sensor.axes * self.rays[i];
            let mut t_hit = if d.z < -1e-9 {
                -oz / d.z
            } else {
                f64::INFINITY
            };
            let bin = &self.bins[Self::ray_bin(&d)];
            if !bin.is_empty() {
                let ray = Ray::new(Vec3::ZERO, Vec3::new(d.x as f32, d.y as f32, d.z as f32));
                let max_t = t_hit.min(LIDAR_RANGE_M) as f32;
                // Not `hypot` (a libm call per ray): an ulp here is far inside the margin below.
                let run_xy = (d.x * d.x + d.y * d.y).sqrt();
                for &k in bin {
                    let (shape, pose, near_m) = &self.boxes[k as usize];
                    // A box that starts farther out than the ray's nearest hit so far
                    // cannot lower it: skipped (half of all casts). The millimetre covers
                    // parry's f32 rounding, so the scan is what casting every box gives.
                    if *near_m > t_hit.min(LIDAR_RANGE_M) * run_xy + 1e-3 && !reference() {
                        continue;
                    }
                    if let Some(t) = shape.cast_ray(pose, &ray, max_t, true) {
                        t_hit = t_hit.min(t as f64);
                    }
                }
            }
            if t_hit > LIDAR_RANGE_M {
                continue;
            }
            if self.noise_std_m > 0.0 {
                // Box–Muller: one normal deviate per return.
                let (u1, u2): (f64, f64) = (self.rng.random::<f64>().max(1e-12), self.rng.random());
                let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                t_hit = (t_hit + z * self.noise_std_m).max(0.0);
            }
            let local = self.rays[i] * t_hit;
            self.points.push([
                local.x as f32,
                contract::lateral_to_contract(local.y) as f32,
                local.z as f32,
            ]);
        }
        &self.points
    }
}

/// `atan2(y, x)` within 1.2e-5 rad (tested): octant reduction and the degree-9 polynomial for
/// `atan` on [0, 1] of Abramowitz and Stegun 4.4.49 (|error| <= 1e-5). 0 at the origin.
#[inline]
fn atan2_approx(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = (ax.min(ay), ax.max(ay));
    if hi == 0.0 {
        return 0.0;
    }
    let a = lo / hi;
    let s = a * a;
    let mut r = a
        * (0.999_866_0
            + s * (-0.330_299_5 + s * (0.180_141_0 + s * (-0.085_133_0 + s * 0.020_835_1))));
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
}

#[cfg(test)]
thread_local! {
    /// Tests set this for the reference scan: rays binned with libm's `atan2` and cast
    /// against every box in their bin.
    static REFERENCE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether this is the reference scan of the tests (never outside them).
#[inline(always)]
fn reference() -> bool {
    #[cfg(test)]
    return REFERENCE.with(|e| e.get());
    #[cfg(not(test))]
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Pose2;
    use crate::world::scene::{Prop, PropBox, PropKind};

    fn sensor() -> Frame3 {
        Frame3::level(&Pose2::new(50.0, -1.75, 0.0), 2.4)
    }

    #[test]
    fn flat_ground_gives_rings_at_known_ranges() {
        let scene = Scene::with_props(crate::testutil::grid_town().0, vec![]);
        let mut lidar = Lidar::default();
        let pts = lidar.scan(&scene, &sensor()).to_vec();
        // Channels below -2.75 deg reach the ground within 50 m: 10..=31, 22 channels of
        // 78 rays each (2,500 = 78 x 32 + 4, the extra four go to channels 0..3).
        assert_eq!(pts.len(), 22 * 78);
        assert!(
            pts.iter().all(|p| (p[2] + 2.4).abs() < 1e-4),
            "all ground returns"
        );
        let nearest = pts
            .iter()
            .map(|p| (p[0] * p[0] + p[1] * p[1]).sqrt())
            .fold(f32::MAX, f32::min);
        let ring = 2.4 / 30f64.to_radians().tan();
        assert!((nearest as f64 - ring).abs() < 1e-3, "{nearest} vs {ring}");
    }

    #[test]
    fn a_wall_ahead_returns_at_its_distance() {
        let wall = Prop {
            kind: PropKind::Wall,
            boxes: vec![PropBox {
                center_m: Point2::new(60.2, -1.75),
                heading_rad: std::f64::consts::FRAC_PI_2,
                half_length_m: 5.0,
                half_width_m: 0.2,
                bottom_m: 0.0,
                top_m: 6.0,
                rgb: [0.5; 3],
            }],
        };
        let scene = Scene::with_props(crate::testutil::grid_town().0, vec![wall]);
        let mut lidar = Lidar::default();
        let pts = lidar.scan(&scene, &sensor()).to_vec();
        // Ray 0: azimuth 0, elevation +10 deg, meets the face 10 m ahead.
        let p = pts[0];
        let z = 10.0 * 10f64.to_radians().tan();
        assert!(
            (p[0] - 10.0).abs() < 1e-3 && p[1].abs() < 1e-4 && (p[2] as f64 - z).abs() < 1e-3,
            "{p:?}"
        );
        let bev = crate::contract::encode::lidar_bev(&pts);
        // The wall's column of returns lands in the x = 10 m row (row 21 of 64 over 30 m).
        let row = (10.0 / (30.0 / 64.0)) as usize;
        assert!(bev[row * 64 + 32] > 0.0);
    }

    #[test]
    fn fast_azimuth_is_within_its_bound() {
        let mut worst = 0.0f64;
        for i in 0..=20_000 {
            let a = -std::f64::consts::PI + std::f64::consts::TAU * i as f64 / 20_000.0;
            for r in [1e-3, 1.0, 37.0] {
                let (y, x) = (r * a.sin(), r * a.cos());
                worst = worst.max(wrap_angle_rad(atan2_approx(y, x) - y.atan2(x)).abs());
            }
        }
        assert!(worst < 1.2e-5, "{worst}");
        assert_eq!(atan2_approx(0.0, 0.0), 0.0);
        assert!((atan2_approx(0.0, -1.0) - std::f64::consts::PI).abs() < 1e-12);
        assert!((atan2_approx(-1.0, 0.0) + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn fast_scan_equals_the_reference_scan() {
        let (map, _) = crate::testutil::grid_town();
        let scene = Scene::new(map);
        let bounds = scene.map.bounds();
        let mut lidar = Lidar::default();
        let (mut props_hit, mut poses) = (0, 0);
        for k in 0..40 {
            let f = k as f64 / 40.0;
            let pose = Pose2::new(
                bounds.0.x + (bounds.1.x - bounds.0.x) * (0.1 + 0.8 * f),
                bounds.0.y + (bounds.1.y - bounds.0.y) * (0.9 - 0.8 * f),
                7.0 * k as f64,
            );
            let mut frame = Frame3::level(&pose, 2.4);
            // A pitched and rolled body, as on a bump: rays leave their level azimuths.
            let tilt =
                nalgebra::Rotation3::from_euler_angles(0.05 * f - 0.02, 0.04 - 0.06 * f, 0.0);
            frame.axes *= tilt.matrix();
            REFERENCE.with(|e| e.set(true));
            let exact = lidar.scan(&scene, &frame).to_vec();
            REFERENCE.with(|e| e.set(false));
            let fast = lidar.scan(&scene, &frame).to_vec();
            assert_eq!(exact, fast, "pose {k}");
            props_hit += exact.iter().filter(|p| p[2] > -2.3).count();
            poses += 1;
        }
        assert_eq!(poses, 40);
        assert!(props_hit > 1000, "the scans see props: {props_hit} returns");
    }

    #[test]
    fn noise_follows_the_seed() {
        let scene = Scene::with_props(crate::testutil::grid_town().0, vec![]);
        let scan = |seed| Lidar::new(0.05, seed).scan(&scene, &sensor()).to_vec();
        assert_eq!(scan(3), scan(3));
        assert_ne!(scan(3), scan(4));
        let exact = Lidar::default().scan(&scene, &sensor()).to_vec();
        let noisy = scan(3);
        let mean_abs: f32 = exact
            .iter()
            .zip(&noisy)
            .map(|(a, b)| (a[0] - b[0]).abs())
            .sum::<f32>()
            / exact.len() as f32;
        assert!(mean_abs > 0.005 && mean_abs < 0.1, "{mean_abs}");
    }

    #[test]
    fn another_vehicle_ahead_returns_at_its_distance() {
        let scene = Scene::with_props(crate::testutil::grid_town().0, vec![]);
        let car = PropBox {
            center_m: Point2::new(60.0, -1.75),
            heading_rad: 0.0,
            half_length_m: 2.25,
            half_width_m: 0.9,
            bottom_m: 0.25,
            top_m: 1.75,
            rgb: [0.5; 3],
        };
        let mut lidar = Lidar::default();
        let alone = lidar.scan(&scene, &sensor()).len();
        let pts = lidar.scan_with(&scene, &[car], &sensor()).to_vec();
        // Rays that hit its rear face, 7.75 m ahead, between 0.25 and 1.75 m above ground.
        let on_rear: Vec<_> = pts
            .iter()
            .filter(|p| (p[0] - 7.75).abs() < 1e-3 && p[1].abs() < 0.9)
            .collect();
        assert!(!on_rear.is_empty(), "the car is seen");
        assert!(
            on_rear
                .iter()
                .all(|p| p[2] > 0.25 - 2.4 - 1e-3 && p[2] < 1.75 - 2.4 + 1e-3)
        );
        assert!(
            pts.len() >= alone - on_rear.len(),
            "it hides ground behind it"
        );
    }
}
