//! The cluster bootstrap behind every headline interval (docs/evaluation.md).
//!
//! Episodes are not independent: a deterministic policy on one route drives nearly the
//! same episode under every seed, and the 30 offsets of a recovery base point share its
//! road. The unit of independence is the cluster — (town, route) for route protocols and
//! free drive, (town, base point) for recovery — and the interval resamples clusters,
//! whole, with replacement, within each town (the design fixes how many clusters a town
//! has, so the resample must too). The statistic is recomputed on the pooled episodes of
//! every resample and the interval is its 2.5 % and 97.5 % percentiles.
//!
//! Every statistic the suite bootstraps is a ratio of per-episode sums (a mean: values
//! over episodes; a rate: successes over trials; per km: events over km), so a cluster is
//! reduced to its sums once and a resample only adds them up. Draws come from a fixed
//! seed: the same episodes give the same interval, bit for bit.

use crate::eval::run::record::EpisodeRecord;
use crate::seed::splitmix;

/// Resamples per interval: the 2.5 % percentile of 10 000 draws moves by well under a
/// printed digit (3 decimals) between resampling seeds (test below).
pub const RESAMPLES: usize = 10_000;
/// The resampling seed (fixed: intervals are part of a run's byte-identical outputs).
pub const SEED: u64 = 0x0b00_75a9_c1a5_7e25;
/// Fewer clusters than this and a percentile interval means little: the classical
/// interval over clusters is reported instead (see [`super::summary`]).
pub const MIN_CLUSTERS: usize = 5;

/// A cluster's key: its town and its route (or base point, or spawn point).
pub fn cluster_key(r: &EpisodeRecord) -> (&str, usize) {
    (r.town.as_str(), r.route)
}

/// Clusters of episodes in strata (towns), both in order of first appearance.
#[derive(Debug, Clone)]
pub struct Design<'a> {
    /// `strata[s][c]`: the episodes of cluster `c` of town `s`.
    pub strata: Vec<Vec<Vec<&'a EpisodeRecord>>>,
}

impl<'a> Design<'a> {
    /// The clusters of `records`, stratified by town.
    pub fn of(records: &[&'a EpisodeRecord]) -> Self {
        // (town, [(route, its episodes)]) in the order first seen.
        type Clusters<'r> = Vec<(usize, Vec<&'r EpisodeRecord>)>;
        let mut strata: Vec<(&str, Clusters)> = Vec::new();
        for &r in records {
            let (town, route) = cluster_key(r);
            let s = match strata.iter().position(|(t, _)| *t == town) {
                Some(s) => s,
                None => {
                    strata.push((town, Vec::new()));
                    strata.len() - 1
                }
            };
            let clusters = &mut strata[s].1;
            match clusters.iter_mut().find(|(k, _)| *k == route) {
                Some((_, c)) => c.push(r),
                None => clusters.push((route, vec![r])),
            }
        }
        Self {
            strata: strata
                .into_iter()
                .map(|(_, cs)| cs.into_iter().map(|(_, c)| c).collect())
                .collect(),
        }
    }

    /// Clusters in all.
    pub fn clusters(&self) -> usize {
        self.strata.iter().map(Vec::len).sum()
    }

    /// Every cluster, stratum by stratum (the order [`Resampler`] indexes).
    pub fn flat(&self) -> Vec<&[&'a EpisodeRecord]> {
        self.strata.iter().flatten().map(|c| c.as_slice()).collect()
    }

    /// The resampler of this design.
    pub fn resampler(&self) -> Resampler {
        Resampler::new(self.strata.iter().map(Vec::len).collect())
    }
}

/// SplitMix64 as a stream: small, fast, and the same numbers on every platform.
pub(crate) struct Rng(pub(crate) u64);

impl Rng {
    pub(crate) fn below(&mut self, n: usize) -> usize {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        // Lemire's multiply-shift: uniform enough for n far below 2^64.
        ((splitmix(self.0) as u128 * n as u128) >> 64) as usize
    }
}

/// Draws stratified resamples of cluster indices.
#[derive(Debug, Clone)]
pub struct Resampler {
    sizes: Vec<usize>,
}

