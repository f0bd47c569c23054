//! Aggregation: the metrics a run reports, declared once in [`METRICS`], and the
//! [`Aggregate`] of a group of episodes that every output reads (`summary.csv`, the
//! terminal table, the leaderboard row, the gates). Fractions and rates are in [0, 1];
//! names carry their units.
//!
//! A group's point estimates pool its episodes; how its intervals are made is
//! [`super::interval`]'s.

use super::bootstrap::Design;
use super::interval;
pub use super::interval::IntervalMethod;
use super::metrics::Estimate;
pub use super::statistic::{Metric, Statistic, Value};
use crate::eval::run::outcome::Outcome;
use crate::eval::run::record::{EpisodeRecord, f6};

/// Every metric of `summary.csv`, in column order.
pub const METRICS: &[Metric] = &[
    Metric {
        name: "route_completion",
        statistic: Statistic::MeanFraction(|r| r.route_completion),
        higher_is_better: true,
    },
    Metric {
        name: "driving_score",
        statistic: Statistic::MeanFraction(|r| r.driving_score),
        higher_is_better: true,
    },
    Metric {
        name: "route_completion_assisted",
        statistic: Statistic::MeanFraction(|r| r.route_completion_assisted),
        higher_is_better: true,
    },
    Metric {
        name: "driving_score_assisted",
        statistic: Statistic::MeanFraction(|r| r.driving_score_assisted),
        higher_is_better: true,
    },
    Metric {
        name: "autonomy",
        statistic: Statistic::MeanFraction(|r| r.autonomy),
        higher_is_better: true,
    },
    Metric {
        name: "completed_rate",
        statistic: Statistic::Proportion {
            of: |r| Some(r.outcome == Outcome::Completed),
            trials: None,
        },
        higher_is_better: true,
    },
    Metric {
        name: "collisions_per_km",
        statistic: Statistic::PerKm {
            of: |r| r.collisions,
            count: "collisions",
        },
        higher_is_better: false,
    },
    Metric {
        name: "collisions_vehicle_per_km",
        statistic: Statistic::PerKm {
            of: |r| r.collisions_vehicle,
            count: "collisions_vehicle",
        },
        higher_is_better: false,
    },
    Metric {
        name: "off_road_events_per_km",
        statistic: Statistic::PerKm {
            of: |r| r.off_road_events,
            count: "off_road_events",
        },
        higher_is_better: false,
    },
    Metric {
        name: "interventions_per_km",
        statistic: Statistic::PerKm {
            of: |r| r.interventions,
            count: "interventions",
        },
        higher_is_better: false,
    },
    Metric {
        name: "km_per_intervention",
        statistic: Statistic::KmPer(|r| r.interventions),
        higher_is_better: true,
    },
    Metric {
        name: "recovery_rate",
        statistic: Statistic::Proportion {
            of: |r| r.recovered,
            trials: Some("recovery_trials"),
        },
        higher_is_better: true,
    },
    Metric {
        name: "time_to_recover_median_s",
        statistic: Statistic::Median(|r| r.time_to_recover_s),
        higher_is_better: false,
    },
];

/// Metrics that compare models rather than describe a run, so not `summary.csv`
/// columns (a new column would change every run's summary): `roadtest study report`
/// estimates them across training seeds.
pub const ACROSS_MODELS: &[Metric] = &[Metric {
    // Over the trials that recovered: a model that recovers more of the hard offsets
    // carries their longer times, so a difference in favour of the model with the
    // higher recovery rate is conservative. Read it beside `recovery_rate`.
    name: "time_to_recover_mean_s",
    statistic: Statistic::Mean(|r| r.time_to_recover_s),
    higher_is_better: false,
}];

/// The declared metric called `name`.
pub fn metric(name: &str) -> Option<&'static Metric> {
    METRICS.iter().find(|m| m.name == name)
}

/// The metric called `name`, a `summary.csv` column or one of [`ACROSS_MODELS`].
pub fn any_metric(name: &str) -> Option<&'static Metric> {
    METRICS.iter().chain(ACROSS_MODELS).find(|m| m.name == name)
}

