//! A small triangle rasteriser with a depth buffer: enough for the flat-shaded boxes of
//! the roadside props. Vertices are in camera space (x right, y up, z forward, metres);
//! polygons are clipped at the near plane, projected with a pinhole model and filled
//! with perspective-correct depth.

/// Near clipping distance.
pub const NEAR_M: f64 = 0.05;

/// A colour buffer (RGB, row-major) with its depth buffer (camera z, metres).
pub struct Target<'a> {
    /// Image size, pixels per side.
    pub px: usize,
    /// Focal length, pixels.
    pub f_px: f64,
    /// Interleaved RGB.
    pub rgb: &'a mut [f32],
    /// Depth per pixel, metres.
    pub depth: &'a mut [f32],
    /// The pixels anyone reads; the others are left as they were.
    pub needed: &'a Needed,
}

/// The rows and columns of a picture that are read (all of them, or those a resize
/// samples); a pixel is drawn when both its row and its column are.
#[derive(Debug, Clone, PartialEq)]
pub struct Needed {
    /// Per row.
    pub rows: Vec<bool>,
    /// Per column.
    pub cols: Vec<bool>,
}

impl Needed {
    /// Every pixel of a `px` x `px` picture.
    pub fn all(px: usize) -> Self {
        Self {
            rows: vec![true; px],
            cols: vec![true; px],
        }
    }

    /// Whether every pixel is read.
    pub fn is_all(&self) -> bool {
        self.rows.iter().chain(&self.cols).all(|&r| r)
    }
}

impl Target<'_> {
    /// Pixel coordinates (x right, y down, continuous; pixel centres at +0.5) of a
    /// camera-space point in front of the camera.
    #[inline]
    pub fn project(&self, p: [f64; 3]) -> [f64; 2] {
        let c = 0.5 * self.px as f64;
        [c + self.f_px * p[0] / p[2], c - self.f_px * p[1] / p[2]]
    }

    /// Fill a convex quad (camera space, any winding) with one colour.
    pub fn fill_polygon(&mut self, poly: &[[f64; 3]; 4], rgb: [f32; 3]) {
        // On the stack: every face of every box drawn comes through here.
        let (clipped, n) = clip_near(poly);
        if n < 3 {
            return;
        }
        let screen = clipped.map(|p| {
            let [x, y] = self.project(p);
            [x, y, p[2]]
        });
        for k in 1..n - 1 {
            self.fill_triangle([screen[0], screen[k], screen[k + 1]], rgb);
        }
    }

    /// Fill a screen-space triangle (x, y in pixels, z = camera depth); a pixel is
    /// covered when its centre is inside (edges shared by two triangles go to one).
    pub fn fill_triangle(&mut self, v: [[f64; 3]; 3], rgb: [f32; 3]) {
        let area = edge(&v[0], &v[1], &v[2]);
        if area.abs() < 1e-12 {
            return;
        }
        let Some(([c0, c1], [r0, r1])) = pixel_box(&v, self.px) else {
            return;
        };
        let inv_z = [1.0 / v[0][2], 1.0 / v[1][2], 1.0 / v[2][2]];
        // No pixel of the triangle is nearer than its nearest vertex: a pixel already
        // that near is occluded without computing its depth (props are drawn nearest
        // first, so most occluded pixels stop here).
        let nearest = v[0][2].min(v[1][2]).min(v[2][2]) as f32;
        let sign = area.signum();
        // Top-left-style tie break: an edge owns the pixels exactly on it only on one side.
        let owns = |a: &[f64; 3], b: &[f64; 3]| {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            (dy * sign > 0.0) || (dy == 0.0 && dx * sign < 0.0)
        };
        let own = [owns(&v[1], &v[2]), owns(&v[2], &v[0]), owns(&v[0], &v[1])];
        let edges = [(&v[1], &v[2]), (&v[2], &v[0]), (&v[0], &v[1])];
        for r in r0..=r1 {
            if !self.needed.rows[r] {
                continue;
            }
            let y = r as f64 + 0.5;
            let Some((span0, span1)) = row_span(&edges, sign, y, [c0, c1]) else {
                continue;
            };
            for c in span0..=span1 {
                let i = r * self.px + c;
                if nearest >= self.depth[i] || !self.needed.cols[c] {
                    continue;
                }
                let p = [c as f64 + 0.5, y, 0.0];
                let w = [
                    edge(&v[1], &v[2], &p) * sign,
                    edge(&v[2], &v[0], &p) * sign,
                    edge(&v[0], &v[1], &p) * sign,
                ];
                if (0..3).any(|k| w[k] < 0.0 || (w[k] == 0.0 && !own[k])) {
                    continue;
                }
                let total = w[0] + w[1] + w[2];
                let z = (total / (w[0] * inv_z[0] + w[1] * inv_z[1] + w[2] * inv_z[2])) as f32;
                if z < self.depth[i] {
                    self.depth[i] = z;
                    self.rgb[3 * i..3 * i + 3].copy_from_slice(&rgb);
                }
            }
        }
    }
}

