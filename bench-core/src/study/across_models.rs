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
mod tests {
    use super::*;
    use crate::eval::statistics::summary::metric;

    #[test]
    fn across_models_every_training_seed_weighs_the_same() {
        let trial = |i: usize, t: Option<f64>| EpisodeRecord {
            index: i,
            town: "a".into(),
            route: i,
            recovered: Some(t.is_some()),
            time_to_recover_s: t,
            ..EpisodeRecord::default()
        };
        let m = crate::eval::statistics::summary::any_metric("time_to_recover_mean_s").unwrap();
        let a = [trial(0, Some(2.0)), trial(1, Some(4.0)), trial(2, None)];
        let b = [trial(0, Some(1.0)), trial(1, None), trial(2, None)];
        // Model a's mean is 3, model b's 1: (3 + 1) / 2, not the pooled 7 / 3.
        let across = across_seeds(m, &[a.iter().collect(), b.iter().collect()], 7).unwrap();
        assert_eq!(across.value, 2.0);
        assert!(across.lo <= 2.0 && 2.0 <= across.hi, "{across:?}");
    }

    fn rec(town: &str, route: usize, completion: f64) -> EpisodeRecord {
        EpisodeRecord {
            town: town.into(),
            route,
            route_completion: completion,
            distance_km: 0.4,
            ..EpisodeRecord::default()
        }
    }

    fn model(completions: &[f64]) -> Vec<EpisodeRecord> {
        completions
            .iter()
            .enumerate()
            .map(|(i, &c)| EpisodeRecord {
                index: i,
                ..rec(if i % 2 == 0 { "a" } else { "b" }, i, c)
            })
            .collect()
    }

    fn refs(m: &[EpisodeRecord]) -> Vec<&EpisodeRecord> {
        m.iter().collect()
    }

    fn estimate(value: f64, lo: f64, hi: f64) -> SeedEstimate {
        SeedEstimate {
            value,
            lo,
            hi,
            seeds: 3,
            replicates: Vec::new(),
        }
    }

    #[test]
    fn a_difference_recovers_its_interval_from_both_settings() {
        // d = 0.2; lo = 0.2 - hypot(0.05, 0.1); hi = 0.2 + hypot(0.1, 0.1).
        let d = difference(&estimate(0.5, 0.4, 0.6), &estimate(0.7, 0.65, 0.8));
        assert!((d.value - 0.2).abs() < 1e-12, "{d:?}");
        assert!((d.lo - 0.088_196_601_125_010_5).abs() < 1e-12, "{d:?}");
        assert!((d.hi - 0.341_421_356_237_309_5).abs() < 1e-12, "{d:?}");
        // Two perfect settings: no difference seen, but not a zero-width interval.
        let perfect = estimate(1.0, 0.931, 1.0);
        let d = difference(&perfect, &perfect);
        assert_eq!(d.value, 0.0);
        assert!(
            (d.lo + 0.069).abs() < 1e-12 && (d.hi - 0.069).abs() < 1e-12,
            "{d:?}"
        );
        // Swapping the settings mirrors the interval.
        let (a, b) = (estimate(0.3, 0.1, 0.4), estimate(0.9, 0.85, 0.99));
        let (ab, ba) = (difference(&a, &b), difference(&b, &a));
        assert!((ab.lo + ba.hi).abs() < 1e-12 && (ab.hi + ba.lo).abs() < 1e-12);
        assert!(
            difference(&estimate(f64::NAN, f64::NAN, f64::NAN), &a)
                .lo
                .is_nan()
        );
    }

