//! The contract's encoders (the paper's, exactly): pure functions from simulator
//! quantities to the arrays a policy receives; every sign conversion goes through
//! [`super::frame`].

use super::frame as contract;
use super::{
    BEV_CELLS, BEV_X_MAX_M, BEV_Y_HALF_M, COMMAND_LOOKAHEAD_M, Command, TELEMETRY_FEATURES,
};
use crate::geom::{Point2, Pose2, Vector2};
use crate::world::map::RouteWalk;

/// The command a route walk implies: the branch of the fork the vehicle is inside (until
/// it leaves the junction), else the branch the route takes at the next fork within
/// [`COMMAND_LOOKAHEAD_M`], else follow-lane.
pub fn command(walk: &RouteWalk) -> Command {
    if let Some(m) = walk.inside_branch {
        return Command::at_fork(m);
    }
    match walk.first_fork {
        Some(f) if f.ahead_m <= COMMAND_LOOKAHEAD_M => Command::at_fork(f.maneuver),
        _ => Command::FollowLane,
    }
}

/// The paper's telemetry: (tanh(|v|/20), tanh(3.6|v|/72), tanh(|a|/5), tanh(v_f/20),
/// tanh(v_l/20)) with v_l positive to the RIGHT (the contract's frame).
pub fn telemetry(
    velocity_mps: &Vector2,
    acceleration_mps2: &Vector2,
    heading_rad: f64,
) -> [f32; TELEMETRY_FEATURES] {
    let speed = velocity_mps.norm();
    let (c, s) = (heading_rad.cos(), heading_rad.sin());
    let v_forward = velocity_mps.x * c + velocity_mps.y * s;
    let v_left = -velocity_mps.x * s + velocity_mps.y * c;
    let v_right = contract::lateral_to_contract(v_left);
    [
        (speed / 20.0).tanh() as f32,
        (3.6 * speed / 72.0).tanh() as f32,
        (acceleration_mps2.norm() / 5.0).tanh() as f32,
        (v_forward / 20.0).tanh() as f32,
        (v_right / 20.0).tanh() as f32,
    ]
}

/// The paper's waypoint encoding in the contract's ego frame (x forward, y right):
/// (x/d, y/d, min(d, 50)/50), and (1, 0, 0) where d < 1 mm.
pub fn encode_waypoints(ego: &Pose2, waypoints: &[Point2]) -> Vec<[f32; 3]> {
    waypoints
        .iter()
        .map(|w| {
            let [x, y] = contract::world_to_ego(ego, w);
            let d = (x * x + y * y).sqrt();
            if d < 1e-3 {
                [1.0, 0.0, 0.0]
            } else {
                [(x / d) as f32, (y / d) as f32, (d.min(50.0) / 50.0) as f32]
            }
        })
        .collect()
}

/// The paper's LiDAR BEV: count points with 0 < x < 30 m and |y| < 10 m into 64x64 bins
/// (row = x bin, row 0 nearest; column = y bin, column 0 at y = -10 m), then divide by
/// (max bin + 1e-6). Points are (x forward, y right, z up) in the sensor frame; ground
/// returns count. Row-major, `BEV_CELLS * BEV_CELLS` values.
pub fn lidar_bev(points_sensor: &[[f32; 3]]) -> Vec<f32> {
    let n = BEV_CELLS;
    let mut counts = vec![0u32; n * n];
    let (dx, dy) = (BEV_X_MAX_M / n as f64, 2.0 * BEV_Y_HALF_M / n as f64);
    for p in points_sensor {
        let (x, y) = (p[0] as f64, p[1] as f64);
        if !(x > 0.0 && x < BEV_X_MAX_M && y.abs() < BEV_Y_HALF_M) {
            continue;
        }
        let row = ((x / dx) as usize).min(n - 1);
        let col = (((y + BEV_Y_HALF_M) / dy) as usize).min(n - 1);
        counts[row * n + col] += 1;
    }
    let max = counts.iter().copied().max().unwrap_or(0) as f64;
    counts
        .iter()
        .map(|&c| (c as f64 / (max + 1e-6)) as f32)
        .collect()
}

