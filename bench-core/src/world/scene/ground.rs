//! The ground as the camera sees it: the map painted top-down once per town (asphalt,
//! sidewalks, shoulders, the map's own road marks, grass) into a texture with a mip
//! chain, so a far pixel reads a pre-averaged texel instead of aliasing on the markings.

use tiny_skia::{FillRule, Paint, PathBuilder, Pixmap, Transform};

use crate::geom::Point2;
use crate::world::map::RoadMap;

/// Texel size of the finest level. Markings are 0.12–0.15 m wide.
pub const TEXEL_M: f64 = 0.08;
/// Upper bound on the finest level's texels (4 bytes each); larger maps get coarser texels.
const MAX_TEXELS: f64 = 120e6;
const MARGIN_M: f64 = 60.0;
/// The longest side of the texture, texels.
const MAX_SIDE_PX: f64 = 32_768.0;
const LEVELS: usize = 7;

fn lane_rgb(kind: xodr::LaneType, _junction: bool) -> [u8; 3] {
    use xodr::LaneType as T;
    match kind {
        T::Driving => [78, 78, 82],
        T::Sidewalk => [168, 164, 156],
        T::Shoulder | T::Border | T::Curb => [122, 112, 96],
        T::Parking => [90, 90, 96],
        _ => [112, 106, 92],
    }
}

const GRASS: [u8; 3] = [84, 110, 60];

/// One mip level: RGB texels (linear in [0, 255]), three bytes each (a fourth would be a
/// quarter more memory per town for nothing the camera reads), row 0 at the
/// texture's minimum y.
#[derive(Debug, Clone)]
struct Level {
    texel_m: f64,
    inv_texel_m: f64,
    cols: usize,
    rows: usize,
    /// Row-major, three bytes per texel.
    rgb: Vec<u8>,
}

impl Level {
    #[inline]
    fn texel(&self, i: usize) -> [u8; 3] {
        [self.rgb[3 * i], self.rgb[3 * i + 1], self.rgb[3 * i + 2]]
    }
}

/// tiny-skia's premultiplied-to-straight conversion
/// (`PremultipliedColorU8::demultiply`), on the pixmap's raw bytes.
fn demultiply(r: u8, g: u8, b: u8, a: u8) -> (u8, u8, u8) {
    if a == 255 {
        return (r, g, b);
    }
    let a = a as f64 / 255.0;
    let f = |v: u8| (v as f64 / a + 0.5) as u8;
    (f(r), f(g), f(b))
}

/// The town's ground painted once from its lanes (road, markings, kerb, grass), with mip levels, for the camera's ground rays.
#[derive(Debug, Clone)]
pub struct GroundTexture {
    origin: Point2,
    levels: Vec<Level>,
    /// 1 / (level-0 texel)^2, for the mip choice from a squared footprint.
    inv_texel2: f64,
    grass: [f32; 3],
}

/// Deterministic texel noise (asphalt grain, grass patches) from integer coordinates.
fn hash_noise(x: u32, y: u32) -> f32 {
    let mut h = x.wrapping_mul(0x9E37_79B1) ^ y.wrapping_mul(0x85EB_CA77);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    (h & 0xffff) as f32 / 65535.0 - 0.5
}

/// The painted ground as RGB with grain, made in place in the pixmap's own buffer (each
/// texel's three bytes land at or before its four), so painting never needs a second
/// full-size picture.
fn grainy_rgb(pix: Pixmap, cols: usize) -> Vec<u8> {
    let n_texels = (pix.width() * pix.height()) as usize;
    let mut base = pix.take();
    for i in 0..n_texels {
        let [r, g, b, a] = [0, 1, 2, 3].map(|k| base[4 * i + k]);
        let (r, g, b) = demultiply(r, g, b, a);
        let (x, y) = ((i % cols) as u32, (i / cols) as u32);
        // Grain on the texel scale plus blotches on a 2.5 m scale, like worn
        // asphalt and patchy grass; road marks stay clean.
        let is_mark = r > 200 && g > 160;
        let n = if is_mark {
            0.0
        } else {
            0.10 * hash_noise(x, y) + 0.08 * hash_noise(x / 32, y / 32)
        };
        let f = |v: u8| (v as f32 * (1.0 + n)).clamp(0.0, 255.0) as u8;
        base[3 * i..3 * i + 3].copy_from_slice(&[f(r), f(g), f(b)]);
    }
    base.truncate(3 * n_texels);
    base.shrink_to_fit();
    base
}