/// The first and last pixel column and row whose centres the triangle's bounding box may
/// hold, clipped to the `px`-wide image; None when the box misses it.
#[inline]
fn pixel_box(v: &[[f64; 3]; 3], px: usize) -> Option<([usize; 2], [usize; 2])> {
    let n = px as f64;
    let low = |k: usize| {
        v.iter()
            .map(|p| p[k])
            .fold(f64::INFINITY, f64::min)
            .max(0.0)
    };
    let high = |k: usize| {
        v.iter()
            .map(|p| p[k])
            .fold(f64::NEG_INFINITY, f64::max)
            .min(n)
    };
    let (min_x, max_x, min_y, max_y) = (low(0), high(0), low(1), high(1));
    if min_x >= max_x || min_y >= max_y {
        return None;
    }
    let cols = [
        ceil(min_x - 0.5) as usize,
        (floor(max_x - 0.5) as usize).min(px - 1),
    ];
    let rows = [
        ceil(min_y - 0.5) as usize,
        (floor(max_y - 0.5) as usize).min(px - 1),
    ];
    Some((cols, rows))
}

/// The candidate columns of the row at height `y`, within `cols`. Edge k's (sign-adjusted)
/// function along a row is w = a_k + b_k * x: the candidates are where all three can be
/// at least 0, widened by a pixel so the exact per-pixel test decides every pixel that
/// could be inside. None when no column can be.
#[inline]
fn row_span(
    edges: &[(&[f64; 3], &[f64; 3]); 3],
    sign: f64,
    y: f64,
    cols: [usize; 2],
) -> Option<(usize, usize)> {
    let (mut lo, mut hi) = (cols[0] as f64, cols[1] as f64);
    for &(a, b) in edges {
        let slope = -(b[1] - a[1]) * sign;
        let at0 = ((b[0] - a[0]) * (y - a[1]) + (b[1] - a[1]) * a[0]) * sign;
        if slope > 0.0 {
            lo = lo.max(floor(-at0 / slope - 0.5) - 1.0);
        } else if slope < 0.0 {
            hi = hi.min(ceil(-at0 / slope - 0.5) + 1.0);
        } else if at0 < 0.0 {
            hi = -1.0;
        }
    }
    if hi < lo || hi < 0.0 {
        return None;
    }
    Some((
        (lo.max(0.0) as usize).max(cols[0]),
        (hi as usize).min(cols[1]),
    ))
}