    #[test]
    fn the_estimate_weighs_each_training_seed_equally() {
        // Seed 1: 4 episodes averaging 0.5; seed 2: 2 episodes averaging 1.0. Pooled
        // episodes would give 2/3; the seeds' mean is 0.75.
        let a = model(&[0.0, 1.0, 0.0, 1.0]);
        let b = model(&[1.0, 1.0]);
        let rc = metric("route_completion").unwrap();
        let e = across_seeds(rc, &[refs(&a), refs(&b)], 0).unwrap();
        assert!((e.value - 0.75).abs() < 1e-12, "{}", e.value);
        assert_eq!(e.seeds, 2);
        assert!(e.lo <= e.value && e.value <= e.hi && e.lo < e.hi, "{e:?}");
        // Reproducible, and a different stream resamples differently.
        assert_eq!(across_seeds(rc, &[refs(&a), refs(&b)], 0).unwrap(), e);
        assert_ne!(
            across_seeds(rc, &[refs(&a), refs(&b)], 1)
                .unwrap()
                .replicates,
            e.replicates
        );
        // Every route completed in every model: not [1, 1], but at least the pooled
        // episodes' own interval (Wilson over their clusters).
        let all = model(&[1.0; 6]);
        let e = across_seeds(rc, &[refs(&all), refs(&all)], 0).unwrap();
        assert!(e.value == 1.0 && e.hi == 1.0 && e.lo < 0.9, "{e:?}");
        // A median is not a ratio of sums: no hierarchical estimate.
        assert!(
            across_seeds(metric("time_to_recover_median_s").unwrap(), &[refs(&a)], 0).is_none()
        );
    }

    #[test]
    fn seed_to_seed_spread_widens_the_interval() {
        // The same episode-level spread; in `apart` the two models disagree.
        let same = [model(&[0.5, 0.6].repeat(6)), model(&[0.5, 0.6].repeat(6))];
        let apart = [model(&[0.1, 0.2].repeat(6)), model(&[0.9, 1.0].repeat(6))];
        let rc = metric("route_completion").unwrap();
        let w = |ms: &[Vec<EpisodeRecord>; 2]| {
            let e = across_seeds(rc, &[refs(&ms[0]), refs(&ms[1])], 0).unwrap();
            e.hi - e.lo
        };
        assert!(w(&apart) > 5.0 * w(&same), "{} vs {}", w(&apart), w(&same));
    }

    #[test]
    fn a_power_law_is_recovered_from_its_points() {
        // Shortfall 1 - completion = 0.4 * (minutes / 7)^-0.5.
        let xs = [7.0, 30.0, 60.0, 200.0];
        let shortfall = |x: f64| 0.4 * (x / 7.0f64).powf(-0.5);
        let ys: Vec<f64> = xs.iter().map(|&x| shortfall(x)).collect();
        assert!((log_log_slope(&xs, &ys).unwrap() + 0.5).abs() < 1e-12);
        assert!(
            log_log_slope(&[7.0, 7.0], &[0.1, 0.2]).is_none(),
            "one distinct x"
        );
        // Through settings with the same value in every replicate: a zero-width interval.
        let rc = metric("route_completion").unwrap();
        let settings: Vec<SeedEstimate> = xs
            .iter()
            .map(|&x| SeedEstimate {
                value: 1.0 - shortfall(x),
                lo: 0.0,
                hi: 1.0,
                seeds: 1,
                replicates: vec![1.0 - shortfall(x); 10],
            })
            .collect();
        let p = power_law(rc, &xs, &settings).unwrap();
        assert!(
            (p.slope + 0.5).abs() < 1e-9 && (p.lo + 0.5).abs() < 1e-9,
            "{p:?}"
        );
        assert!((p.per_doubling - 2f64.powf(-0.5)).abs() < 1e-9);
        assert_eq!((p.at_floor, p.points), (0, 4));
        assert!(!p.saturated());
        // A perfect score at every size is saturated, whatever slope the floor gives.
        let perfect = |v: f64| SeedEstimate {
            value: v,
            lo: v,
            hi: v,
            seeds: 3,
            replicates: vec![v; 10],
        };
        let flat = power_law(rc, &xs, &[1.0, 1.0, 1.0, 1.0].map(perfect)).unwrap();
        assert!(flat.saturated() && flat.slope == 0.0, "{flat:?}");
        let half = power_law(rc, &xs, &[0.8, 0.99, 1.0, 1.0].map(perfect)).unwrap();
        assert_eq!((half.at_floor, half.points), (2, 4));
        assert!(!half.saturated() && half.slope < 0.0);
        // A rate is fitted as itself; a perfect setting sits at the floor.
        let ipk = metric("interventions_per_km").unwrap();
        assert_eq!(fit_target(ipk, 0.3), 0.3);
        assert_eq!(fit_target(rc, 1.0), 0.0);
        let s = log_log_slope(&[10.0, 100.0], &[0.1, 0.0]).unwrap();
        assert!((s - (LOG_FLOOR / 0.1).log10()).abs() < 1e-9, "{s}");
    }

