//! How a group's intervals are made (docs/evaluation.md). Point estimates pool the
//! group's episodes; intervals resample its clusters ([`super::bootstrap`]). Where the
//! resamples cannot show the spread — fewer than [`MIN_CLUSTERS`] clusters, or every
//! resample giving the same value (all routes completed, no event) — a share falls back
//! to Wilson's interval over clusters (the worst case: episodes of a cluster agree), and
//! a per-km rate is never narrower than Garwood's exact Poisson interval (the bootstrap
//! cannot see rare events it did not draw).

use super::bootstrap::{self, Design, MIN_CLUSTERS, Sums};
use super::metrics::{self, CONFIDENCE, Estimate};
use super::statistic::{Statistic, Value};
use crate::eval::run::record::EpisodeRecord;

/// How a group's intervals were made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntervalMethod {
    /// Clusters resampled within towns ([`super::bootstrap`]).
    ClusterBootstrap,
    /// Fewer than [`MIN_CLUSTERS`] clusters: Wilson over clusters for shares, Garwood for
    /// per-km rates, Student t for nothing.
    ClassicalOverClusters,
    /// Episodes as independent trials (Wilson, Student t, Garwood): a recovery cell, one
    /// episode per base point.
    PerEpisode,
}

impl IntervalMethod {
    /// As `summary.csv` writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::ClusterBootstrap => "cluster-bootstrap",
            Self::ClassicalOverClusters => "classical-over-clusters",
            Self::PerEpisode => "per-episode",
        }
    }
}

/// A t interval of a fraction, clipped to [0, 1] where it can lie.
fn unit(e: Estimate) -> Estimate {
    Estimate {
        value: e.value,
        lo: e.lo.max(0.0),
        hi: e.hi.min(1.0),
    }
}

/// An episode's contribution to a ratio statistic (None: it has none, e.g. a median).
pub(crate) fn sums(statistic: Statistic, r: &EpisodeRecord) -> Option<Sums> {
    let s = |num: f64, den: f64| Some(Sums { num, den });
    match statistic {
        Statistic::MeanFraction(f) => s(f(r), 1.0),
        Statistic::Proportion { of, .. } => match of(r) {
            Some(b) => s(f64::from(u8::from(b)), 1.0),
            None => s(0.0, 0.0),
        },
        Statistic::PerKm { of, .. } => s(of(r) as f64, r.distance_km),
        Statistic::KmPer(of) => s(r.distance_km, of(r) as f64),
        Statistic::Mean(f) => match f(r) {
            Some(v) => s(v, 1.0),
            None => s(0.0, 0.0),
        },
        Statistic::Median(_) => None,
    }
}

/// Each cluster of `design` (in [`Design::flat`] order) reduced to its sums; None for a
/// statistic that is not a ratio (a median).
pub(crate) fn cluster_sums(statistic: Statistic, design: &Design) -> Option<Vec<Sums>> {
    design
        .flat()
        .iter()
        .map(|c| {
            c.iter().try_fold(Sums::default(), |acc, r| {
                sums(statistic, r).map(|s| acc + s)
            })
        })
        .collect()
}

/// How a group of `design`'s clusters gets its intervals: over episodes unless
/// `by_cluster`, over clusters classically when they are too few to resample.
pub(crate) fn method_for(design: &Design, by_cluster: bool) -> IntervalMethod {
    if !by_cluster {
        IntervalMethod::PerEpisode
    } else if design.clusters() < MIN_CLUSTERS {
        IntervalMethod::ClassicalOverClusters
    } else {
        IntervalMethod::ClusterBootstrap
    }
}

/// The point estimate and the classical interval over episodes.
fn per_episode(statistic: Statistic, records: &[&EpisodeRecord], km: f64) -> Value {
    match statistic {
        Statistic::MeanFraction(f) => {
            let v: Vec<f64> = records.iter().map(|r| f(r)).collect();
            Value {
                estimate: unit(metrics::t_interval(&v, CONFIDENCE)),
                count: None,
            }
        }
        Statistic::Proportion { of, trials } => {
            let outcomes: Vec<bool> = records.iter().filter_map(|r| of(r)).collect();
            let n = outcomes.len() as u64;
            let k = outcomes.iter().filter(|&&b| b).count() as u64;
            Value {
                estimate: metrics::wilson(k, n, CONFIDENCE),
                count: trials.map(|_| n),
            }
        }
        Statistic::PerKm { of, .. } => {
            let total: u64 = records.iter().map(|r| of(r)).sum();
            Value {
                estimate: metrics::garwood(total, km, CONFIDENCE),
                count: Some(total),
            }
        }
        Statistic::KmPer(of) => {
            let total: u64 = records.iter().map(|r| of(r)).sum();
            Value {
                estimate: inverse(metrics::garwood(total, km, CONFIDENCE)),
                count: None,
            }
        }
        Statistic::Mean(f) => {
            let v: Vec<f64> = records.iter().filter_map(|r| f(r)).collect();
            Value {
                estimate: metrics::t_interval(&v, CONFIDENCE),
                count: None,
            }
        }
        Statistic::Median(f) => {
            let v: Vec<f64> = records.iter().filter_map(|r| f(r)).collect();
            Value {
                estimate: Estimate {
                    value: metrics::median(&v),
                    lo: f64::NAN,
                    hi: f64::NAN,
                },
                count: None,
            }
        }
    }
}

