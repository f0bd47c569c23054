//! Paired comparison of two runs of one protocol (`roadtest compare A B`): the same
//! episodes (matched by id) driven by two policies. For each metric: both values, the
//! difference B - A with a paired cluster-bootstrap interval (the same clusters drawn for
//! both runs, so what the routes share cancels), the exact McNemar test for binary
//! outcomes, rliable's probability of improvement P(B > A), and the smallest difference
//! this run size detects. Formatting is the CLI's; this only analyses.

use statrs::distribution::{ContinuousCDF, Normal};

use super::bootstrap::{self, Design, RESAMPLES, SEED, Sums};
use super::interval;
use super::metrics::CONFIDENCE;
use super::summary::{self, METRICS, Metric, Statistic};
use crate::eval::run::record::EpisodeRecord;

/// Power at which [`MetricComparison::detectable`] is stated.
pub const POWER: f64 = 0.8;

/// Why two runs cannot be compared.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct CompareError(pub String);

/// One metric, A against B.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricComparison {
    /// The metric's name.
    pub metric: &'static str,
    /// Whether more is better.
    pub higher_is_better: bool,
    /// A's value.
    pub a: f64,
    /// B's value.
    pub b: f64,
    /// B - A.
    pub diff: f64,
    /// The paired cluster-bootstrap interval of B - A.
    pub diff_lo: f64,
    /// Its upper end.
    pub diff_hi: f64,
    /// Exact McNemar two-sided p-value (binary outcomes only).
    pub mcnemar_p: Option<f64>,
    /// P(B > A): per cluster, the share of (B episode, A episode) pairs where B is better
    /// (ties half), averaged over clusters (per-episode metrics only).
    pub p_improvement: Option<f64>,
    /// The smallest |B - A| detectable at 95 % confidence with 80 % power at this run
    /// size: (z(0.975) + z(0.8)) x the standard error of the difference.
    pub detectable: f64,
}

impl MetricComparison {
    /// Whether B is worse than A by more than `delta` at the interval's confidence is
    /// *not* excluded: the non-inferiority test fails (the interval reaches past -delta
    /// in the worse direction).
    pub fn regresses(&self, delta: f64) -> bool {
        // A NaN bound (no data) cannot show non-inferiority: it regresses.
        if self.higher_is_better {
            self.diff_lo.is_nan() || self.diff_lo < -delta
        } else {
            self.diff_hi.is_nan() || self.diff_hi > delta
        }
    }

    /// `--max-regression METRIC=delta` on this comparison: passed when B is shown
    /// non-inferior ([`Self::regresses`] does not hold), with the line that says why.
    pub fn max_regression(&self, delta: f64) -> super::gate::GateResult {
        let regress = self.regresses(delta);
        let (bound, side) = if self.higher_is_better {
            (self.diff_lo, format!(">= -{delta}"))
        } else {
            (self.diff_hi, format!("<= {delta}"))
        };
        super::gate::GateResult {
            passed: !regress,
            line: format!(
                "max-regression {}: B - A = {:+.4}, interval bound {bound:+.4} must be {side}: {}",
                self.metric,
                self.diff,
                if regress {
                    "REGRESSION (not shown non-inferior)"
                } else {
                    "ok"
                }
            ),
        }
    }
}

/// A comparison: the metrics over all episodes, and the headline metric per condition.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// Matched episodes.
    pub episodes: usize,
    /// Clusters they form.
    pub clusters: usize,
    /// Every metric both runs define.
    pub overall: Vec<MetricComparison>,
    /// The headline metric, condition by condition (towns, recovery offsets).
    pub by_condition: Vec<(String, MetricComparison)>,
}

/// The metric a condition row compares: the recovery rate of recovery trials,
/// interventions/km of a free drive (whose "route" is its odometer: every route length is
/// the distance driven), else route completion.
pub fn headline(records: &[EpisodeRecord]) -> &'static str {
    if records.iter().any(|r| r.recovered.is_some()) {
        "recovery_rate"
    } else if records
        .iter()
        .all(|r| (r.route_length_m - 1000.0 * r.distance_km).abs() < 1e-3)
    {
        "interventions_per_km"
    } else {
        "route_completion"
    }
}