/// Bilinear resize of an interleaved RGB image (values in [0, 1]) with half-pixel
/// centres, as OpenCV's INTER_LINEAR and TensorFlow 2's `tf.image.resize` do.
pub fn resize_bilinear(src: &[f32], src_px: usize, dst_px: usize) -> Vec<f32> {
    assert_eq!(
        src.len(),
        src_px * src_px * 3,
        "image is not {src_px}x{src_px}x3"
    );
    let mut out = vec![0.0f32; dst_px * dst_px * 3];
    // Rows and columns sample the same source positions: compute them once.
    let taps = resize_taps(src_px, dst_px);
    for (r, &(r0, r1, fr)) in taps.iter().enumerate() {
        let (top, bottom) = (&src[r0 * src_px * 3..], &src[r1 * src_px * 3..]);
        let row = &mut out[r * dst_px * 3..(r + 1) * dst_px * 3];
        for (c, &(c0, c1, fc)) in taps.iter().enumerate() {
            for ch in 0..3 {
                let t = top[c0 * 3 + ch] * (1.0 - fc) + top[c1 * 3 + ch] * fc;
                let b = bottom[c0 * 3 + ch] * (1.0 - fc) + bottom[c1 * 3 + ch] * fc;
                row[c * 3 + ch] = t * (1.0 - fr) + b * fr;
            }
        }
    }
    out
}

/// The source rows (and columns) each output row of [`resize_bilinear`] blends, with the
/// second one's weight.
fn resize_taps(src_px: usize, dst_px: usize) -> Vec<(usize, usize, f32)> {
    let scale = src_px as f64 / dst_px as f64;
    (0..dst_px)
        .map(|d| {
            let v = ((d as f64 + 0.5) * scale - 0.5).clamp(0.0, (src_px - 1) as f64);
            let i = (v.floor() as usize).min(src_px - 1);
            let j = (i + 1).min(src_px - 1);
            (i, j, (v - i as f64) as f32)
        })
        .collect()
}

/// Which source rows (the same for columns) [`resize_bilinear`] gives a non-zero weight:
/// the only ones its result depends on, as long as the others hold finite values (a
/// weight of zero times a finite value adds exactly nothing). 164 of 224 for 224 -> 96.
pub fn resize_support(src_px: usize, dst_px: usize) -> Vec<bool> {
    let mut read = vec![false; src_px];
    for (i, j, f) in resize_taps(src_px, dst_px) {
        read[i] = read[i] || f < 1.0;
        read[j] = read[j] || f > 0.0;
    }
    read
}

/// The last K frames of one input, oldest first, readable as one slice without a copy:
/// each frame is written twice, at slot j and slot j + K of a 2K-frame buffer, so the last
/// K frames always lie side by side (a step copies the new frame twice instead of all K).
/// After a reset the first frame fills the history, as the paper's deployment loop does.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameRing {
    k: usize,
    frame_len: usize,
    buf: Vec<f32>,
    /// The slot the next frame goes to (and the window's first slot).
    next: usize,
    empty: bool,
}

impl FrameRing {
    /// An empty history of `k` frames.
    pub fn new(k: usize) -> Self {
        assert!(k > 0, "history needs at least one frame");
        Self {
            k,
            frame_len: 0,
            buf: Vec::new(),
            next: 0,
            empty: true,
        }
    }

    /// A history holding exactly `window` (`k` frames, oldest first), as a hand-made
    /// observation or a replay has it.
    pub fn from_window(k: usize, window: Vec<f32>) -> Self {
        assert!(
            k > 0 && window.len().is_multiple_of(k),
            "k frames of equal length"
        );
        let frame_len = window.len() / k;
        let mut buf = window;
        buf.resize(2 * k * frame_len, 0.0);
        Self {
            k,
            frame_len,
            buf,
            next: 0,
            empty: frame_len == 0,
        }
    }

    /// Forget every frame (a new episode or an intervention).
    pub fn reset(&mut self) {
        self.empty = true;
    }