fn inverse(rate: Estimate) -> Estimate {
    Estimate {
        value: 1.0 / rate.value,
        lo: 1.0 / rate.hi,
        hi: 1.0 / rate.lo,
    }
}

/// Wilson's interval with clusters as the trials: the fallback for a share.
fn wilson_over_clusters(value: f64, clusters: &[Sums]) -> (f64, f64) {
    let n = clusters.iter().filter(|c| c.den > 0.0).count();
    let w = metrics::wilson_of(value, n as f64, CONFIDENCE);
    (w.lo, w.hi)
}

/// Replace `v`'s interval by the one `method` makes from `design`'s clusters.
fn over_clusters(statistic: Statistic, design: &Design, method: IntervalMethod, v: &mut Value) {
    let Some(clusters) = cluster_sums(statistic, design) else {
        return;
    };
    let e = &mut v.estimate;
    if e.value.is_nan() {
        return;
    }
    let classical = (e.lo, e.hi);
    let (lo, hi) = match method {
        IntervalMethod::PerEpisode => return,
        IntervalMethod::ClassicalOverClusters => match statistic {
            Statistic::PerKm { .. } | Statistic::KmPer(_) | Statistic::Mean(_) => classical,
            _ => wilson_over_clusters(e.value, &clusters),
        },
        IntervalMethod::ClusterBootstrap => {
            let (lo, hi) = bootstrap::ratio_interval(&design.resampler(), &clusters, CONFIDENCE);
            match statistic {
                // Never narrower than the exact Poisson interval.
                Statistic::PerKm { .. } | Statistic::KmPer(_) => {
                    (lo.min(classical.0), hi.max(classical.1))
                }
                // Not a share: Wilson's interval means nothing for it.
                Statistic::Mean(_) if lo == hi => classical,
                _ if lo == hi => wilson_over_clusters(e.value, &clusters),
                _ => (lo, hi),
            }
        }
    };
    e.lo = lo;
    e.hi = hi;
}

pub(crate) fn value(
    statistic: Statistic,
    records: &[&EpisodeRecord],
    km: f64,
    design: &Design,
    method: IntervalMethod,
) -> Value {
    let mut v = per_episode(statistic, records, km);
    over_clusters(statistic, design, method, &mut v);
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::statistics::summary::{any_metric, metric};

    fn trial(i: usize, time_to_recover_s: Option<f64>) -> EpisodeRecord {
        EpisodeRecord {
            index: i,
            town: "a".into(),
            route: i,
            recovered: Some(time_to_recover_s.is_some()),
            time_to_recover_s,
            ..EpisodeRecord::default()
        }
    }

    #[test]
    fn a_mean_counts_only_the_episodes_where_its_value_is_defined() {
        let m = any_metric("time_to_recover_mean_s").unwrap();
        assert!(metric(m.name).is_none(), "not a summary.csv column");
        let a = [trial(0, Some(2.0)), trial(1, Some(4.0)), trial(2, None)];
        let total = (a.iter())
            .map(|r| sums(m.statistic, r).unwrap())
            .fold(Sums::default(), |x, y| x + y);
        assert_eq!((total.num, total.den), (6.0, 2.0));

        let ra: Vec<&EpisodeRecord> = a.iter().collect();
        let e = per_episode(m.statistic, &ra, 0.0).estimate;
        // Student t over [2, 4]: mean 3, standard error 1, t(0.975, 1 df) = 12.706.
        assert_eq!(e.value, 3.0);
        assert!((e.hi - 3.0 - 12.706).abs() < 1e-3 && (3.0 - e.lo - 12.706).abs() < 1e-3);
    }
}