/// Compare `a` with `b`, episode by episode.
pub fn compare(a: &[EpisodeRecord], b: &[EpisodeRecord]) -> Result<Comparison, CompareError> {
    let pairs = pair(a.iter().collect(), b.iter().collect())?;
    let all = Matched::of(pairs.iter().copied());
    let overall = METRICS.iter().filter_map(|m| metric(m, &all)).collect();
    let m = summary::metric(headline(a)).expect("headline metrics are declared");
    let by_condition = summary::by_condition(a)
        .into_iter()
        .filter(|(c, _)| c != "all")
        .filter_map(|(c, _)| {
            let group = Matched::of(pairs.iter().copied().filter(|(x, _)| x.condition == c));
            metric(m, &group).map(|mc| (c, mc))
        })
        .collect();
    Ok(Comparison {
        episodes: pairs.len(),
        clusters: all.da.clusters(),
        overall,
        by_condition,
    })
}

/// The episodes of `a` and `b` matched by id; an error names what does not match.
pub(crate) fn pair<'a>(
    mut sa: Vec<&'a EpisodeRecord>,
    mut sb: Vec<&'a EpisodeRecord>,
) -> Result<Vec<(&'a EpisodeRecord, &'a EpisodeRecord)>, CompareError> {
    sa.sort_by_key(|r| r.index);
    sb.sort_by_key(|r| r.index);
    let ids = |v: &[&EpisodeRecord]| v.iter().map(|r| r.index).collect::<Vec<_>>();
    if ids(&sa) != ids(&sb) {
        let only = |x: &[&EpisodeRecord], y: &[&EpisodeRecord]| {
            x.iter()
                .filter(|r| !y.iter().any(|s| s.index == r.index))
                .count()
        };
        return Err(CompareError(format!(
            "the runs hold different episodes ({} only in A, {} only in B): finish both (evaluate --resume) or merge their shards first",
            only(&sa, &sb),
            only(&sb, &sa)
        )));
    }
    if sa.is_empty() {
        return Err(CompareError("the runs hold no episodes".into()));
    }
    for (x, y) in sa.iter().zip(&sb) {
        if (&x.town, x.route, x.seed, &x.condition) != (&y.town, y.route, y.seed, &y.condition) {
            return Err(CompareError(format!(
                "episode {}: A drove {} route {} seed {}, B {} route {} seed {} (not the same protocol)",
                x.index, x.town, x.route, x.seed, y.town, y.route, y.seed
            )));
        }
    }
    Ok(sa.into_iter().zip(sb).collect())
}

/// Matched episodes (A's and B's in the same order) with their cluster designs, made once
/// for every metric compared over them.
struct Matched<'a> {
    ra: Vec<&'a EpisodeRecord>,
    rb: Vec<&'a EpisodeRecord>,
    da: Design<'a>,
    db: Design<'a>,
}

impl<'a> Matched<'a> {
    fn of(pairs: impl Iterator<Item = (&'a EpisodeRecord, &'a EpisodeRecord)>) -> Self {
        let (ra, rb): (Vec<&EpisodeRecord>, Vec<&EpisodeRecord>) = pairs.unzip();
        let (da, db) = (Design::of(&ra), Design::of(&rb));
        Self { ra, rb, da, db }
    }
}

