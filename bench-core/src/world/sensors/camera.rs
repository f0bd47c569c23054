//! The paper's RGB camera: FOV 90 deg, mounted at (0.4, 0, 1.6) m, rendered headless on
//! the CPU at 224x224. Props are flat-shaded boxes through [`super::raster`]; the
//! ground is ray-intersected per pixel (the terrain is flat, z = 0) and read from the
//! town's [`super::ground::GroundTexture`]; above the horizon, a sky gradient. Simple
//! sun-and-ambient lighting, with distance haze, that a seed may vary.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::raster::{NEAR_M, Needed, Target};
use crate::contract::CAMERA_RENDER_PX;
use crate::geom::{Frame3, Point2, Vector3};
use crate::world::scene::{PropBox, Scene};

/// Camera mount in the vehicle frame (x forward, y left, z up from the ground below the
/// vehicle centre), metres.
pub const CAMERA_MOUNT_M: [f64; 3] = [0.4, 0.0, 1.6];
/// Horizontal field of view.
pub const CAMERA_FOV_DEG: f64 = 90.0;
/// Props farther than this are not drawn (haze has hidden them by then).
const VIEW_M: f64 = 150.0;
const GROUND_FAR_M: f64 = 600.0;
const HAZE_LUT: usize = 512;
const DEBUG_DOT_RGB: [f32; 3] = [0.12, 0.85, 0.18];

/// Sun, sky and haze. All colours linear RGB in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Unit vector towards the sun (world frame).
    pub sun_dir: [f64; 3],
    /// Sun intensity.
    pub sun: f32,
    /// Ambient intensity.
    pub ambient: f32,
    /// Sky colour overhead.
    pub sky_zenith: [f32; 3],
    /// Sky colour at the horizon.
    pub sky_horizon: [f32; 3],
    /// Distance at which haze covers 63 % of a colour.
    pub haze_m: f64,
}

impl Default for Lighting {
    /// Clear late morning: sun 50 deg up.
    fn default() -> Self {
        Self::from_angles(50f64.to_radians(), 35f64.to_radians(), 0.62, 0.42)
    }
}

impl Lighting {
    fn from_angles(elevation_rad: f64, azimuth_rad: f64, sun: f32, ambient: f32) -> Self {
        let (ce, se) = (elevation_rad.cos(), elevation_rad.sin());
        Self {
            sun_dir: [ce * azimuth_rad.cos(), ce * azimuth_rad.sin(), se],
            sun,
            ambient,
            sky_zenith: [0.30, 0.48, 0.78],
            sky_horizon: [0.72, 0.80, 0.88],
            haze_m: 450.0,
        }
    }

    /// A seed's lighting: sun elevation 20–75 deg at any azimuth, sun and ambient
    /// strength within +-15 %, haze 250–700 m.
    pub fn from_seed(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x11_6874_u64);
        let mut l = Self::from_angles(
            rng.random_range(20f64..75.0).to_radians(),
            rng.random_range(0f64..360.0).to_radians(),
            0.62 * rng.random_range(0.85f32..1.15),
            0.42 * rng.random_range(0.85f32..1.15),
        );
        l.haze_m = rng.random_range(250.0..700.0);
        l
    }

    fn shade(&self, normal: [f64; 3]) -> f32 {
        let d =
            normal[0] * self.sun_dir[0] + normal[1] * self.sun_dir[1] + normal[2] * self.sun_dir[2];
        self.ambient + self.sun * d.max(0.0) as f32
    }

    fn haze(&self, rgb: [f32; 3], dist_m: f64) -> [f32; 3] {
        let k = (1.0 - (-dist_m / self.haze_m).exp()) as f32;
        [
            rgb[0] + (self.sky_horizon[0] - rgb[0]) * k,
            rgb[1] + (self.sky_horizon[1] - rgb[1]) * k,
            rgb[2] + (self.sky_horizon[2] - rgb[2]) * k,
        ]
    }
}

