//! The paper's offline metrics (section "Metrics"), on predicted and target actions
//! `[throttle, brake, steer]` of consecutive frames:
//!
//! - MAE per control.
//! - Turn detection: P = {t : |pred steer| > 0.1}, G = {t : |target steer| > 0.1};
//!   precision |P and G| / |P|, recall |P and G| / |G|, F1 their harmonic mean.
//! - Turn onset delay: min P - min G, in frames.
//! - Lagged error for k: (1 / (n - k)) sum_t |pred_t - target_{t+k}| (per control).
//! - Smoothness: (1 / (n - 1)) sum_t |pred_{t+1} - pred_t| (per control).
//! - Per-direction MSE (all controls), directions from the target steer.
//! - Dataset-level R^2 per control: 1 - SS_res / SS_tot over the whole set (the seed
//!   found per-batch R^2 meaningless: contiguous batches have near-zero target variance).
//!
//! Undefined values (no predicted turns, no frames) are NaN, never a silent 0.

use crate::windows::Direction;

/// |steer| above this is a turn.
pub const TURN_THRESHOLD: f32 = 0.1;

/// An action: throttle, brake, steer.
pub type Act = [f32; 3];

/// Mean absolute error per control.
pub fn mae(pred: &[Act], target: &[Act]) -> [f64; 3] {
    per_control(pred.len(), |c| {
        pred.iter()
            .zip(target)
            .map(|(p, t)| (p[c] - t[c]).abs() as f64)
            .sum::<f64>()
            / pred.len() as f64
    })
}

fn per_control(n: usize, f: impl Fn(usize) -> f64) -> [f64; 3] {
    if n == 0 {
        [f64::NAN; 3]
    } else {
        [f(0), f(1), f(2)]
    }
}

/// Turn detection: (precision, recall, F1).
pub fn turn_detection(pred: &[Act], target: &[Act]) -> (f64, f64, f64) {
    let p: Vec<bool> = pred.iter().map(|a| a[2].abs() > TURN_THRESHOLD).collect();
    let g: Vec<bool> = target.iter().map(|a| a[2].abs() > TURN_THRESHOLD).collect();
    let both = p.iter().zip(&g).filter(|(a, b)| **a && **b).count() as f64;
    let (np, ng) = (
        p.iter().filter(|x| **x).count() as f64,
        g.iter().filter(|x| **x).count() as f64,
    );
    let precision = if np > 0.0 { both / np } else { f64::NAN };
    let recall = if ng > 0.0 { both / ng } else { f64::NAN };
    let f1 = if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        f64::NAN
    };
    (precision, recall, f1)
}

/// min P - min G in frames; None when either set is empty.
pub fn turn_onset_delay(pred: &[Act], target: &[Act]) -> Option<i64> {
    let first = |v: &[Act]| v.iter().position(|a| a[2].abs() > TURN_THRESHOLD);
    Some(first(pred)? as i64 - first(target)? as i64)
}

/// Error against the target `k` frames later, per control.
pub fn lagged_error(pred: &[Act], target: &[Act], k: usize) -> [f64; 3] {
    let n = pred.len().min(target.len());
    if n <= k {
        return [f64::NAN; 3];
    }
    per_control(n, |c| {
        (0..n - k)
            .map(|t| (pred[t][c] - target[t + k][c]).abs() as f64)
            .sum::<f64>()
            / (n - k) as f64
    })
}

/// Mean absolute frame-to-frame change, per control.
pub fn smoothness(pred: &[Act]) -> [f64; 3] {
    if pred.len() < 2 {
        return [f64::NAN; 3];
    }
    per_control(pred.len(), |c| {
        pred.windows(2)
            .map(|w| (w[1][c] - w[0][c]).abs() as f64)
            .sum::<f64>()
            / (pred.len() - 1) as f64
    })
}

/// MSE over all three controls, per direction of the target steer: [left, straight, right].
pub fn per_direction_mse(pred: &[Act], target: &[Act]) -> [f64; 3] {
    let mut sum = [0.0f64; 3];
    let mut n = [0usize; 3];
    for (p, t) in pred.iter().zip(target) {
        let d = Direction::of_steer(t[2]) as usize;
        sum[d] += (0..3).map(|c| ((p[c] - t[c]) as f64).powi(2)).sum::<f64>() / 3.0;
        n[d] += 1;
    }
    [0, 1, 2].map(|d| {
        if n[d] > 0 {
            sum[d] / n[d] as f64
        } else {
            f64::NAN
        }
    })
}

