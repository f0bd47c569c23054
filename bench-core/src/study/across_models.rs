//! Statistics across trained models: a study's setting (one value of each axis) is
//! trained under several training seeds and every model is evaluated on the same
//! protocol, so its episodes have two levels of randomness — which model the training
//! seed gave, and which routes the protocol drew. The estimate weighs every training seed
//! equally (the mean of each model's pooled metric) and the interval is a hierarchical
//! bootstrap: draw training seeds with replacement (the outer cluster), then, within each
//! drawn model, its episode clusters with replacement within towns, as a run's own
//! interval does ([`crate::eval::statistics::bootstrap`]). With one training seed it is that run's cluster
//! bootstrap, and says nothing about seed-to-seed spread (`seeds` tells the reader).
//!
//! An evaluation-time change (a perturbation of the route context, say) is run on the
//! same models and the same episodes as the protocol as it is, so its effect is paired:
//! [`paired_across_seeds`] draws the same clusters of a model for both runs, and what the
//! routes share cancels.
//!
//! Where an axis is data size, [`power_law`] fits metric ~ c * minutes^b by least squares
//! on logarithms, refitting on every bootstrap replicate for b's interval. A metric in
//! [0, 1] where more is better (route completion, recovery rate) is fitted as its
//! shortfall 1 - m, so the slope is negative when more data helps, as for a rate where
//! less is better (interventions per km).

use crate::eval::run::record::EpisodeRecord;
use crate::eval::statistics::bootstrap::{self, Design, RESAMPLES, Rng, Sums};
use crate::eval::statistics::compare::{CompareError, pair};
use crate::eval::statistics::interval::cluster_sums;
use crate::eval::statistics::metrics::CONFIDENCE;
use crate::eval::statistics::summary::{Aggregate, Metric, Statistic};

/// Values below this are read as this before taking a logarithm (a setting that never
/// failed would otherwise have no place on a log axis).
pub const LOG_FLOOR: f64 = 1e-3;

/// A setting's estimate over its training seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedEstimate {
    /// The mean over training seeds of each model's metric.
    pub value: f64,
    /// The hierarchical bootstrap's interval.
    pub lo: f64,
    /// See `lo`.
    pub hi: f64,
    /// Training seeds (models) behind it.
    pub seeds: usize,
    /// The estimate of every bootstrap replicate (NaN where a replicate has none), for
    /// statistics of several settings such as [`power_law`].
    pub replicates: Vec<f64>,
}

/// One model's episodes reduced to what a resample needs.
struct Model {
    /// Clusters' sums, stratum by stratum.
    clusters: Vec<Sums>,
    /// Clusters per stratum.
    sizes: Vec<usize>,
}

impl Model {
    fn of(statistic: Statistic, records: &[&EpisodeRecord]) -> Option<Self> {
        let design = Design::of(records);
        Some(Self {
            clusters: cluster_sums(statistic, &design)?,
            sizes: design.strata.iter().map(Vec::len).collect(),
        })
    }

    fn point(&self) -> f64 {
        pooled(&self.clusters)
    }

    fn resampled(&self, rng: &mut Rng) -> f64 {
        let mut total = Sums::default();
        draw_within_strata(&self.sizes, rng, |c| total = total + self.clusters[c]);
        total.ratio()
    }
}

/// The pooled ratio of clusters' sums.
fn pooled(clusters: &[Sums]) -> f64 {
    clusters.iter().fold(Sums::default(), |a, &b| a + b).ratio()
}

/// Draws, stratum by stratum, as many clusters as the stratum holds with replacement,
/// handing each drawn cluster's index to `take`. Paired and unpaired resamples share it
/// so that one stream draws the same clusters for both.
fn draw_within_strata(sizes: &[usize], rng: &mut Rng, mut take: impl FnMut(usize)) {
    let mut start = 0;
    for &n in sizes {
        for _ in 0..n {
            take(start + rng.below(n));
        }
        start += n;
    }
}

/// The hierarchical bootstrap's replicates: each draws `models` training seeds with
/// replacement and averages `resample(model, rng)` over them.
fn seed_replicates(
    models: usize,
    rng: &mut Rng,
    mut resample: impl FnMut(usize, &mut Rng) -> f64,
) -> Vec<f64> {
    (0..RESAMPLES)
        .map(|_| {
            let drawn: Vec<usize> = (0..models).map(|_| rng.below(models)).collect();
            mean_finite(drawn.into_iter().map(|i| resample(i, rng)))
        })
        .collect()
}