/// A metric of matched episodes; None where the metric is not a ratio (a median) or
/// either run leaves it undefined.
fn metric(m: &Metric, g: &Matched) -> Option<MetricComparison> {
    if matches!(m.statistic, Statistic::KmPer(_)) {
        // The inverse of interventions/km, compared there (an infinite value has no
        // difference).
        return None;
    }
    let sa = interval::cluster_sums(m.statistic, &g.da)?;
    let sb = interval::cluster_sums(m.statistic, &g.db)?;
    let pooled = |s: &[Sums]| s.iter().fold(Sums::default(), |acc, &c| acc + c).ratio();
    let (a, b) = (pooled(&sa), pooled(&sb));
    if a.is_nan() || b.is_nan() {
        return None;
    }
    let mut diffs = Vec::with_capacity(RESAMPLES);
    g.da.resampler().for_each(RESAMPLES, SEED, |counts| {
        let (x, y) = (
            bootstrap::drawn(&sa, counts).ratio(),
            bootstrap::drawn(&sb, counts).ratio(),
        );
        if !(x - y).is_nan() {
            diffs.push(y - x);
        }
    });
    let sd_diff = sd(&diffs);
    let (diff_lo, diff_hi) = bootstrap::percentiles(&mut diffs, CONFIDENCE);
    // Two identical runs have no spread to measure; what a second, independent policy of
    // A's spread could show is the honest bound then (headline interval of A, twice).
    let se = if sd_diff > 0.0 {
        sd_diff
    } else {
        let km: f64 = g.ra.iter().map(|r| r.distance_km).sum();
        let method = interval::method_for(&g.da, true);
        let e = interval::value(m.statistic, &g.ra, km, &g.da, method).estimate;
        let z = Normal::standard().inverse_cdf(0.5 + 0.5 * CONFIDENCE);
        let half = 0.5 * (e.hi - e.lo);
        if half.is_finite() {
            std::f64::consts::SQRT_2 * half / z
        } else {
            0.0
        }
    };
    let (mcnemar_p, p_improvement) = match m.statistic {
        Statistic::Proportion { of, .. } => {
            let (mut only_a, mut only_b) = (0u64, 0u64);
            for (x, y) in g.ra.iter().zip(&g.rb) {
                match (of(x), of(y)) {
                    (Some(true), Some(false)) => only_a += 1,
                    (Some(false), Some(true)) => only_b += 1,
                    _ => {}
                }
            }
            (
                Some(mcnemar(only_a, only_b)),
                p_improvement(&g.da, &g.db, m.statistic),
            )
        }
        Statistic::MeanFraction(_) => (None, p_improvement(&g.da, &g.db, m.statistic)),
        _ => (None, None),
    };
    let z = |p: f64| Normal::standard().inverse_cdf(p);
    Some(MetricComparison {
        metric: m.name,
        higher_is_better: m.higher_is_better,
        a,
        b,
        diff: b - a,
        diff_lo,
        diff_hi,
        mcnemar_p,
        p_improvement,
        detectable: (z(0.5 + 0.5 * CONFIDENCE) + z(POWER)) * se,
    })
}

fn sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// rliable's probability of improvement with clusters as its tasks: per cluster, the
/// Mann-Whitney share of (B, A) episode pairs where B is higher (ties count half), then
/// the mean over clusters. Clusters of `da` and `db` correspond (matched episodes).
fn p_improvement(da: &Design, db: &Design, statistic: Statistic) -> Option<f64> {
    // An episode's own value: its share of the statistic (a mean's value, a trial's 1 or
    // 0); none where it is not a trial.
    let value = |r: &EpisodeRecord| {
        interval::sums(statistic, r)
            .filter(|s| s.den > 0.0)
            .map(Sums::ratio)
    };
    let mut shares = Vec::new();
    for (ca, cb) in da.flat().iter().zip(db.flat()) {
        let xa: Vec<f64> = ca.iter().filter_map(|r| value(r)).collect();
        let xb: Vec<f64> = cb.iter().filter_map(|r| value(r)).collect();
        if xa.is_empty() || xb.is_empty() {
            continue;
        }
        let mut s = 0.0;
        for y in &xb {
            for x in &xa {
                s += if y > x {
                    1.0
                } else if y == x {
                    0.5
                } else {
                    0.0
                };
            }
        }
        shares.push(s / (xa.len() * xb.len()) as f64);
    }
    (!shares.is_empty()).then(|| shares.iter().sum::<f64>() / shares.len() as f64)
}

/// The exact two-sided McNemar test of discordant pairs: `only_a` pairs where only A
/// succeeded, `only_b` where only B did; under no difference each discordant pair is a
/// fair coin, so p = P(Binomial(n, 1/2) at least as far from n/2), n = only_a + only_b.
pub fn mcnemar(only_a: u64, only_b: u64) -> f64 {
    let n = only_a + only_b;
    if n == 0 {
        return 1.0;
    }
    let k = only_a.min(only_b);
    // P(X <= k) for X ~ Binomial(n, 1/2), summed in logs so large n does not overflow.
    let ln_half_n = n as f64 * 0.5f64.ln();
    let mut ln_choose = 0.0; // ln C(n, 0)
    let mut tail = 0.0;
    for i in 0..=k {
        if i > 0 {
            ln_choose += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        tail += (ln_choose + ln_half_n).exp();
    }
    (2.0 * tail).min(1.0)
}

#[cfg(test)]
mod tests;
