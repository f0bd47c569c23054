//! A run's report: one value derived once from its episode records — the aggregates per
//! condition and overall, and the recovery grid for recovery protocols — with one sink per
//! output (`summary.csv`, the terminal table, the recovery files). criterion's split:
//! measuring produced the records; this only analyses them.

use crate::eval::run::protocol::Protocol;
use crate::eval::run::record::{EpisodeRecord, episodes_csv};
use crate::eval::statistics::metrics::Estimate;
use crate::eval::statistics::recovery::RecoveryGrid;
use crate::eval::statistics::summary::{
    Aggregate, IntervalMethod, by_condition, summary_columns, summary_row,
};

/// What a run's outputs say, derived from its records.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// The protocol's name.
    pub protocol: String,
    /// Aggregates per condition, in order of first episode, then `all`.
    pub groups: Vec<(String, Aggregate)>,
    /// The recovery grid (recovery protocols only).
    pub recovery: Option<RecoveryGrid>,
    /// A free drive: no route, so distance and time driven per intervention are the
    /// headline, not route completion.
    pub free_drive: bool,
    /// The protocol has other vehicles: the table shows vehicle collisions.
    pub traffic: bool,
    /// Every record, sorted by episode index.
    pub records: Vec<EpisodeRecord>,
}

impl RunReport {
    /// The report of `records` under `protocol`.
    pub fn new(protocol: &Protocol, records: &[EpisodeRecord]) -> Self {
        // A recovery condition is one offset: one trial per base point and seed, so its
        // interval is per cell (Wilson over its trials); every other group resamples
        // clusters.
        let per_cell = protocol.recovery().is_some();
        let groups: Vec<(String, Aggregate)> = by_condition(records)
            .into_iter()
            .map(|(c, g)| {
                let by_cluster = !per_cell || c == "all";
                let a = Aggregate::of(&g, by_cluster);
                (c, a)
            })
            .collect();
        let mut sorted = records.to_vec();
        sorted.sort_by_key(|r| r.index);
        let recovery = protocol.recovery().map(|_| {
            let overall = groups.last().expect("the `all` group is always there");
            RecoveryGrid::of(records, &overall.1)
        });
        Self {
            protocol: protocol.protocol.name.clone(),
            groups,
            recovery,
            free_drive: protocol.is_free_drive(),
            traffic: protocol.traffic.is_some(),
            records: sorted,
        }
    }

    /// The aggregate over every episode.
    pub fn overall(&self) -> &Aggregate {
        &self
            .groups
            .last()
            .expect("the `all` group is always there")
            .1
    }

    /// `episodes.csv`.
    pub fn episodes_csv(&self) -> String {
        episodes_csv(&self.records)
    }

    /// `summary.csv`: one row per condition and one for `all`.
    pub fn summary_csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(summary_columns())
            .expect("a row serialises to memory");
        for (condition, a) in &self.groups {
            w.write_record(summary_row(&self.protocol, condition, a))
                .expect("a row serialises to memory");
        }
        String::from_utf8(w.into_inner().expect("in memory")).expect("utf-8")
    }

    /// The readable summary table for a terminal.
    pub fn table(&self) -> String {
        let overall = self.overall();
        if let Some(grid) = &self.recovery {
            let trials = overall
                .value("recovery_rate")
                .and_then(|v| v.count)
                .unwrap_or(0);
            return format!(
                "{}overall recovery rate {} over {} trials; median time-to-recover {:.2} s; {} policy failures\n{}",
                grid.table(),
                fmt_est(&overall.estimate("recovery_rate"), 3),
                trials,
                overall.estimate("time_to_recover_median_s").value,
                overall.policy_failures,
                interval_line(overall, "base points")
            );
        }
        if self.free_drive {
            return self.free_drive_table();
        }
        // With traffic, vehicle collisions get their own column after the props'.
        let vehicle_col = |text: String| {
            if self.traffic {
                format!("{text:<22} ")
            } else {
                String::new()
            }
        };
        let mut s = format!(
            "{:<14} {:>5} {:>4} {:>7}  {:<24} {:<24} {:<22} {}{:<22} {:<22} {:<24}\n",
            "condition",
            "eps",
            "clus",
            "km",
            "route completion",
            "completion w/ driver",
            "collisions/km",
            vehicle_col("vehicle coll./km".into()),
            "off-road/km",
            "interventions/km",
            "driving score"
        );
        for (condition, a) in &self.groups {
            s.push_str(&format!(
                "{:<14} {:>5} {:>4} {:>7.2}  {:<24} {:<24} {:<22} {}{:<22} {:<22} {:<24}\n",
                condition,
                a.episodes,
                a.clusters,
                a.km,
                fmt_est(&a.estimate("route_completion"), 3),
                fmt_est(&a.estimate("route_completion_assisted"), 3),
                fmt_est(&a.estimate("collisions_per_km"), 2),
                vehicle_col(fmt_est(&a.estimate("collisions_vehicle_per_km"), 2)),
                fmt_est(&a.estimate("off_road_events_per_km"), 2),
                fmt_est(&a.estimate("interventions_per_km"), 2),
                fmt_est(&a.estimate("driving_score"), 3)
            ));
        }
        s.push_str(&interval_line(overall, "routes"));
        s.push_str(&policy_failures_line(overall));
        s
    }

    fn free_drive_table(&self) -> String {
        let mut s = format!(
            "{:<14} {:>5} {:>7} {:>6}  {:<22} {:<24} {:<22} {:<22}\n",
            "condition",
            "eps",
            "km",
            "hours",
            "interventions/km",
            "km per intervention",
            "collisions/km",
            "off-road/km"
        );
        for (condition, a) in &self.groups {
            s.push_str(&format!(
                "{:<14} {:>5} {:>7.2} {:>6.2}  {:<22} {:<24} {:<22} {:<22}\n",
                condition,
                a.episodes,
                a.km,
                a.hours,
                fmt_est(&a.estimate("interventions_per_km"), 2),
                fmt_est(&a.estimate("km_per_intervention"), 2),
                fmt_est(&a.estimate("collisions_per_km"), 2),
                fmt_est(&a.estimate("off_road_events_per_km"), 2),
            ));
        }
        s.push_str(&interval_line(self.overall(), "starts"));
        s.push_str(&policy_failures_line(self.overall()));
        s
    }
}

/// Which interval the table shows, and over what.
fn interval_line(a: &Aggregate, clusters: &str) -> String {
    let how = match a.interval {
        IntervalMethod::ClusterBootstrap => {
            format!("cluster bootstrap over {} {clusters}, by town", a.clusters)
        }
        IntervalMethod::ClassicalOverClusters => format!(
            "classical over {} {clusters} (too few to resample)",
            a.clusters
        ),
        IntervalMethod::PerEpisode => "per episode".to_string(),
    };
    format!("95 % intervals: {how} (docs/evaluation.md)\n")
}

fn policy_failures_line(a: &Aggregate) -> String {
    if a.policy_failures == 0 {
        return String::new();
    }
    format!(
        "{} episodes ended in a policy failure (see failure_reason in episodes.csv)\n",
        a.policy_failures
    )
}

/// `value [lo, hi]` with `digits` decimals (`inf` for an unbounded one); `-` where there
/// is no value.
pub fn fmt_est(e: &Estimate, digits: usize) -> String {
    if e.value.is_nan() {
        return "-".into();
    }
    if !e.lo.is_nan() {
        format!("{:.d$} [{:.d$}, {:.d$}]", e.value, e.lo, e.hi, d = digits)
    } else {
        format!("{:.d$}", e.value, d = digits)
    }
}
