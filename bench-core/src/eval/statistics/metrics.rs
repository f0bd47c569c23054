//! Metrics of one episode, and intervals over many (docs/evaluation.md). Exact definitions:
//!
//! - route completion: route length progressed / route length, in [0, 1].
//! - km driven: distance the vehicle centre travelled, km.
//! - collisions/km, off-road events/km, interventions/km: counts over km driven. A
//!   collision is a contact start with a static prop (vehicle collisions, with traffic,
//!   have their own count and per-km rate); an off-road event is a transition
//!   of the vehicle centre out of the driving lanes; an intervention is the simulated
//!   safety driver putting the car back on the route.
//! - autonomy (PilotNet): 1 - interventions x 6 s / elapsed s, floored at 0.
//! - driving score (CARLA Leaderboard style): route completion x 0.65^collisions with
//!   static objects x 0.60^collisions with vehicles.
//! - recovery success and time-to-recover: see [`crate::eval::run::runner`].
//!
//! Classical intervals (all two-sided, 95 %, from statrs): Wilson score for rates,
//! Student t for means, exact Poisson (Garwood) for per-km counts. Headline intervals
//! resample clusters ([`super::bootstrap`]); [`super::summary`] says which applies where.

use statrs::distribution::{ChiSquared, ContinuousCDF, Normal, StudentsT};

/// Confidence level of every interval the suite reports.
pub const CONFIDENCE: f64 = 0.95;
/// PilotNet's cost of one intervention, seconds.
pub const INTERVENTION_COST_S: f64 = 6.0;
/// CARLA Leaderboard's penalty factor per collision with a static object.
pub const STATIC_COLLISION_PENALTY: f64 = 0.65;
/// CARLA Leaderboard's penalty factor per collision with a vehicle.
pub const VEHICLE_COLLISION_PENALTY: f64 = 0.60;

/// An estimate with its interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The point estimate.
    pub value: f64,
    /// The interval's lower end (NaN where there is none).
    pub lo: f64,
    /// The interval's upper end (NaN where there is none).
    pub hi: f64,
}

/// Wilson score interval for `successes` of `trials`. NaN for no trials.
pub fn wilson(successes: u64, trials: u64, confidence: f64) -> Estimate {
    wilson_of(successes as f64 / trials as f64, trials as f64, confidence)
}