#[inline]
fn edge(a: &[f64; 3], b: &[f64; 3], p: &[f64; 3]) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Sutherland–Hodgman against z >= NEAR_M: a quad clipped by one plane keeps at most
/// five vertices (the first `n` of the array; the others are never drawn).
fn clip_near(poly: &[[f64; 3]; 4]) -> ([[f64; 3]; 5], usize) {
    let mut out = [[0.0, 0.0, NEAR_M]; 5];
    let mut n = 0;
    for i in 0..4 {
        let (a, b) = (poly[i], poly[(i + 1) % 4]);
        let (ina, inb) = (a[2] >= NEAR_M, b[2] >= NEAR_M);
        if ina {
            out[n] = a;
            n += 1;
        }
        if ina != inb {
            let t = (NEAR_M - a[2]) / (b[2] - a[2]);
            out[n] = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), NEAR_M];
            n += 1;
        }
    }
    (out, n)
}

/// `x.floor()`, without the libm call it is on x86-64's baseline (no rounding
/// instruction before SSE4.1): the same value for every finite x, up to the sign of a
/// zero, which no caller can see (they add or subtract 1, compare, or cast to an index).
#[inline(always)]
fn floor(x: f64) -> f64 {
    // Beyond 2^52 every f64 is an integer already.
    if x.abs() < 4_503_599_627_370_496.0 {
        let t = x as i64 as f64;
        if t > x { t - 1.0 } else { t }
    } else {
        x.floor()
    }
}