/// The mean of the finite values (NaN for none).
fn mean_finite(values: impl Iterator<Item = f64>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in values.filter(|v| v.is_finite()) {
        sum += v;
        n += 1;
    }
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

/// `metric` over `runs` (each one training seed's episodes of one protocol); `stream`
/// seeds the resampling so that settings are resampled independently and reproducibly.
/// None for a metric that is not a ratio of sums (a median) or no model.
pub fn across_seeds(
    metric: &Metric,
    runs: &[Vec<&EpisodeRecord>],
    stream: u64,
) -> Option<SeedEstimate> {
    let models: Vec<Model> = runs
        .iter()
        .map(|m| Model::of(metric.statistic, m))
        .collect::<Option<_>>()?;
    if models.is_empty() {
        return None;
    }
    let value = mean_finite(models.iter().map(Model::point));
    let mut rng = Rng(crate::seed::stream(bootstrap::SEED, stream));
    let replicates = seed_replicates(models.len(), &mut rng, |i, rng| models[i].resampled(rng));
    let mut finite: Vec<f64> = replicates.iter().copied().filter(|v| !v.is_nan()).collect();
    let (mut lo, mut hi) = bootstrap::percentiles(&mut finite, CONFIDENCE);
    // The bootstrap cannot see what it never drew (every route completed, no event): the
    // interval is never narrower than the pooled episodes' own (Wilson over clusters,
    // Garwood's exact Poisson interval; `crate::eval::statistics::interval`).
    let pooled: Vec<&EpisodeRecord> = runs.iter().flatten().copied().collect();
    let own = Aggregate::of(&pooled, true).estimate(metric.name);
    if !value.is_nan() && own.lo.is_finite() && own.hi.is_finite() {
        lo = lo.min(own.lo);
        hi = hi.max(own.hi);
    }
    Some(SeedEstimate {
        value,
        lo,
        hi,
        seeds: models.len(),
        replicates,
    })
}

/// The paired effect B - A of a change on a setting's models.
#[derive(Debug, Clone, PartialEq)]
pub struct PairedEffect {
    /// The mean over training seeds of each model's B - A.
    pub value: f64,
    /// The paired hierarchical bootstrap's interval.
    pub lo: f64,
    /// See `lo`.
    pub hi: f64,
    /// Training seeds (models) behind it.
    pub seeds: usize,
    /// Clusters, over all models, whose sums differ between A and B. With none the
    /// change never changed an outcome and the interval is [0, 0]: it says that, and no
    /// more (a larger protocol could still find a difference).
    pub differing_clusters: usize,
    /// Clusters over all models.
    pub clusters: usize,
}

/// One model's clusters under A and under B (the same clusters, in the same order).
struct PairedModel {
    a: Vec<Sums>,
    b: Vec<Sums>,
    sizes: Vec<usize>,
}

impl PairedModel {
    fn point(&self) -> f64 {
        pooled(&self.b) - pooled(&self.a)
    }

    fn resampled(&self, rng: &mut Rng) -> f64 {
        let (mut ta, mut tb) = (Sums::default(), Sums::default());
        draw_within_strata(&self.sizes, rng, |c| {
            ta = ta + self.a[c];
            tb = tb + self.b[c];
        });
        tb.ratio() - ta.ratio()
    }
}

/// `metric` under B minus under A, where `a[i]` and `b[i]` are training seed i's model
/// run on the same protocol without and with the change (episodes matched by id). The
/// bootstrap draws training seeds with replacement, then each drawn model's clusters
/// within towns, the same clusters for A and B. Ok(None) for a metric that is not a
/// ratio of sums or no model; an error when a model's two runs hold different episodes.
pub fn paired_across_seeds(
    metric: &Metric,
    a: &[Vec<&EpisodeRecord>],
    b: &[Vec<&EpisodeRecord>],
    stream: u64,
) -> Result<Option<PairedEffect>, CompareError> {
    if a.len() != b.len() {
        return Err(CompareError(format!(
            "{} models without the change, {} with it",
            a.len(),
            b.len()
        )));
    }
    let mut models = Vec::with_capacity(a.len());
    for (ra, rb) in a.iter().zip(b) {
        let (pa, pb): (Vec<_>, Vec<_>) = pair(ra.clone(), rb.clone())?.into_iter().unzip();
        let (da, db) = (Design::of(&pa), Design::of(&pb));
        let (Some(sa), Some(sb)) = (
            cluster_sums(metric.statistic, &da),
            cluster_sums(metric.statistic, &db),
        ) else {
            return Ok(None);
        };
        models.push(PairedModel {
            a: sa,
            b: sb,
            sizes: da.strata.iter().map(Vec::len).collect(),
        });
    }
    if models.is_empty() {
        return Ok(None);
    }
    let value = mean_finite(models.iter().map(PairedModel::point));
    let mut rng = Rng(crate::seed::stream(bootstrap::SEED, stream));
    let mut replicates: Vec<f64> =
        seed_replicates(models.len(), &mut rng, |i, rng| models[i].resampled(rng))
            .into_iter()
            .filter(|v| !v.is_nan())
            .collect();
    let (lo, hi) = bootstrap::percentiles(&mut replicates, CONFIDENCE);
    Ok(Some(PairedEffect {
        value,
        lo,
        hi,
        seeds: models.len(),
        differing_clusters: models
            .iter()
            .map(|m| m.a.iter().zip(&m.b).filter(|(x, y)| x != y).count())
            .sum(),
        clusters: models.iter().map(|m| m.a.len()).sum(),
    }))
}

/// Setting B's estimate minus setting A's, for settings trained separately.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Difference {
    /// B's mean over its training seeds minus A's.
    pub value: f64,
    /// The interval's lower end (MOVER: see [`difference`]).
    pub lo: f64,
    /// See `lo`.
    pub hi: f64,
}

