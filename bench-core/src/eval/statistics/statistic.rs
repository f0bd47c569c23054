//! The metric vocabulary: how a reported metric aggregates its episodes ([`Statistic`]),
//! the metric itself ([`Metric`]) and its value over a group ([`Value`]). The list of
//! metrics is [`super::summary::METRICS`]; the intervals are [`super::interval`]'s.

use super::metrics::Estimate;
use crate::eval::run::record::EpisodeRecord;

/// How a metric aggregates its episodes.
#[derive(Clone, Copy)]
pub enum Statistic {
    /// The mean of a per-episode fraction in [0, 1].
    MeanFraction(fn(&EpisodeRecord) -> f64),
    /// The share of episodes where a predicate holds, over those where it is defined;
    /// `trials` names a column counting those episodes.
    Proportion {
        /// The per-episode success (None: not a trial).
        of: fn(&EpisodeRecord) -> Option<bool>,
        /// A column counting the trials, written before the rate.
        trials: Option<&'static str>,
    },
    /// Events per km driven; `count` names a column holding the total, written before
    /// the rate.
    PerKm {
        /// The per-episode count.
        of: fn(&EpisodeRecord) -> u64,
        /// The column of the total count.
        count: &'static str,
    },
    /// km driven per event (the inverse of [`Statistic::PerKm`] and of its interval;
    /// infinite where no event happened).
    KmPer(fn(&EpisodeRecord) -> u64),
    /// The median of the defined per-episode values; no interval.
    Median(fn(&EpisodeRecord) -> Option<f64>),
    /// The mean of the defined per-episode values: a ratio of sums (their total over
    /// their count), so it has the hierarchical intervals a median cannot.
    Mean(fn(&EpisodeRecord) -> Option<f64>),
}

/// A reported metric.
#[derive(Clone, Copy)]
pub struct Metric {
    /// Its column name (and `_lo`, `_hi` for its interval).
    pub name: &'static str,
    /// How it aggregates.
    pub statistic: Statistic,
    /// Whether more is better (`--fail-under` takes these; comparisons read it).
    pub higher_is_better: bool,
}

/// One metric's value over a group.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Value {
    /// The estimate (an interval of NaN where the statistic has none).
    pub estimate: Estimate,
    /// The count column's value (trials or events), where the metric has one.
    pub count: Option<u64>,
}