/// Reusable buffers for one camera.
pub struct Camera {
    /// Image size, pixels per side.
    pub px: usize,
    /// Focal length, pixels.
    pub f_px: f64,
    rgb: Vec<f32>,
    depth: Vec<f32>,
    near: Vec<(u32, u8)>,
    rays: RowRays,
    needed: Needed,
    /// The needed columns, in order.
    needed_cols: Vec<usize>,
    /// Their rays' offsets from the image centre, pixels (`c + 0.5 - px / 2`).
    col_offsets: Vec<f32>,
    /// The haze table, for the haze distance it was made for (lighting is an episode's).
    haze: (f64, Vec<f32>),
}

/// One image row's rays to the ground (z = 0), structure of arrays so that
/// [`RowRays::trace`] vectorises.
#[derive(Default)]
struct RowRays {
    /// Ray parameter of the ground hit (= camera depth: the ray's forward component is 1);
    /// infinite for rays that never reach the ground.
    t: Vec<f32>,
    /// The hit's world offset from the eye, metres.
    dx: Vec<f32>,
    dy: Vec<f32>,
    /// Distance to the hit, metres.
    dist: Vec<f32>,
    /// The pixel's squared ground footprint, m^2 (for the mip level).
    footprint2: Vec<f32>,
    /// Sine of the ray's elevation, floored at 0 (the sky gradient).
    elevation: Vec<f32>,
    /// The ground's colour at the hit (set for the hits the row shades).
    tex: Vec<[f32; 3]>,
}

impl RowRays {
    fn resize(&mut self, n: usize) {
        for v in [
            &mut self.t,
            &mut self.dx,
            &mut self.dy,
            &mut self.dist,
            &mut self.footprint2,
            &mut self.elevation,
        ] {
            v.resize(n, 0.0);
        }
        self.tex.resize(n, [0.0; 3]);
    }

    /// Ray k is `row_base + step * offsets[k]` (world frame) from an eye `eye_z_m` above
    /// the ground; a column c's offset is `c + 0.5 - half`.
    fn trace(
        &mut self,
        row_base: &Vector3,
        step: &Vector3,
        offsets: &[f32],
        eye_z_m: f64,
        inv_f2: f32,
    ) {
        let (bx, by, bz) = (row_base.x as f32, row_base.y as f32, row_base.z as f32);
        let (sx, sy, sz) = (step.x as f32, step.y as f32, step.z as f32);
        let eye_z = eye_z_m as f32;
        let n = self.t.len();
        let offsets = &offsets[..n];
        let (t, dx, dy) = (&mut self.t[..n], &mut self.dx[..n], &mut self.dy[..n]);
        let (dist, fp2, elev) = (
            &mut self.dist[..n],
            &mut self.footprint2[..n],
            &mut self.elevation[..n],
        );
        for c in 0..n {
            let a = offsets[c];
            let (x, y, z) = (bx + sx * a, by + sy * a, bz + sz * a);
            let len = (x * x + y * y + z * z).sqrt();
            let inv_len = 1.0 / len;
            let hit = -eye_z / z;
            let ground = z < -1e-9;
            let tc = if ground { hit } else { f32::INFINITY };
            let d = hit * len;
            // Footprint dist / f / sqrt(graze), graze = -z / len (at least 0.02).
            let inv_graze = (len / -z).min(50.0);
            t[c] = tc;
            dx[c] = hit * x;
            dy[c] = hit * y;
            dist[c] = d;
            fp2[c] = d * d * inv_f2 * inv_graze;
            elev[c] = (z * inv_len).max(0.0);
        }
    }
}

impl Default for Camera {
    fn default() -> Self {
        Self::new(CAMERA_RENDER_PX)
    }
}

impl Camera {
    /// A camera rendering `px` x `px` images.
    pub fn new(px: usize) -> Self {
        let f_px = 0.5 * px as f64 / (0.5 * CAMERA_FOV_DEG.to_radians()).tan();
        let mut camera = Self {
            px,
            f_px,
            rgb: vec![0.0; px * px * 3],
            depth: vec![f32::INFINITY; px * px],
            near: Vec::new(),
            rays: RowRays::default(),
            needed: Needed::all(px),
            needed_cols: Vec::new(),
            col_offsets: Vec::new(),
            haze: (0.0, Vec::new()),
        };
        camera.draw_only(Needed::all(px));
        camera
    }