impl Resampler {
    /// A resampler of strata holding `sizes[s]` clusters each.
    pub fn new(sizes: Vec<usize>) -> Self {
        Self { sizes }
    }

    /// Call `f` with how often each cluster (indexed stratum by stratum) was drawn, for
    /// each of `resamples` resamples from `seed`.
    pub fn for_each(&self, resamples: usize, seed: u64, mut f: impl FnMut(&[u32])) {
        let total: usize = self.sizes.iter().sum();
        let mut counts = vec![0u32; total];
        let mut rng = Rng(seed);
        for _ in 0..resamples {
            counts.iter_mut().for_each(|c| *c = 0);
            let mut start = 0;
            for &n in &self.sizes {
                for _ in 0..n {
                    counts[start + rng.below(n)] += 1;
                }
                start += n;
            }
            f(&counts);
        }
    }
}

/// A cluster reduced to the sums a ratio statistic needs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sums {
    /// The numerator's sum (values, successes, events; km for km per event).
    pub num: f64,
    /// The denominator's sum (episodes, trials, km; events for km per event).
    pub den: f64,
}

impl std::ops::Add for Sums {
    type Output = Self;

    fn add(self, other: Self) -> Self {
        Self {
            num: self.num + other.num,
            den: self.den + other.den,
        }
    }
}

impl Sums {
    /// num / den (NaN for 0 / 0).
    pub fn ratio(self) -> f64 {
        self.num / self.den
    }
}

/// The sums of a resample: cluster `i` counted `counts[i]` times.
pub fn drawn(clusters: &[Sums], counts: &[u32]) -> Sums {
    let (mut num, mut den) = (0.0, 0.0);
    for (c, &k) in clusters.iter().zip(counts) {
        num += c.num * k as f64;
        den += c.den * k as f64;
    }
    Sums { num, den }
}

/// The `(lo, hi)` percentile interval of sum(num) / sum(den) over stratified resamples of
/// `clusters` (a resample with a zero denominator gives NaN and is left out; one with a
/// zero numerator over a zero denominator too).
pub fn ratio_interval(resampler: &Resampler, clusters: &[Sums], confidence: f64) -> (f64, f64) {
    let mut stats = Vec::with_capacity(RESAMPLES);
    resampler.for_each(RESAMPLES, SEED, |counts| {
        let v = drawn(clusters, counts).ratio();
        if !v.is_nan() {
            stats.push(v);
        }
    });
    percentiles(&mut stats, confidence)
}