/// B - A with the interval recovered from each setting's own interval (MOVER, "method
/// of variance estimates recovered": Zou & Donner 2008; for two proportions with Wilson
/// intervals it is Newcombe's method 10): lo = d - sqrt((b - b_lo)^2 + (a_hi - a)^2),
/// hi = d + sqrt((b_hi - b)^2 + (a - a_lo)^2). Each setting's interval already holds
/// its training-seed spread and its floor for what the bootstrap never drew (a setting
/// that completed every route still has a lower bound), which a difference of bootstrap
/// replicates would lose: two perfect settings would give [0, 0]. The settings' models
/// are independent; they drive the same routes, which makes the interval conservative.
/// NaN where either estimate is.
pub fn difference(a: &SeedEstimate, b: &SeedEstimate) -> Difference {
    let value = b.value - a.value;
    if value.is_nan() {
        return Difference {
            value,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    Difference {
        value,
        lo: value - (b.value - b.lo).hypot(a.hi - a.value),
        hi: value + (b.hi - b.value).hypot(a.value - a.lo),
    }
}

/// What the power law is fitted to: a share where more is better as its shortfall.
pub fn fit_target(metric: &Metric, value: f64) -> f64 {
    let share = matches!(
        metric.statistic,
        Statistic::MeanFraction(_) | Statistic::Proportion { .. }
    );
    if share && metric.higher_is_better {
        1.0 - value
    } else {
        value
    }
}

/// A fitted power law, target ~ c * x^slope.
#[derive(Debug, Clone, PartialEq)]
pub struct PowerLaw {
    /// The exponent on the point estimates.
    pub slope: f64,
    /// Its interval over the bootstrap replicates.
    pub lo: f64,
    /// See `lo`.
    pub hi: f64,
    /// The factor one doubling of x multiplies the target by: 2^slope.
    pub per_doubling: f64,
    /// How many settings' point targets sit at [`LOG_FLOOR`] (a perfect score: no
    /// shortfall, no events). The fit is then about the floor, not the data; when every
    /// setting is there the metric is saturated and the slope says nothing.
    pub at_floor: usize,
    /// The settings fitted.
    pub points: usize,
}

impl PowerLaw {
    /// Every setting at the floor: the metric is at its best at every size.
    pub fn saturated(&self) -> bool {
        self.at_floor == self.points
    }
}

/// The least-squares slope of ln y on ln x (None for fewer than two distinct x).
pub fn log_log_slope(xs: &[f64], ys: &[f64]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = xs
        .iter()
        .zip(ys)
        .filter(|(x, y)| **x > 0.0 && y.is_finite())
        .map(|(x, y)| (x.ln(), y.max(LOG_FLOOR).ln()))
        .collect();
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if pts.len() < 2 || sxx <= 1e-12 {
        return None;
    }
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    Some(sxy / sxx)
}

/// The power law of `metric` against `xs` (data minutes), one [`SeedEstimate`] per x;
/// the slope's interval refits on each bootstrap replicate (settings resampled
/// independently). None with fewer than two distinct x.
pub fn power_law(metric: &Metric, xs: &[f64], settings: &[SeedEstimate]) -> Option<PowerLaw> {
    let target = |v: f64| fit_target(metric, v);
    let ys: Vec<f64> = settings.iter().map(|s| target(s.value)).collect();
    let slope = log_log_slope(xs, &ys)?;
    let replicates = settings
        .iter()
        .map(|s| s.replicates.len())
        .min()
        .unwrap_or(0);
    let mut slopes: Vec<f64> = (0..replicates)
        .filter_map(|b| {
            let yb: Vec<f64> = settings.iter().map(|s| target(s.replicates[b])).collect();
            log_log_slope(xs, &yb)
        })
        .collect();
    let (lo, hi) = bootstrap::percentiles(&mut slopes, CONFIDENCE);
    Some(PowerLaw {
        slope,
        lo,
        hi,
        per_doubling: 2f64.powf(slope),
        at_floor: ys.iter().filter(|y| **y <= LOG_FLOOR).count(),
        points: ys.len(),
    })
}

#[cfg(test)]
#[path = "across_models_tests.rs"]
mod tests;