    /// Draw only the pixels in `needed` from now on (those a resize reads: about half
    /// of them for 224 -> 96); the others keep whatever they held, finite values. A
    /// drawn pixel is the same as in a full picture: every pixel is drawn on its own.
    pub fn draw_only(&mut self, needed: Needed) {
        assert!(
            needed.rows.len() == self.px && needed.cols.len() == self.px,
            "a pixel mask for {} px",
            self.px
        );
        self.needed_cols = (0..self.px).filter(|&c| needed.cols[c]).collect();
        let half = 0.5 * self.px as f64;
        self.col_offsets = (self.needed_cols.iter())
            .map(|&c| c as f32 + 0.5 - half as f32)
            .collect();
        self.needed = needed;
    }

    /// The last image rendered (as [`Self::render`] returned it).
    pub fn image(&self) -> &[f32] {
        &self.rgb
    }

    /// Camera space (x right, y up, z forward) of a world point seen from `cam`.
    pub fn to_camera(cam: &Frame3, world: &Vector3) -> [f64; 3] {
        let l = cam.to_local(world);
        [-l.y, l.z, l.x]
    }

    /// Pixel (column, row; continuous, centres at +0.5) of a world point, if in front.
    pub fn project(&self, cam: &Frame3, world: &Vector3) -> Option<[f64; 2]> {
        let p = Self::to_camera(cam, world);
        (p[2] > NEAR_M).then(|| {
            let c = 0.5 * self.px as f64;
            [c + self.f_px * p[0] / p[2], c - self.f_px * p[1] / p[2]]
        })
    }

    /// Render the scene from `cam` (a frame with x forward, y left, z up). Returns the
    /// interleaved RGB image, `px * px * 3` values in [0, 1], row 0 at the top.
    /// `debug_waypoints` are drawn as green dots on the ground, as CARLA's debug
    /// helper drew them into the paper's collection images.
    pub fn render(
        &mut self,
        scene: &Scene,
        cam: &Frame3,
        light: &Lighting,
        debug_waypoints: Option<&[Point2]>,
    ) -> &[f32] {
        self.render_with(scene, &[], cam, light, debug_waypoints)
    }

    /// [`Self::render`] with `movers` (other vehicles' boxes) drawn like props.
    pub fn render_with(
        &mut self,
        scene: &Scene,
        movers: &[PropBox],
        cam: &Frame3,
        light: &Lighting,
        debug_waypoints: Option<&[Point2]>,
    ) -> &[f32] {
        self.depth.fill(f32::INFINITY);
        self.draw_props(scene, movers, cam, light);
        self.draw_ground_and_sky(scene, cam, light);
        if let Some(points) = debug_waypoints {
            self.draw_dots(cam, points);
        }
        &self.rgb
    }

    fn draw_props(&mut self, scene: &Scene, movers: &[PropBox], cam: &Frame3, light: &Lighting) {
        let eye = Point2::new(cam.origin_m.x, cam.origin_m.y);
        scene.grid.near(&eye, VIEW_M, &mut self.near);
        let mut near = std::mem::take(&mut self.near);
        // Nearest first: farther faces then fail the depth test cheaply (raster).
        let d2 = |&(pi, bi): &(u32, u8)| {
            let b = &scene.props[pi as usize].boxes[bi as usize];
            (b.center_m - eye).norm_squared()
        };
        near.sort_by(|a, b| d2(a).total_cmp(&d2(b)).then(a.cmp(b)));
        let mut target = Target {
            px: self.px,
            f_px: self.f_px,
            rgb: &mut self.rgb,
            depth: &mut self.depth,
            needed: &self.needed,
        };
        let boxes = near
            .iter()
            .map(|&(pi, bi)| &scene.props[pi as usize].boxes[bi as usize])
            .chain(movers);
        for b in boxes {
            draw_box(&mut target, b, cam, light);
        }
        self.near = near;
    }