/// `x.ceil()`, as [`floor`].
#[inline(always)]
fn ceil(x: f64) -> f64 {
    if x.abs() < 4_503_599_627_370_496.0 {
        let t = x as i64 as f64;
        if t < x { t + 1.0 } else { t }
    } else {
        x.ceil()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn target(px: usize) -> (Vec<f32>, Vec<f32>) {
        (vec![0.0; px * px * 3], vec![f32::INFINITY; px * px])
    }

    #[test]
    fn a_square_facing_the_camera_covers_the_pixels_its_projection_covers() {
        // 10 px image, f = 5 px: a 2 m square at 5 m spans x, y in [-1, 1] m -> 2 px
        // around the centre, i.e. pixels 4 and 5 in each direction.
        let (mut rgb, mut depth) = target(10);
        let mut t = Target {
            px: 10,
            f_px: 5.0,
            rgb: &mut rgb,
            depth: &mut depth,
            needed: &Needed::all(10),
        };
        let sq = [
            [-1.0, -1.0, 5.0],
            [1.0, -1.0, 5.0],
            [1.0, 1.0, 5.0],
            [-1.0, 1.0, 5.0],
        ];
        t.fill_polygon(&sq, [1.0, 0.0, 0.0]);
        let covered: Vec<usize> = (0..100).filter(|&i| depth[i].is_finite()).collect();
        assert_eq!(covered, vec![44, 45, 54, 55]);
        assert!((depth[44] - 5.0).abs() < 1e-5);
        assert_eq!(&rgb[3 * 44..3 * 44 + 3], &[1.0, 0.0, 0.0]);
    }

    #[test]
    fn nearer_polygon_wins_whatever_the_order_and_shared_edges_are_drawn_once() {
        let (mut rgb, mut depth) = target(16);
        let mut t = Target {
            px: 16,
            f_px: 8.0,
            rgb: &mut rgb,
            depth: &mut depth,
            needed: &Needed::all(16),
        };
        let quad = |z: f64| {
            [
                [-2.0, -2.0, z],
                [2.0, -2.0, z],
                [2.0, 2.0, z],
                [-2.0, 2.0, z],
            ]
        };
        t.fill_polygon(&quad(4.0), [0.0, 1.0, 0.0]);
        t.fill_polygon(&quad(8.0), [0.0, 0.0, 1.0]);
        let centre = 8 * 16 + 8;
        assert_eq!(rgb[3 * centre + 1], 1.0);
        assert_eq!(depth[centre], 4.0);
        // Two triangles sharing a diagonal partition the pixels: none twice, none missed.
        let count = |tri: [[f64; 3]; 3]| {
            let (mut rgb, mut depth) = target(16);
            let mut t = Target {
                px: 16,
                f_px: 8.0,
                rgb: &mut rgb,
                depth: &mut depth,
                needed: &Needed::all(16),
            };
            t.fill_triangle(tri, [1.0, 0.0, 0.0]);
            depth.iter().filter(|z| z.is_finite()).count()
        };
        let (a, b, c, d) = (
            [0.0, 0.0, 1.0],
            [16.0, 0.0, 1.0],
            [16.0, 16.0, 1.0],
            [0.0, 16.0, 1.0],
        );
        assert_eq!(count([a, b, c]) + count([a, c, d]), 256);
        assert_eq!(count([c, b, a]) + count([a, c, d]), 256); // winding does not matter
    }

    #[test]
    fn polygons_crossing_the_near_plane_are_clipped_not_dropped() {
        let (mut rgb, mut depth) = target(20);
        let mut t = Target {
            px: 20,
            f_px: 10.0,
            rgb: &mut rgb,
            depth: &mut depth,
            needed: &Needed::all(20),
        };
        // A floor-like quad from behind the camera to 10 m ahead, 1 m below.
        let floor = [
            [-1.0, -1.0, -2.0],
            [1.0, -1.0, -2.0],
            [1.0, -1.0, 10.0],
            [-1.0, -1.0, 10.0],
        ];
        t.fill_polygon(&floor, [1.0, 1.0, 1.0]);
        assert!(depth.iter().any(|z| z.is_finite()));
        assert!(
            depth
                .iter()
                .filter(|z| z.is_finite())
                .all(|&z| z >= NEAR_M as f32 - 1e-6)
        );
        // Nothing above the horizon row (a floor below the camera).
        assert!(depth[..10 * 20].iter().all(|z| z.is_infinite()));
    }

    #[test]
    fn floor_and_ceil_are_libms_for_every_value_a_triangle_can_give() {
        let mut values = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            223.5,
            224.0,
            -1e-300,
            1e-300,
            2.5e15,
            4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            -4_503_599_627_370_497.0,
            9.3e18,
            -9.3e18,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut x = 0.123_456_789f64;
        for k in 0..20_000 {
            // Spread over the picture's scale and well beyond it, both signs.
            x = (x * 3.987_654_321 + 0.1).fract();
            values.push((x - 0.5) * 10f64.powi(k % 8));
            values.push((x * 448.0).round() * 0.5); // exact halves and integers
        }
        for &v in &values {
            assert_eq!(floor(v), v.floor(), "floor({v})");
            assert_eq!(ceil(v), v.ceil(), "ceil({v})");
            assert_eq!(floor(v) as usize, v.floor() as usize, "floor({v}) as usize");
            assert_eq!(ceil(v) as usize, v.ceil() as usize, "ceil({v}) as usize");
        }
        assert!(floor(f64::NAN).is_nan() && ceil(f64::NAN).is_nan());
    }

    #[test]
    fn a_mask_draws_its_pixels_as_the_full_picture_does_and_leaves_the_rest() {
        let tri = [[1.3, 2.2, 4.0], [14.1, 5.7, 6.0], [6.6, 15.2, 9.0]];
        let draw = |needed: &Needed| {
            let (mut rgb, mut depth) = target(16);
            let mut t = Target {
                px: 16,
                f_px: 8.0,
                rgb: &mut rgb,
                depth: &mut depth,
                needed,
            };
            t.fill_triangle(tri, [0.2, 0.4, 0.6]);
            depth
        };
        let full = draw(&Needed::all(16));
        let mask = Needed {
            rows: (0..16).map(|r| r % 3 != 0).collect(),
            cols: (0..16).map(|c| c % 2 == 0).collect(),
        };
        let part = draw(&mask);
        for i in 0..16 * 16 {
            let (r, c) = (i / 16, i % 16);
            if mask.rows[r] && mask.cols[c] {
                assert_eq!(part[i].to_bits(), full[i].to_bits(), "pixel {i}");
            } else {
                assert!(part[i].is_infinite(), "pixel {i} drawn outside the mask");
            }
        }
        assert!(full.iter().filter(|z| z.is_finite()).count() > 40);
    }
}