/// Every metric's name, comma-separated (for errors that say what is known).
pub fn metric_names() -> String {
    METRICS
        .iter()
        .map(|m| m.name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Aggregates of a group of episodes.
#[derive(Debug, Clone)]
pub struct Aggregate {
    /// Episodes in the group.
    pub episodes: usize,
    /// Clusters (independent routes, base points or starts) in the group.
    pub clusters: usize,
    /// How its intervals were made.
    pub interval: IntervalMethod,
    /// Episodes a policy failure ended.
    pub policy_failures: usize,
    /// km driven in all.
    pub km: f64,
    /// Hours driven in all (simulated time).
    pub hours: f64,
    /// One value per entry of [`METRICS`], in order.
    pub values: Vec<Value>,
}

impl Aggregate {
    /// Aggregate `records`, their intervals over clusters (`by_cluster`) or over episodes.
    pub fn of(records: &[&EpisodeRecord], by_cluster: bool) -> Self {
        let km: f64 = records.iter().map(|r| r.distance_km).sum();
        let design = Design::of(records);
        let interval = interval::method_for(&design, by_cluster);
        Self {
            episodes: records.len(),
            clusters: design.clusters(),
            interval,
            policy_failures: records.iter().filter(|r| r.policy_failed()).count(),
            km,
            hours: records.iter().map(|r| r.steps as f64).sum::<f64>() * crate::world::sim::STEP_S
                / 3600.0,
            values: METRICS
                .iter()
                .map(|m| interval::value(m.statistic, records, km, &design, interval))
                .collect(),
        }
    }

    /// A metric's estimate by name.
    pub fn get(&self, name: &str) -> Option<Estimate> {
        self.value(name).map(|v| v.estimate)
    }

    /// A metric's value (estimate and count) by name.
    pub fn value(&self, name: &str) -> Option<&Value> {
        let i = METRICS.iter().position(|m| m.name == name)?;
        Some(&self.values[i])
    }

    /// A metric's estimate by name; NaN for a name [`METRICS`] does not declare.
    pub fn estimate(&self, name: &str) -> Estimate {
        self.get(name).unwrap_or(Estimate {
            value: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
        })
    }
}

/// Records grouped by condition, in order of their first episode; then "all".
pub fn by_condition(records: &[EpisodeRecord]) -> Vec<(String, Vec<&EpisodeRecord>)> {
    let mut sorted: Vec<&EpisodeRecord> = records.iter().collect();
    sorted.sort_by_key(|r| r.index);
    let mut groups: Vec<(String, Vec<&EpisodeRecord>)> = Vec::new();
    for r in &sorted {
        match groups.iter_mut().find(|(c, _)| *c == r.condition) {
            Some((_, g)) => g.push(r),
            None => groups.push((r.condition.clone(), vec![r])),
        }
    }
    groups.push(("all".to_string(), sorted));
    groups
}

/// The columns of `summary.csv`: the group's identity, then each metric's.
pub fn summary_columns() -> Vec<String> {
    let mut cols: Vec<String> = [
        "protocol",
        "condition",
        "episodes",
        "clusters",
        "interval",
        "policy_failures",
        "km",
        "hours",
    ]
    .map(String::from)
    .to_vec();
    for m in METRICS {
        match m.statistic {
            Statistic::Proportion {
                trials: Some(c), ..
            }
            | Statistic::PerKm { count: c, .. } => cols.push(c.to_string()),
            _ => {}
        }
        cols.push(m.name.to_string());
        if !matches!(m.statistic, Statistic::Median(_)) {
            cols.push(format!("{}_lo", m.name));
            cols.push(format!("{}_hi", m.name));
        }
    }
    cols
}

/// One `summary.csv` row of a group, in [`summary_columns`] order.
pub fn summary_row(protocol: &str, condition: &str, a: &Aggregate) -> Vec<String> {
    let mut row = vec![
        protocol.to_string(),
        condition.to_string(),
        a.episodes.to_string(),
        a.clusters.to_string(),
        a.interval.as_str().to_string(),
        a.policy_failures.to_string(),
        f6(a.km),
        f6(a.hours),
    ];
    for (m, v) in METRICS.iter().zip(&a.values) {
        if let Some(c) = v.count {
            row.push(c.to_string());
        }
        row.push(f6(v.estimate.value));
        if !matches!(m.statistic, Statistic::Median(_)) {
            row.push(f6(v.estimate.lo));
            row.push(f6(v.estimate.hi));
        }
    }
    row
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::statistics::metrics::{self, CONFIDENCE};

    fn rec(index: usize, completion: f64, collisions: u64, km: f64) -> EpisodeRecord {
        let mut r = EpisodeRecord {
            index,
            condition: "c".into(),
            route_length_m: 100.0,
            progress_m: 100.0 * completion,
            progress_unassisted_m: 100.0 * completion,
            distance_km: km,
            collisions_pole: collisions,
            collisions_unassisted: collisions,
            steps: 200,
            outcome: if completion == 1.0 {
                Outcome::Completed
            } else {
                Outcome::Timeout
            },
            ..EpisodeRecord::default()
        };
        r.finish();
        r
    }

    #[test]
    fn aggregates_of_hand_built_episodes() {
        let rs = [rec(0, 1.0, 0, 0.5), rec(1, 0.5, 2, 1.5)];
        let refs: Vec<&EpisodeRecord> = rs.iter().collect();
        let a = Aggregate::of(&refs, false);
        assert_eq!((a.episodes, a.km), (2, 2.0));
        assert!((a.estimate("route_completion").value - 0.75).abs() < 1e-12);
        // Driving scores 1 and 0.5 x 0.65^2.
        let ds = (1.0 + 0.5 * 0.65 * 0.65) / 2.0;
        assert!((a.estimate("driving_score").value - ds).abs() < 1e-12);
        assert_eq!(a.estimate("collisions_per_km").value, 1.0, "2 over 2 km");
        assert_eq!(a.estimate("completed_rate").value, 0.5);
        assert!(a.estimate("recovery_rate").value.is_nan(), "no trials");
        assert!(a.get("no_such_metric").is_none());
        // 200 steps of 50 ms each, twice: 20 s.
        assert!((a.hours - 20.0 / 3600.0).abs() < 1e-12);
        assert!(
            a.estimate("km_per_intervention").value.is_infinite(),
            "no intervention: unbounded"
        );
        let mut r = rec(2, 1.0, 0, 4.0);
        r.interventions_deviation = 2;
        r.finish();
        let b = Aggregate::of(&[&r], false);
        let rate = b.estimate("interventions_per_km");
        let per = b.estimate("km_per_intervention");
        assert_eq!(per.value, 2.0, "4 km over 2 interventions");
        assert!((per.lo - 1.0 / rate.hi).abs() < 1e-12 && (per.hi - 1.0 / rate.lo).abs() < 1e-12);
        let row = summary_row("p", "all", &a);
        assert_eq!(row.len(), summary_columns().len());
    }

    #[test]
    fn summary_columns_keep_their_published_order() {
        assert_eq!(
            summary_columns().join(","),
            "protocol,condition,episodes,clusters,interval,policy_failures,km,hours,route_completion,route_completion_lo,route_completion_hi,driving_score,driving_score_lo,driving_score_hi,route_completion_assisted,route_completion_assisted_lo,route_completion_assisted_hi,driving_score_assisted,driving_score_assisted_lo,driving_score_assisted_hi,autonomy,autonomy_lo,autonomy_hi,completed_rate,completed_rate_lo,completed_rate_hi,collisions,collisions_per_km,collisions_per_km_lo,collisions_per_km_hi,collisions_vehicle,collisions_vehicle_per_km,collisions_vehicle_per_km_lo,collisions_vehicle_per_km_hi,off_road_events,off_road_events_per_km,off_road_events_per_km_lo,off_road_events_per_km_hi,interventions,interventions_per_km,interventions_per_km_lo,interventions_per_km_hi,km_per_intervention,km_per_intervention_lo,km_per_intervention_hi,recovery_trials,recovery_rate,recovery_rate_lo,recovery_rate_hi,time_to_recover_median_s"
        );
    }

    /// `n` routes in each of two towns, route `i` completed when `done(town, i)`, each
    /// driven under two seeds with the same result.
    fn design(n: usize, done: impl Fn(usize, usize) -> bool) -> Vec<EpisodeRecord> {
        let mut out = Vec::new();
        for town in 0..2 {
            for route in 0..n {
                for seed in 0..2 {
                    let mut r = rec(out.len(), if done(town, route) { 1.0 } else { 0.5 }, 0, 0.4);
                    (r.town, r.route, r.seed) = (format!("t{town}"), route, seed);
                    out.push(r);
                }
            }
        }
        out
    }

    #[test]
    fn headline_intervals_resample_routes_not_episodes() {
        // 12 routes per town, 3 of each town's routes fail under both seeds: 48
        // episodes but 24 independent routes, so the interval is wider than Wilson's
        // over 48 episodes and near Wilson's over 24 routes.
        let rs = design(12, |_, i| i >= 3);
        let refs: Vec<&EpisodeRecord> = rs.iter().collect();
        let a = Aggregate::of(&refs, true);
        assert_eq!(
            (a.episodes, a.clusters, a.interval),
            (48, 24, IntervalMethod::ClusterBootstrap)
        );
        let e = a.estimate("completed_rate");
        assert_eq!(e.value, 0.75);
        let episodes = metrics::wilson(36, 48, CONFIDENCE);
        let routes = metrics::wilson(18, 24, CONFIDENCE);
        assert!(
            e.hi - e.lo > 1.2 * (episodes.hi - episodes.lo),
            "{e:?} vs {episodes:?}"
        );
        assert!(
            ((e.hi - e.lo) - (routes.hi - routes.lo)).abs() < 0.1,
            "{e:?} vs {routes:?}"
        );
        // Per episode, as for a recovery cell: the classical interval.
        let p = Aggregate::of(&refs, false).estimate("completed_rate");
        assert_eq!((p.lo, p.hi), (episodes.lo, episodes.hi));
    }

    #[test]
    fn without_spread_or_clusters_the_interval_falls_back_to_clusters() {
        // Every route completed: the resamples never vary, so the interval is Wilson's
        // over the 24 routes, not [1, 1] and not Wilson's over 48 episodes.
        let rs = design(12, |_, _| true);
        let refs: Vec<&EpisodeRecord> = rs.iter().collect();
        let a = Aggregate::of(&refs, true);
        let z2 = 1.959964f64.powi(2);
        for name in ["completed_rate", "route_completion"] {
            let e = a.estimate(name);
            assert!(
                e.value == 1.0 && e.hi == 1.0 && (e.lo - 24.0 / (24.0 + z2)).abs() < 1e-5,
                "{name} {e:?}"
            );
        }
        // No collision in 19.2 km: Garwood's exact interval, not [0, 0].
        let c = a.estimate("collisions_per_km");
        let g = metrics::garwood(0, 19.2, CONFIDENCE);
        assert!(
            c.value == 0.0 && c.lo == 0.0 && (c.hi - g.hi).abs() < 1e-9,
            "{c:?}"
        );
        // Two routes in all: too few clusters to resample.
        let few = design(1, |t, _| t == 0);
        let refs: Vec<&EpisodeRecord> = few.iter().collect();
        let f = Aggregate::of(&refs, true);
        assert_eq!(
            (f.clusters, f.interval),
            (2, IntervalMethod::ClassicalOverClusters)
        );
        let w = metrics::wilson_of(0.5, 2.0, CONFIDENCE);
        assert_eq!(f.estimate("completed_rate"), w);
    }

    #[test]
    fn per_km_intervals_are_never_narrower_than_garwood() {
        let mut rs = design(12, |_, _| true);
        rs[0].collisions_pole = 1;
        rs[0].finish();
        let refs: Vec<&EpisodeRecord> = rs.iter().collect();
        let e = Aggregate::of(&refs, true).estimate("collisions_per_km");
        let g = metrics::garwood(1, 19.2, CONFIDENCE);
        assert!(e.lo <= g.lo && e.hi >= g.hi, "{e:?} vs {g:?}");
    }
}