    /// The haze table of `light` (rebuilt when its haze changed); gives its entries per
    /// metre of distance.
    fn update_haze(&mut self, light: &Lighting) -> f32 {
        let far = GROUND_FAR_M * 1.8;
        let lut_per_m = (HAZE_LUT - 1) as f64 / far;
        if self.haze.0 != light.haze_m || self.haze.1.is_empty() {
            self.haze = (
                light.haze_m,
                (0..HAZE_LUT)
                    .map(|j| (1.0 - (-(j as f64 / lut_per_m) / light.haze_m).exp()) as f32)
                    .collect(),
            );
        }
        lut_per_m as f32
    }

    fn draw_ground_and_sky(&mut self, scene: &Scene, cam: &Frame3, light: &Lighting) {
        let n = self.px;
        let half = 0.5 * n as f64;
        let (fwd, left, up) = (
            cam.axes.column(0).into_owned(),
            cam.axes.column(1).into_owned(),
            cam.axes.column(2).into_owned(),
        );
        let ground_shade = light.shade([0.0, 0.0, 1.0]);
        let ground = scene.ground();
        let o = cam.origin_m;
        // Haze by table: one exp per entry instead of one per pixel (ground distances
        // stay below GROUND_FAR_M * sqrt(3)).
        let lut_per_m = self.update_haze(light);
        let haze_lut = &self.haze.1;
        let inv_f2 = (1.0 / (self.f_px * self.f_px)) as f32;
        let rays = &mut self.rays;
        rays.resize(self.needed_cols.len());
        let step = -left / self.f_px;
        for r in 0..n {
            if !self.needed.rows[r] {
                continue;
            }
            let b = -(r as f64 + 0.5 - half) / self.f_px;
            let row_base = fwd + up * b;
            // The row's rays in one branch-free f32 pass (the compiler vectorises it):
            // ground hit offsets from the eye, distance, squared footprint, elevation.
            rays.trace(&row_base, &step, &self.col_offsets, o.z, inv_f2);
            // The texture reads first, in a loop of nothing else: they miss the cache
            // (a town's texture is ~100 MB) and are independent, so many are in flight at
            // once; interleaved with the shading below, few were.
            for (j, &c) in self.needed_cols.iter().enumerate() {
                let t = rays.t[j];
                if t < GROUND_FAR_M as f32 && t < self.depth[r * n + c] {
                    let (x, y) = (o.x + rays.dx[j] as f64, o.y + rays.dy[j] as f64);
                    rays.tex[j] = ground.sample_sq(x, y, rays.footprint2[j] as f64);
                }
            }
            for (j, &c) in self.needed_cols.iter().enumerate() {
                let i = r * n + c;
                let t = rays.t[j];
                if t < GROUND_FAR_M as f32 {
                    if t >= self.depth[i] {
                        continue;
                    }
                    let dist = rays.dist[j];
                    let tex = rays.tex[j];
                    let lit = [
                        tex[0] * ground_shade,
                        tex[1] * ground_shade,
                        tex[2] * ground_shade,
                    ];
                    let k = haze_at(haze_lut, dist * lut_per_m);
                    let h = light.sky_horizon;
                    let rgb = [
                        lit[0] + (h[0] - lit[0]) * k,
                        lit[1] + (h[1] - lit[1]) * k,
                        lit[2] + (h[2] - lit[2]) * k,
                    ];
                    self.rgb[3 * i..3 * i + 3].copy_from_slice(&rgb.map(|v| v.clamp(0.0, 1.0)));
                    self.depth[i] = t;
                } else if self.depth[i].is_infinite() {
                    self.rgb[3 * i..3 * i + 3].copy_from_slice(&sky(light, rays.elevation[j]));
                }
            }
        }
    }

    fn draw_dots(&mut self, cam: &Frame3, points: &[Point2]) {
        for p in points {
            let world = Vector3::new(p.x, p.y, 0.05);
            let q = Camera::to_camera(cam, &world);
            if q[2] <= NEAR_M {
                continue;
            }
            let Some([x, y]) = self.project(cam, &world) else {
                continue;
            };
            let r = (0.12 * self.f_px / q[2]).max(0.8);
            let (c0, c1) = (
                (x - r).floor().max(0.0) as usize,
                (x + r).ceil().min(self.px as f64) as usize,
            );
            let (r0, r1) = (
                (y - r).floor().max(0.0) as usize,
                (y + r).ceil().min(self.px as f64) as usize,
            );
            for row in r0..r1 {
                for col in c0..c1 {
                    let (dx, dy) = (col as f64 + 0.5 - x, row as f64 + 0.5 - y);
                    let i = row * self.px + col;
                    if dx * dx + dy * dy <= r * r && self.depth[i] >= q[2] as f32 - 0.1 {
                        self.rgb[3 * i..3 * i + 3].copy_from_slice(&DEBUG_DOT_RGB);
                    }
                }
            }
        }
    }
}