/// The `(lo, hi)` percentiles of `values` holding the central `confidence` of them
/// (linear interpolation between order statistics); NaN for none.
pub fn percentiles(values: &mut [f64], confidence: f64) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    values.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let h = p * (values.len() - 1) as f64;
        let (i, frac) = (h.floor() as usize, h - h.floor());
        let a = values[i];
        // An infinite lower value would give inf - inf = NaN in the interpolation.
        if frac == 0.0 || i + 1 >= values.len() || a.is_infinite() {
            a
        } else {
            a + frac * (values[i + 1] - a)
        }
    };
    let tail = 0.5 * (1.0 - confidence);
    (q(tail), q(1.0 - tail))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::statistics::metrics;

    fn rec(town: &str, route: usize, seed: u64) -> EpisodeRecord {
        EpisodeRecord {
            town: town.into(),
            route,
            seed,
            ..EpisodeRecord::default()
        }
    }

    #[test]
    fn clusters_are_town_and_route_stratified_by_town() {
        let rs = [
            rec("a", 0, 0),
            rec("a", 1, 0),
            rec("b", 0, 0),
            rec("a", 0, 1),
            rec("b", 0, 1),
        ];
        let refs: Vec<&EpisodeRecord> = rs.iter().collect();
        let d = Design::of(&refs);
        assert_eq!(d.strata.len(), 2);
        assert_eq!(d.clusters(), 3);
        assert_eq!(d.strata[0][0].len(), 2, "town a route 0 under two seeds");
        assert_eq!(d.strata[1][0][1].seed, 1);
    }

    #[test]
    fn resamples_keep_each_town_at_its_size_and_reproduce() {
        let r = Resampler::new(vec![3, 5]);
        let mut first = Vec::new();
        r.for_each(50, 7, |c| {
            assert_eq!(c[..3].iter().sum::<u32>(), 3);
            assert_eq!(c[3..].iter().sum::<u32>(), 5);
            first.push(c.to_vec());
        });
        let mut again = Vec::new();
        r.for_each(50, 7, |c| again.push(c.to_vec()));
        assert_eq!(first, again, "a fixed seed draws the same resamples");
        assert!(first.iter().any(|c| c != &first[0]), "and they vary");
    }

    #[test]
    fn percentiles_interpolate_order_statistics() {
        let mut v: Vec<f64> = (0..=100).map(f64::from).collect();
        let (lo, hi) = percentiles(&mut v, 0.95);
        assert!((lo - 2.5).abs() < 1e-9 && (hi - 97.5).abs() < 1e-9);
        let mut one = [4.0];
        assert_eq!(percentiles(&mut one, 0.95), (4.0, 4.0));
        assert!(percentiles(&mut [], 0.95).0.is_nan());
    }

    #[test]
    fn independent_clusters_of_one_match_the_classical_interval() {
        // 400 independent trials, 120 successes, one stratum: the bootstrap percentile
        // interval of the proportion agrees with Wilson's within bootstrap error.
        let clusters: Vec<Sums> = (0..400)
            .map(|i| Sums {
                num: f64::from(u8::from(i % 10 < 3)),
                den: 1.0,
            })
            .collect();
        let (lo, hi) = ratio_interval(&Resampler::new(vec![400]), &clusters, 0.95);
        let w = metrics::wilson(120, 400, 0.95);
        assert!(
            (lo - w.lo).abs() < 0.006 && (hi - w.hi).abs() < 0.006,
            "bootstrap [{lo}, {hi}] vs Wilson [{}, {}]",
            w.lo,
            w.hi
        );
    }

    #[test]
    fn identical_episodes_within_clusters_give_the_interval_of_the_cluster_means() {
        // 30 clusters of 3 identical episodes each: the interval is that of the 30
        // cluster means as single observations, exactly (same draws, same ratios), and
        // close to the t interval over the 30 means (not the far narrower one over 90).
        let means: Vec<f64> = (0..30).map(|i| ((i * 7) % 11) as f64 / 10.0).collect();
        let triple: Vec<Sums> = means
            .iter()
            .map(|&m| Sums {
                num: 3.0 * m,
                den: 3.0,
            })
            .collect();
        let single: Vec<Sums> = means.iter().map(|&m| Sums { num: m, den: 1.0 }).collect();
        let r = Resampler::new(vec![30]);
        let a = ratio_interval(&r, &triple, 0.95);
        let b = ratio_interval(&r, &single, 0.95);
        assert!((a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12);
        let t = metrics::t_interval(&means, 0.95);
        let width = a.1 - a.0;
        assert!(
            (width - (t.hi - t.lo)).abs() < 0.1 * (t.hi - t.lo),
            "bootstrap width {width} vs t over clusters {}",
            t.hi - t.lo
        );
        let ninety: Vec<f64> = means.iter().flat_map(|&m| [m, m, m]).collect();
        let naive = metrics::t_interval(&ninety, 0.95);
        assert!(
            width > 1.5 * (naive.hi - naive.lo),
            "wider than the episode-level t"
        );
    }

    #[test]
    fn the_printed_digits_do_not_depend_on_the_resampling_seed() {
        // Route completions of 24 routes of 2 episodes each (a continuous statistic: a
        // share of few trials moves in steps of one trial whatever the resample count).
        let clusters: Vec<Sums> = (0..24)
            .map(|i| Sums {
                num: f64::from((i * 37) % 23) / 11.5,
                den: 2.0,
            })
            .collect();
        let r = Resampler::new(vec![12, 12]);
        let interval = |seed| {
            let mut v = Vec::new();
            r.for_each(RESAMPLES, seed, |c| {
                v.push(drawn(&clusters, c).ratio());
            });
            percentiles(&mut v, 0.95)
        };
        let (a, b) = (interval(SEED), interval(SEED ^ 1));
        assert!(
            (a.0 - b.0).abs() < 0.005 && (a.1 - b.1).abs() < 0.005,
            "{a:?} {b:?}"
        );
    }
}