    /// Whether no frame was pushed since the last reset.
    pub fn is_empty(&self) -> bool {
        self.empty
    }

    /// Add the newest frame; the first after a reset fills the whole history.
    pub fn push(&mut self, frame: &[f32]) {
        let (k, n) = (self.k, frame.len());
        if self.empty {
            self.frame_len = n;
            self.buf.resize(2 * k * n, 0.0);
            for slot in self.buf[..k * n].chunks_exact_mut(n.max(1)) {
                slot.copy_from_slice(frame);
            }
            self.next = 0;
            self.empty = false;
            return;
        }
        assert_eq!(n, self.frame_len, "every frame of one input has one length");
        let j = self.next;
        self.buf[j * n..(j + 1) * n].copy_from_slice(frame);
        self.buf[(j + k) * n..(j + k + 1) * n].copy_from_slice(frame);
        self.next = (j + 1) % k;
    }

    /// The K frames, oldest first, flattened; empty before the first push.
    pub fn window(&self) -> &[f32] {
        if self.empty {
            return &[];
        }
        let n = self.frame_len;
        &self.buf[self.next * n..(self.next + self.k) * n]
    }
}

/// Reads as its window: `ring.len()`, `ring[..]`, `ring.iter()` see the K frames.
impl std::ops::Deref for FrameRing {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        self.window()
    }
}

#[cfg(test)]
mod tests {
    use super::super::HISTORY_K;
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn close(a: f32, b: f64) -> bool {
        (a as f64 - b).abs() < 1e-6
    }

    #[test]
    fn telemetry_matches_hand_computed_values() {
        // Facing north at 10 m/s, sliding 2 m/s east (to the vehicle's RIGHT), 3 m/s^2.
        let v = Vector2::new(2.0, 10.0);
        let t = telemetry(&v, &Vector2::new(0.0, 3.0), FRAC_PI_2);
        let speed = 104f64.sqrt();
        assert!(close(t[0], (speed / 20.0).tanh()));
        assert!(
            close(t[1], t[0] as f64),
            "3.6/72 = 1/20: the first two are equal"
        );
        assert!(close(t[2], (3.0f64 / 5.0).tanh()));
        assert!(close(t[3], (10.0f64 / 20.0).tanh()));
        assert!(
            close(t[4], (2.0f64 / 20.0).tanh()),
            "lateral speed to the right is positive"
        );
        let left = telemetry(&Vector2::new(-2.0, 10.0), &Vector2::zeros(), FRAC_PI_2);
        assert!(left[4] < 0.0);
    }

    #[test]
    fn waypoints_in_the_contract_ego_frame() {
        let ego = Pose2::new(0.0, 0.0, 0.0); // facing east
        let w = encode_waypoints(
            &ego,
            &[
                Point2::new(3.0, -4.0),
                Point2::new(0.0, 0.0),
                Point2::new(0.0, 80.0),
            ],
        );
        // 3 m ahead, 4 m to the right (south): (0.6, 0.8, 5/50).
        assert!(
            close(w[0][0], 0.6) && close(w[0][1], 0.8) && close(w[0][2], 0.1),
            "{:?}",
            w[0]
        );
        assert_eq!(w[1], [1.0, 0.0, 0.0], "d -> 0 gives (1, 0, 0)");
        // 80 m to the left: (0, -1, 1) (distance capped at 50 m).
        assert!(
            close(w[2][0], 0.0) && close(w[2][1], -1.0) && close(w[2][2], 1.0),
            "{:?}",
            w[2]
        );
    }