/// Draw one box (a prop's, or another vehicle's) into `target`.
fn draw_box(target: &mut Target<'_>, b: &PropBox, cam: &Frame3, light: &Lighting) {
    let eye = Point2::new(cam.origin_m.x, cam.origin_m.y);
    let dist = (b.center_m - eye).norm();
    if dist - b.radius_m() > VIEW_M {
        return;
    }
    let corners = b.corners();
    // Entirely behind the camera: skip before any projection work.
    let fwd = Vector3::new(cam.axes[(0, 0)], cam.axes[(1, 0)], 0.0);
    if corners
        .iter()
        .all(|c| (c.x - eye.x) * fwd.x + (c.y - eye.y) * fwd.y < -1.0)
    {
        return;
    }
    let world = |c: &Point2, z: f64| Vector3::new(c.x, c.y, z);
    let lo = corners.map(|c| Camera::to_camera(cam, &world(&c, b.bottom_m)));
    let hi = corners.map(|c| Camera::to_camera(cam, &world(&c, b.top_m)));
    let tint =
        |shade: f32| light.haze([b.rgb[0] * shade, b.rgb[1] * shade, b.rgb[2] * shade], dist);
    if cam.origin_m.z > b.top_m {
        target.fill_polygon(&hi, tint(light.shade([0.0, 0.0, 1.0])));
    }
    for k in 0..4 {
        let (a, c) = (corners[k], corners[(k + 1) % 4]);
        let e = c - a;
        // Corners run counter-clockwise, so the outward normal is (e.y, -e.x).
        let n = [e.y / e.norm(), -e.x / e.norm(), 0.0];
        let to_eye = [eye.x - a.x, eye.y - a.y];
        if n[0] * to_eye[0] + n[1] * to_eye[1] <= 0.0 {
            continue;
        }
        let face = [lo[k], lo[(k + 1) % 4], hi[(k + 1) % 4], hi[k]];
        target.fill_polygon(&face, tint(light.shade(n)));
    }
}

/// The haze blend at table position `u` (distance times entries per metre), interpolated.
#[inline]
fn haze_at(lut: &[f32], u: f32) -> f32 {
    let u = u.min((HAZE_LUT - 1) as f32 - 1e-3);
    let i = u as usize;
    let f = u - i as f32;
    lut[i] + (lut[i + 1] - lut[i]) * f
}