impl Level {
    /// The next mip level: half the texels each way, each the mean of its four.
    fn halved(&self) -> Self {
        let (c2, r2) = (self.cols.div_ceil(2), self.rows.div_ceil(2));
        let mut rgb = Vec::with_capacity(3 * r2 * c2);
        for r in 0..r2 {
            for c in 0..c2 {
                let mut acc = [0u32; 3];
                for (dr, dc) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    let rr = (2 * r + dr).min(self.rows - 1);
                    let cc = (2 * c + dc).min(self.cols - 1);
                    let t = self.texel(rr * self.cols + cc);
                    for k in 0..3 {
                        acc[k] += t[k] as u32;
                    }
                }
                rgb.extend(acc.map(|v| (v / 4) as u8));
            }
        }
        let texel_m = self.texel_m * 2.0;
        Self {
            texel_m,
            inv_texel_m: 1.0 / texel_m,
            cols: c2,
            rows: r2,
            rgb,
        }
    }
}

impl GroundTexture {
    /// Paint the ground of `map`.
    pub fn build(map: &RoadMap) -> Self {
        let (lo, hi) = map.bounds();
        let origin = Point2::new(lo.x - MARGIN_M, lo.y - MARGIN_M);
        let (w_m, h_m) = (hi.x - lo.x + 2.0 * MARGIN_M, hi.y - lo.y + 2.0 * MARGIN_M);
        // Bounded in area and in each side (a long thin map would otherwise ask for a
        // picture wider than tiny-skia draws).
        let texel = TEXEL_M
            .max((w_m * h_m / MAX_TEXELS).sqrt())
            .max(w_m.max(h_m) / MAX_SIDE_PX);
        let cols = (w_m / texel).ceil() as u32;
        let rows = (h_m / texel).ceil() as u32;
        let mut pix = Pixmap::new(cols, rows).expect("ground texture size is bounded");
        pix.fill(tiny_skia::Color::from_rgba8(
            GRASS[0], GRASS[1], GRASS[2], 255,
        ));
        // Rows grow with y here (no flip): texel (c, r) covers origin + (c, r) * texel.
        let to_px = |x: f64, y: f64| {
            (
                ((x - origin.x) / texel) as f32,
                ((y - origin.y) / texel) as f32,
            )
        };
        paint_road(&mut pix, map, &to_px, &lane_rgb, &|yellow| {
            if yellow {
                [222, 178, 36]
            } else {
                [232, 232, 228]
            }
        });
        let (cols, rows) = (cols as usize, rows as usize);
        let mut levels = vec![Level {
            texel_m: texel,
            inv_texel_m: 1.0 / texel,
            cols,
            rows,
            rgb: grainy_rgb(pix, cols),
        }];
        while levels.len() < LEVELS {
            let next = levels.last().unwrap().halved();
            levels.push(next);
        }
        let inv_texel2 = 1.0 / (levels[0].texel_m * levels[0].texel_m);
        Self {
            origin,
            levels,
            inv_texel2,
            grass: GRASS.map(|v| v as f32 / 255.0),
        }
    }

    /// Size of one texel at level 0, metres.
    pub fn texel_m(&self) -> f64 {
        self.levels[0].texel_m
    }

    /// Colour in [0, 1] at world (x, y), read from the level whose texel best matches a
    /// footprint of `footprint_m`.
    #[inline]
    pub fn sample(&self, x: f64, y: f64, footprint_m: f64) -> [f32; 3] {
        self.sample_sq(x, y, footprint_m * footprint_m)
    }