/// Wilson score interval of a share `p` observed over `n` units (`n` may be any positive
/// count: the fallback over clusters uses a mean fraction as `p`). NaN for `n` = 0.
pub fn wilson_of(p: f64, n: f64, confidence: f64) -> Estimate {
    if n.is_nan() || n <= 0.0 || p.is_nan() {
        return Estimate {
            value: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    let z = Normal::standard().inverse_cdf(0.5 + 0.5 * confidence);
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    Estimate {
        value: p,
        lo: (centre - half).max(0.0),
        hi: (centre + half).min(1.0),
    }
}

/// Mean of `values` with a Student t interval (n - 1 degrees of freedom). A single
/// value has no spread to estimate: its interval is NaN.
pub fn t_interval(values: &[f64], confidence: f64) -> Estimate {
    let n = values.len();
    if n == 0 {
        return Estimate {
            value: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return Estimate {
            value: mean,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let t = StudentsT::new(0.0, 1.0, (n - 1) as f64)
        .expect("n > 1 degrees of freedom")
        .inverse_cdf(0.5 + 0.5 * confidence);
    let half = t * (var / n as f64).sqrt();
    Estimate {
        value: mean,
        lo: mean - half,
        hi: mean + half,
    }
}

/// A Poisson count over an exposure (here km) with Garwood's exact interval:
/// [chi2(a/2; 2k) / 2, chi2(1 - a/2; 2k + 2) / 2] / exposure. NaN without exposure.
pub fn garwood(count: u64, exposure: f64, confidence: f64) -> Estimate {
    if exposure <= 0.0 {
        return Estimate {
            value: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    let alpha = 1.0 - confidence;
    let k = count as f64;
    let lo = if count == 0 {
        0.0
    } else {
        ChiSquared::new(2.0 * k)
            .expect("k > 0")
            .inverse_cdf(alpha / 2.0)
            / 2.0
    };
    let hi = ChiSquared::new(2.0 * k + 2.0)
        .expect("positive")
        .inverse_cdf(1.0 - alpha / 2.0)
        / 2.0;
    Estimate {
        value: k / exposure,
        lo: lo / exposure,
        hi: hi / exposure,
    }
}

/// Counts per km; 0 when nothing was driven and nothing happened, NaN when events
/// happened without driving (a rate is undefined there, and must not read as zero).
pub fn per_km(count: u64, km: f64) -> f64 {
    if km > 0.0 {
        count as f64 / km
    } else if count == 0 {
        0.0
    } else {
        f64::NAN
    }
}

/// PilotNet's autonomy: 1 - interventions x 6 s / elapsed, floored at 0.
pub fn autonomy(interventions: u64, elapsed_s: f64) -> f64 {
    if elapsed_s <= 0.0 {
        return if interventions == 0 { 1.0 } else { 0.0 };
    }
    (1.0 - interventions as f64 * INTERVENTION_COST_S / elapsed_s).max(0.0)
}

/// CARLA-Leaderboard-style driving score: completion x 0.65^static collisions x
/// 0.60^vehicle collisions.
pub fn driving_score(
    route_completion: f64,
    static_collisions: u64,
    vehicle_collisions: u64,
) -> f64 {
    let pow = |f: f64, n: u64| f.powi(n.min(i32::MAX as u64) as i32);
    route_completion
        * pow(STATIC_COLLISION_PENALTY, static_collisions)
        * pow(VEHICLE_COLLISION_PENALTY, vehicle_collisions)
}

/// Median of finite values (mean of the middle two for an even count); NaN if none.
pub fn median(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn wilson_matches_the_textbook_case() {
        // 8 of 10 at 95 %: the Wilson interval is [0.4902, 0.9433].
        let e = wilson(8, 10, 0.95);
        assert!(close(e.value, 0.8, 1e-12));
        assert!(
            close(e.lo, 0.4902, 1e-4) && close(e.hi, 0.9433, 1e-4),
            "{e:?}"
        );
        // All successes: the upper end is 1, the lower end n / (n + z^2).
        let all = wilson(20, 20, 0.95);
        assert!(
            close(all.hi, 1.0, 1e-12) && close(all.lo, 20.0 / (20.0 + 1.959964f64.powi(2)), 1e-5)
        );
        assert!(wilson(0, 0, 0.95).value.is_nan());
    }

    #[test]
    fn student_t_interval_of_a_known_sample() {
        // 1, 2, 3, 4, 5: mean 3, s = 1.5811, t(0.975, 4) = 2.7764 -> half-width 1.9632.
        let e = t_interval(&[1.0, 2.0, 3.0, 4.0, 5.0], 0.95);
        assert!(close(e.value, 3.0, 1e-12));
        assert!(
            close(e.hi - 3.0, 1.9632, 1e-4) && close(3.0 - e.lo, 1.9632, 1e-4),
            "{e:?}"
        );
        let one = t_interval(&[0.7], 0.95);
        assert!(one.value == 0.7 && one.lo.is_nan());
    }

    #[test]
    fn garwood_exact_poisson_interval() {
        // k = 0 over 2 km: [0, 3.6889 / 2]; k = 3 over 1 km: [0.6187, 8.7673].
        let zero = garwood(0, 2.0, 0.95);
        assert!(
            zero.value == 0.0 && zero.lo == 0.0 && close(zero.hi, 3.688879 / 2.0, 1e-5),
            "{zero:?}"
        );
        let three = garwood(3, 1.0, 0.95);
        assert!(
            close(three.lo, 0.618672, 1e-5) && close(three.hi, 8.767273, 1e-5),
            "{three:?}"
        );
        assert!(garwood(1, 0.0, 0.95).value.is_nan());
    }

    #[test]
    fn per_episode_metrics_on_known_episodes() {
        assert_eq!(per_km(3, 1.5), 2.0);
        assert_eq!(per_km(0, 0.0), 0.0);
        assert!(per_km(1, 0.0).is_nan());
        // 2 interventions in 60 s: 1 - 12/60.
        assert!(close(autonomy(2, 60.0), 0.8, 1e-12));
        assert_eq!(autonomy(20, 60.0), 0.0);
        assert!(close(driving_score(0.5, 2, 0), 0.5 * 0.65 * 0.65, 1e-12));
        assert!(close(
            driving_score(0.5, 1, 2),
            0.5 * 0.65 * 0.6 * 0.6,
            1e-12
        ));
        assert_eq!(driving_score(1.0, 0, 0), 1.0);
        assert_eq!(median(&[3.0, 1.0, f64::NAN, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0]), 2.5);
        assert!(median(&[]).is_nan());
    }
}