    #[test]
    fn bev_bins_and_normalises() {
        let pts = [
            [0.1, -9.9, 0.0],  // row 0, col 0
            [0.2, -9.8, -2.4], // row 0, col 0 again (ground returns count)
            [29.9, 9.9, 0.0],  // row 63, col 63
            [15.0, 0.0, 1.0],  // row 32, col 32
            [30.0, 0.0, 0.0],  // x not < 30: dropped
            [-1.0, 0.0, 0.0],  // behind: dropped
            [5.0, 10.0, 0.0],  // |y| not < 10: dropped
        ];
        let bev = lidar_bev(&pts);
        assert_eq!(bev.len(), 64 * 64);
        let at = |r: usize, c: usize| bev[r * 64 + c];
        assert!(close(at(0, 0), 2.0 / (2.0 + 1e-6)));
        assert!(close(at(63, 63), 1.0 / (2.0 + 1e-6)));
        assert!(close(at(32, 32), 1.0 / (2.0 + 1e-6)));
        assert_eq!(bev.iter().filter(|&&v| v > 0.0).count(), 3);
        assert!(lidar_bev(&[]).iter().all(|&v| v == 0.0));
    }

    #[test]
    fn bilinear_resize_matches_half_pixel_centres() {
        // 4x4 -> 2x2 of a horizontal ramp 0, 1, 2, 3: output pixel 0 samples x = 0.5
        // (between 0 and 1), pixel 1 samples x = 2.5.
        let mut src = Vec::new();
        for _r in 0..4 {
            for c in 0..4 {
                src.extend([c as f32, 0.0, 1.0]);
            }
        }
        let out = resize_bilinear(&src, 4, 2);
        assert!(close(out[0], 0.5) && close(out[3], 2.5), "{out:?}");
        assert!(close(out[1], 0.0) && close(out[2], 1.0));
        // 224 -> 96 keeps a constant image constant.
        let flat = vec![0.25f32; 224 * 224 * 3];
        assert!(
            resize_bilinear(&flat, 224, 96)
                .iter()
                .all(|&v| close(v, 0.25))
        );
    }

    #[test]
    fn a_resize_reads_only_its_support() {
        // 4 -> 2: positions 0.5 and 2.5 blend rows 0+1 and 2+3.
        assert_eq!(resize_support(4, 2), [true; 4]);
        // 3 -> 1: position 1.0 exactly, row 2 gets weight 0.
        assert_eq!(resize_support(3, 1), [false, true, false]);
        let support = resize_support(224, 96);
        assert_eq!(support.iter().filter(|&&r| r).count(), 164);
        // Whatever finite values the other pixels hold, the result is the same bits.
        let picture: Vec<f32> = (0..224 * 224 * 3)
            .map(|i| (i % 251) as f32 / 250.0)
            .collect();
        let mut scrambled = picture.clone();
        for r in 0..224 {
            for c in 0..224 {
                if !(support[r] && support[c]) {
                    scrambled[3 * (r * 224 + c)..][..3].copy_from_slice(&[7.0, -3.0, 1e30]);
                }
            }
        }
        let bits = |v: Vec<f32>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(resize_bilinear(&picture, 224, 96)),
            bits(resize_bilinear(&scrambled, 224, 96))
        );
    }

    #[test]
    fn history_pads_by_repetition_after_reset_and_slides_without_a_copy() {
        let mut h = FrameRing::new(HISTORY_K);
        assert!(h.is_empty() && h.window().is_empty());
        h.push(&[7.0, 70.0]);
        assert_eq!(h.window(), [7.0, 70.0].repeat(5));
        h.push(&[8.0, 80.0]);
        h.push(&[9.0, 90.0]);
        assert_eq!(
            h.window(),
            [7.0, 70.0, 7.0, 70.0, 7.0, 70.0, 8.0, 80.0, 9.0, 90.0]
        );
        // Around the ring more than once: always the last five, oldest first.
        for f in 10..23 {
            h.push(&[f as f32, 10.0 * f as f32]);
        }
        let want: Vec<f32> = (18..23).flat_map(|f| [f as f32, 10.0 * f as f32]).collect();
        assert_eq!(h.window(), want);
        h.reset();
        assert!(h.window().is_empty());
        h.push(&[1.0, 10.0]);
        assert_eq!(h.window(), [1.0, 10.0].repeat(5));
        let hand = FrameRing::from_window(2, vec![1.0, 2.0, 3.0, 4.0]);
        assert_eq!(hand.window(), [1.0, 2.0, 3.0, 4.0]);
    }
}