/// Dataset-level R^2 per control; NaN where the targets do not vary.
pub fn r2(pred: &[Act], target: &[Act]) -> [f64; 3] {
    per_control(pred.len(), |c| {
        let mean = target.iter().map(|t| t[c] as f64).sum::<f64>() / target.len() as f64;
        let ss_tot: f64 = target.iter().map(|t| (t[c] as f64 - mean).powi(2)).sum();
        let ss_res: f64 = pred
            .iter()
            .zip(target)
            .map(|(p, t)| ((p[c] - t[c]) as f64).powi(2))
            .sum();
        if ss_tot > 0.0 {
            1.0 - ss_res / ss_tot
        } else {
            f64::NAN
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steer(v: &[f32]) -> Vec<Act> {
        v.iter().map(|s| [0.5, 0.0, *s]).collect()
    }

    #[test]
    fn turn_detection_and_onset_on_a_known_sequence() {
        // Target turns at frames 2..=5; the prediction turns at 3..=6 (one frame late).
        let target = steer(&[0.0, 0.0, 0.3, 0.3, 0.3, 0.3, 0.0, 0.0]);
        let pred = steer(&[0.0, 0.0, 0.05, 0.3, 0.3, 0.3, 0.3, 0.0]);
        let (p, r, f1) = turn_detection(&pred, &target);
        assert_eq!((p, r), (0.75, 0.75));
        assert!((f1 - 0.75).abs() < 1e-12);
        assert_eq!(turn_onset_delay(&pred, &target), Some(1));
        assert!(
            turn_detection(&steer(&[0.0]), &steer(&[0.0])).0.is_nan(),
            "no predicted turn: precision undefined"
        );
        assert_eq!(turn_onset_delay(&steer(&[0.0]), &target), None);
    }

    #[test]
    fn lagged_error_shrinks_when_the_prediction_anticipates() {
        // The prediction equals the target shifted one frame earlier: pred_t = target_{t+1}.
        let target = steer(&[0.0, 0.1, 0.2, 0.3, 0.4]);
        let pred = steer(&[0.1, 0.2, 0.3, 0.4, 0.4]);
        assert_eq!(lagged_error(&pred, &target, 1)[2], 0.0);
        // k = 2: |0.1-0.2| + |0.2-0.3| + |0.3-0.4| over 3.
        assert!((lagged_error(&pred, &target, 2)[2] - 0.1).abs() < 1e-6);
        assert!(lagged_error(&pred, &target, 5)[2].is_nan());
    }

    #[test]
    fn mae_smoothness_mse_and_r2_by_hand() {
        let target: Vec<Act> = vec![[1.0, 0.0, -0.5], [0.0, 1.0, 0.0], [0.5, 0.0, 0.5]];
        let pred: Vec<Act> = vec![[0.5, 0.0, -0.5], [0.0, 0.5, 0.0], [0.5, 0.0, 0.25]];
        let m = mae(&pred, &target);
        assert!(
            (m[0] - 0.5 / 3.0).abs() < 1e-9
                && (m[1] - 0.5 / 3.0).abs() < 1e-9
                && (m[2] - 0.25 / 3.0).abs() < 1e-9
        );
        let s = smoothness(&pred);
        // Throttle 0.5 -> 0 -> 0.5: (0.5 + 0.5) / 2; steer -0.5 -> 0 -> 0.25: 0.75 / 2.
        assert!((s[0] - 0.5).abs() < 1e-9 && (s[2] - 0.375).abs() < 1e-9);
        // Left (frame 0): (0.25 + 0 + 0) / 3; straight (frame 1): 0.25 / 3; right: 0.0625 / 3.
        let d = per_direction_mse(&pred, &target);
        assert!(
            (d[0] - 0.25 / 3.0).abs() < 1e-9
                && (d[1] - 0.25 / 3.0).abs() < 1e-9
                && (d[2] - 0.0625 / 3.0).abs() < 1e-9
        );
        // Steer: mean 0, SS_tot 0.5, SS_res 0.0625 -> R^2 = 0.875.
        assert!((r2(&pred, &target)[2] - 0.875).abs() < 1e-9);
        assert!(
            r2(&[[0.0; 3]], &[[1.0; 3]])[0].is_nan(),
            "constant targets: undefined"
        );
    }
}