    #[test]
    fn a_paired_effect_cancels_what_the_routes_share() {
        let rc = metric("route_completion").unwrap();
        // Routes differ a lot from each other; the change costs every route exactly 0.1.
        let spread = [0.2, 0.3, 0.9, 1.0, 0.25, 0.35, 0.95, 0.85];
        let a = model(&spread);
        let b = model(&spread.map(|c| c - 0.1));
        let e = paired_across_seeds(rc, &[refs(&a)], &[refs(&b)], 0)
            .unwrap()
            .unwrap();
        assert!((e.value + 0.1).abs() < 1e-12, "{e:?}");
        assert!(
            (e.lo + 0.1).abs() < 1e-9 && (e.hi + 0.1).abs() < 1e-9,
            "{e:?}"
        );
        assert_eq!((e.differing_clusters, e.clusters, e.seeds), (8, 8, 1));
        // Unpaired, each run's own interval is far wider than the shift.
        let ua = across_seeds(rc, &[refs(&a)], 0).unwrap();
        assert!(ua.hi - ua.lo > 0.2, "[{}, {}]", ua.lo, ua.hi);
    }

    #[test]
    fn a_paired_effect_averages_training_seeds_and_counts_changed_clusters() {
        let rc = metric("route_completion").unwrap();
        // Seed 1: the change fails 2 of 6 routes (-1/3); seed 2: it changes nothing.
        let a1 = model(&[1.0; 6]);
        let b1 = model(&[1.0, 1.0, 1.0, 1.0, 0.0, 0.0]);
        let a2 = model(&[1.0; 6]);
        let e = paired_across_seeds(rc, &[refs(&a1), refs(&a2)], &[refs(&b1), refs(&a2)], 7)
            .unwrap()
            .unwrap();
        assert!((e.value + 1.0 / 6.0).abs() < 1e-12, "{e:?}");
        // The change never helps a cluster, so no replicate is above 0; some draw no
        // changed cluster at all.
        assert!(e.lo < e.value && e.hi == 0.0, "{e:?}");
        assert_eq!((e.differing_clusters, e.clusters, e.seeds), (2, 12, 2));
        // No change at all: exactly [0, 0], and the count says why.
        let same = paired_across_seeds(rc, &[refs(&a2)], &[refs(&a2)], 0)
            .unwrap()
            .unwrap();
        assert_eq!((same.value, same.lo, same.hi), (0.0, 0.0, 0.0));
        assert_eq!(same.differing_clusters, 0);
    }

    #[test]
    fn a_paired_effect_refuses_runs_of_other_episodes() {
        let rc = metric("route_completion").unwrap();
        let a = model(&[1.0; 6]);
        let short = model(&[1.0; 5]);
        let err = paired_across_seeds(rc, &[refs(&a)], &[refs(&short)], 0).unwrap_err();
        assert!(err.to_string().contains("1 only in A"), "{err}");
        assert!(paired_across_seeds(rc, &[refs(&a)], &[], 0).is_err());
        let median = metric("time_to_recover_median_s").unwrap();
        assert!(
            paired_across_seeds(median, &[refs(&a)], &[refs(&a)], 0)
                .unwrap()
                .is_none()
        );
    }
}