/// The sky's colour at a ray's `elevation` (horizon to zenith).
#[inline]
fn sky(light: &Lighting, elevation: f32) -> [f32; 3] {
    let k = (elevation * 2.2).min(1.0);
    let (z, h) = (light.sky_zenith, light.sky_horizon);
    [
        h[0] + (z[0] - h[0]) * k,
        h[1] + (z[1] - h[1]) * k,
        h[2] + (z[2] - h[2]) * k,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Pose2;
    use crate::world::scene::{Prop, PropBox, PropKind};

    fn eye() -> Frame3 {
        Frame3::level(&Pose2::new(0.0, 0.0, 0.0), 1.6)
    }

    #[test]
    fn projects_a_known_point() {
        let cam = Camera::new(224);
        assert!(
            (cam.f_px - 112.0).abs() < 1e-9,
            "FOV 90 deg: f = 224 / 2 / tan 45"
        );
        let centre = cam.project(&eye(), &Vector3::new(10.0, 0.0, 1.6)).unwrap();
        assert!((centre[0] - 112.0).abs() < 1e-9 && (centre[1] - 112.0).abs() < 1e-9);
        // 10 m ahead, 2 m to the right (y = -2 in the internal frame), 1 m below the lens.
        let p = cam.project(&eye(), &Vector3::new(10.0, -2.0, 0.6)).unwrap();
        assert!(
            (p[0] - 134.4).abs() < 1e-9 && (p[1] - 123.2).abs() < 1e-9,
            "{p:?}"
        );
        // On the 45-degree edge of the field of view.
        let edge = cam.project(&eye(), &Vector3::new(5.0, 5.0, 1.6)).unwrap();
        assert!(edge[0].abs() < 1e-9);
        assert!(cam.project(&eye(), &Vector3::new(-1.0, 0.0, 1.6)).is_none());
    }

    #[test]
    fn renders_sky_above_road_below_and_a_wall_in_front() {
        let map = crate::testutil::grid_town().0;
        let wall = Prop {
            kind: PropKind::Wall,
            boxes: vec![PropBox {
                center_m: Point2::new(70.0, -1.75),
                heading_rad: std::f64::consts::FRAC_PI_2,
                half_length_m: 2.0,
                half_width_m: 0.3,
                bottom_m: 0.0,
                top_m: 8.0,
                rgb: [0.8, 0.1, 0.1],
            }],
        };
        let scene = Scene::with_props(map, vec![wall]);
        let cam_frame = Frame3::level(&Pose2::new(50.0, -1.75, 0.0), 1.6);
        let mut cam = Camera::new(224);
        let img = cam
            .render(&scene, &cam_frame, &Lighting::default(), None)
            .to_vec();
        let px = |r: usize, c: usize| {
            [
                img[(r * 224 + c) * 3],
                img[(r * 224 + c) * 3 + 1],
                img[(r * 224 + c) * 3 + 2],
            ]
        };
        let sky = px(5, 20);
        assert!(sky[2] > sky[0] + 0.1, "sky is blue: {sky:?}");
        let road = px(215, 112);
        assert!(
            (road[0] - road[2]).abs() < 0.08 && road[0] < 0.5,
            "asphalt is dark grey: {road:?}"
        );
        let grass = px(125, 221); // 13 m ahead, 13 m to the right
        assert!(
            grass[1] > grass[0] && grass[1] > grass[2],
            "beside the road is grass: {grass:?}"
        );
        // The wall's face (19.7 m ahead) covers the image centre, lit and hazed.
        let w = px(112, 112);
        assert!(w[0] > 2.0 * w[1] && w[0] > 0.3, "wall: {w:?}");
        assert!(img.iter().all(|v| (0.0..=1.0).contains(v)));
    }

    #[test]
    fn another_vehicle_ahead_is_drawn_like_a_prop() {
        let scene = Scene::with_props(crate::testutil::grid_town().0, vec![]);
        let car = PropBox {
            center_m: Point2::new(60.0, -1.75),
            heading_rad: 0.0,
            half_length_m: 2.25,
            half_width_m: 0.9,
            bottom_m: 0.25,
            top_m: 1.75,
            rgb: [0.1, 0.18, 0.45],
        };
        let cam_frame = Frame3::level(&Pose2::new(50.0, -1.75, 0.0), 1.6);
        let mut cam = Camera::new(224);
        let light = Lighting::default();
        let alone = cam.render(&scene, &cam_frame, &light, None).to_vec();
        let with = cam
            .render_with(&scene, &[car], &cam_frame, &light, None)
            .to_vec();
        // The car's rear face, 7.75 m ahead, spans rows 112 -/+ 112 * (1.6 - 0.25..1.75) / 7.75.
        let at = |img: &[f32], r: usize, c: usize| {
            [
                img[(r * 224 + c) * 3],
                img[(r * 224 + c) * 3 + 1],
                img[(r * 224 + c) * 3 + 2],
            ]
        };
        let centre = at(&with, 120, 112);
        assert!(centre[2] > centre[0] + 0.1, "blue body: {centre:?}");
        assert_ne!(at(&alone, 120, 112), centre, "road there without the car");
        // Above its roof (row 112 - 0.15 * 112 / 7.75 ~ 110) the picture is unchanged at the top.
        assert_eq!(at(&alone, 20, 112), at(&with, 20, 112));
    }
}