    /// As [`Self::sample`], from the squared footprint (saves the caller a square root).
    #[inline]
    pub fn sample_sq(&self, x: f64, y: f64, footprint2_m2: f64) -> [f32; 3] {
        // floor(log2(footprint / texel)) = floor(log2(ratio^2) / 2), from the float's
        // exponent bits: this runs once per pixel.
        let ratio2 = footprint2_m2 * self.inv_texel2;
        let level = if ratio2 < 4.0 {
            0
        } else {
            ((((ratio2.to_bits() >> 52) & 0x7ff) as usize - 1023) / 2).min(self.levels.len() - 1)
        };
        let l = &self.levels[level];
        let c = (x - self.origin.x) * l.inv_texel_m;
        let r = (y - self.origin.y) * l.inv_texel_m;
        if c < 0.0 || r < 0.0 || c >= l.cols as f64 || r >= l.rows as f64 {
            return self.grass;
        }
        let t = l.texel(r as usize * l.cols + c as usize);
        const S: f32 = 1.0 / 255.0;
        [t[0] as f32 * S, t[1] as f32 * S, t[2] as f32 * S]
    }

    /// Memory the texture holds, bytes.
    pub fn bytes(&self) -> usize {
        self.levels.iter().map(|l| l.rgb.len()).sum()
    }
}
/// Fill every lane (non-driving first, junction lanes on top) and every road-mark piece
/// into `pix`; `to_px` maps world metres to pixels. Shared by the map pictures and the
/// camera's ground texture, so both show the same road.
pub fn paint_road(
    pix: &mut Pixmap,
    map: &RoadMap,
    to_px: &dyn Fn(f64, f64) -> (f32, f32),
    lane_rgb: &dyn Fn(xodr::LaneType, bool) -> [u8; 3],
    mark_rgb: &dyn Fn(bool) -> [u8; 3],
) {
    let net = map.network();
    let junction_lanes: std::collections::HashSet<xodr::LaneId> = map
        .lanes()
        .iter()
        .filter(|l| l.in_junction())
        .map(|l| l.id)
        .collect();
    // Non-driving lanes first, so driving lanes (and junction overlaps) sit on top.
    let mut order: Vec<&xodr::Lane> = net.lanes().iter().collect();
    order.sort_by_key(|l| {
        (
            l.kind == xodr::LaneType::Driving,
            junction_lanes.contains(&l.id),
        )
    });
    for lane in order {
        let pts = lane.center.points();
        let tans = lane.center.tangents();
        if pts.len() < 2 {
            continue;
        }
        let half = |i: usize| {
            0.5 * lane
                .widths
                .get(i)
                .or(lane.widths.last())
                .copied()
                .unwrap_or(lane.width)
        };
        let edge = |i: usize, side: f32| {
            let (p, t) = (pts[i], tans[i]);
            to_px(
                (p.x - t.y * side * half(i)) as f64,
                (p.y + t.x * side * half(i)) as f64,
            )
        };
        // Up the left edge, back down the right one.
        let outline = (0..pts.len())
            .map(|i| edge(i, 1.0))
            .chain((0..pts.len()).rev().map(|i| edge(i, -1.0)));
        let rgb = lane_rgb(lane.kind, junction_lanes.contains(&lane.id));
        fill_polygon(pix, outline, &paint(rgb, 255));
    }
    for mark in net.road_marks() {
        for line in &mark.lines {
            let rgb = mark_rgb(line.color.eq_ignore_ascii_case("yellow"));
            let p = paint(rgb, 255);
            for quad in &line.pieces {
                fill_polygon(pix, quad.iter().map(|c| to_px(c.x as f64, c.y as f64)), &p);
            }
        }
    }
}

/// Fill the closed polygon through `corners` (pixels) with `paint`; fewer than three
/// corners draw nothing.
pub(crate) fn fill_polygon(
    pix: &mut Pixmap,
    corners: impl IntoIterator<Item = (f32, f32)>,
    paint: &Paint,
) {
    let mut pb = PathBuilder::new();
    for (k, (x, y)) in corners.into_iter().enumerate() {
        if k == 0 {
            pb.move_to(x, y)
        } else {
            pb.line_to(x, y)
        }
    }
    pb.close();
    if let Some(path) = pb.finish() {
        pix.fill_path(&path, paint, FillRule::Winding, Transform::identity(), None);
    }
}

/// An anti-aliased paint of `rgb` at `alpha`.
pub(crate) fn paint(rgb: [u8; 3], alpha: u8) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(rgb[0], rgb[1], rgb[2], alpha);
    p.anti_alias = true;
    p
}
