//! What a study's finished cells say, computed once: [`StudyResults`]. The sinks
//! ([`super::sinks`]) only format it.
//!
//! - Each cell's own estimate of every metric per evaluation (what its run's
//!   `summary.csv` says).
//! - Per setting (the cell's axes without the training seed), evaluation and metric: the
//!   mean over training seeds with the hierarchical interval of [`super::across_models`].
//! - Where the study varies data minutes: a power law per series and headline metric.
//! - For recovery evaluations: the recovery rate by |offset| per setting.
//! - Where the study evaluates perturbations: their paired effects ([`super::effects`]).
//! - Where settings differ other than by data size: each against the reference
//!   ([`super::contrasts`]).

use super::StudyError;
use super::across_models::{self, PowerLaw, SeedEstimate};
use super::contrasts::{self, Contrast};
use super::effects::{self, Effect};
use super::finished::{Estimates, Finished, Heads, Setting, stream};
use super::plan::{Cell, NO_PERTURB, Study, eval_label, eval_labels};
use crate::eval::run::record::f6;
use crate::eval::statistics::metrics::Estimate;
use crate::eval::statistics::summary::{self, Metric, Statistic};
use crate::eval::{Aggregate, EpisodeRecord, METRICS};

/// The metrics the plots, fits and report.md show for a route evaluation ...
const ROUTE_HEADLINE: &[&str] = &["route_completion", "interventions_per_km"];
/// ... and for a recovery evaluation (its episodes end at the window: route completion
/// and interventions mean nothing there). At a recovery rate near 1 the time to recover
/// is what still tells models apart.
const RECOVERY_HEADLINE: &[&str] = &["recovery_rate", "time_to_recover_mean_s"];

/// One cell's own estimate of one metric on one evaluation.
pub struct CellRow<'a> {
    /// The cell.
    pub cell: &'a Cell,
    /// The evaluation label.
    pub evaluation: String,
    /// The metric.
    pub metric: &'static str,
    /// The run's own estimate and interval.
    pub estimate: Estimate,
    /// Episodes behind it.
    pub episodes: usize,
}

/// One setting's estimate across training seeds of one metric on one evaluation.
pub struct SettingRow<'a> {
    /// The setting's first cell (its axes).
    pub cell: &'a Cell,
    /// The evaluation label.
    pub evaluation: String,
    /// The metric.
    pub metric: &'static str,
    /// The mean over training seeds with its hierarchical interval.
    pub estimate: SeedEstimate,
    /// Episodes of all its models.
    pub episodes: usize,
}

/// A power law of one series (collection and inputs) on one evaluation's metric.
pub struct Fit {
    /// The series: the collection and input set.
    pub series: String,
    /// The evaluation label.
    pub evaluation: String,
    /// The metric.
    pub metric: &'static str,
    /// The fit.
    pub law: PowerLaw,
    /// Settings fitted.
    pub points: usize,
    /// The fewest training seeds behind a fitted setting.
    pub seeds: usize,
}

/// A line of a chart: a name and its points with their estimates.
pub type Line = (String, Vec<(f64, SeedEstimate)>);

/// One headline metric of one evaluation against data minutes, a line per series.
pub struct MinutesPlot {
    /// The evaluation label.
    pub evaluation: String,
    /// The metric.
    pub metric: &'static Metric,
    /// Per series, (minutes, estimate) in the study's order.
    pub lines: Vec<Line>,
}

/// Recovery rate against |dy| on one recovery evaluation, a line per setting.
pub struct OffsetsPlot {
    /// The evaluation label.
    pub evaluation: String,
    /// Per setting, (|dy| in m, estimate over its models).
    pub lines: Vec<Line>,
}

/// Everything a study's report says, computed once from its finished cells.
pub struct StudyResults<'a> {
    /// The study.
    pub study: &'a Study,
    /// The settings with their finished models, in the study's order.
    pub settings: Vec<Setting<'a>>,
    /// `cells.csv`'s rows.
    pub cell_rows: Vec<CellRow<'a>>,
    /// `settings.csv`'s rows.
    pub setting_rows: Vec<SettingRow<'a>>,
    /// The same estimates, by (setting, evaluation, metric).
    pub estimates: Estimates,
    /// The power laws, where the study varies data minutes (None: it does not).
    pub fits: Option<Vec<Fit>>,
    /// The metric-against-minutes plots (with `fits`).
    pub minutes_plots: Vec<MinutesPlot>,
    /// Recovery by offset, per recovery evaluation.
    pub offsets: Vec<OffsetsPlot>,
    /// The perturbations paired with the protocol as it is (empty: none).
    pub perturbs: Vec<&'a str>,
    /// Their paired effects.
    pub effects: Vec<Effect>,
    /// The headline metrics of report.md's main table: the protocols as they are when
    /// there are effects, else every evaluation.
    pub main_heads: Heads,
    /// Each setting against the reference (studies without a minutes axis).
    pub contrasts: Vec<Contrast>,
}

/// The headline metrics of evaluation `label`: a recovery one if its episodes are
/// recovery trials.
fn headline(label: &str, finished: &[Finished]) -> &'static [&'static str] {
    let recovery = finished
        .iter()
        .any(|f| f.runs[label].iter().any(|r| r.recovered.is_some()));
    if recovery {
        RECOVERY_HEADLINE
    } else {
        ROUTE_HEADLINE
    }
}

/// The metrics with a hierarchical estimate: ratios of sums, not the median, and not km
/// per intervention (infinite for a model without one, so a mean over seeds would mean
/// nothing; interventions per km carries the same information).
fn ratio_metrics() -> impl Iterator<Item = &'static Metric> {
    METRICS
        .iter()
        .chain(summary::ACROSS_MODELS)
        .filter(|m| !matches!(m.statistic, Statistic::Median(_) | Statistic::KmPer(_)))
}

/// The series a setting's minutes belong to: its collection and input set.
pub fn series_key(c: &Cell) -> String {
    let mut parts = vec![c.collection.clone()];
    parts.extend(c.inputs.clone());
    parts.join("-")
}

impl<'a> StudyResults<'a> {
    /// Everything the report says about `finished`, the done cells of `study`.
    pub fn compute(study: &'a Study, finished: &'a [Finished<'a>]) -> Result<Self, StudyError> {
        let labels = eval_labels(study);
        let heads: Heads = labels
            .iter()
            .map(|l| (l.clone(), headline(l, finished)))
            .collect();
        let cell_rows = cell_rows(finished);
        let settings = group_settings(finished);
        let (setting_rows, estimates) = across_seeds(&settings, &labels);
        let (fits, minutes_plots) = if study.has_minutes_axis() {
            let (f, p) = minutes(&settings, &heads, &estimates);
            (Some(f), p)
        } else {
            (None, Vec::new())
        };
        let offsets = labels
            .iter()
            .filter_map(|l| offsets(l, &settings))
            .collect();
        let perturbs = effects::perturbations(study);
        let effects = if perturbs.is_empty() {
            Vec::new()
        } else {
            effects::compute(study, &settings, &heads)?
        };
        let as_is: Vec<String> = (study.file.study.protocols.iter())
            .map(|p| eval_label(p, NO_PERTURB))
            .collect();
        let main_heads: Heads = heads
            .iter()
            .filter(|(l, _)| effects.is_empty() || as_is.contains(l))
            .cloned()
            .collect();
        let contrasts = if study.has_minutes_axis() {
            Vec::new()
        } else {
            contrasts::compute(&settings, &main_heads, &estimates)
        };
        Ok(Self {
            study,
            settings,
            cell_rows,
            setting_rows,
            estimates,
            fits,
            minutes_plots,
            offsets,
            perturbs,
            effects,
            main_heads,
            contrasts,
        })
    }

    /// The study's name.
    pub fn name(&self) -> &str {
        &self.study.file.study.name
    }

    /// The estimate of `setting` on `evaluation`'s `metric`, where it is defined.
    pub fn estimate(&self, setting: &str, evaluation: &str, metric: &str) -> Option<&SeedEstimate> {
        let e = self.setting_rows.iter().find(|r| {
            r.cell.setting() == setting && r.evaluation == evaluation && r.metric == metric
        })?;
        (!e.estimate.value.is_nan()).then_some(&e.estimate)
    }
}

fn cell_rows<'a>(finished: &'a [Finished<'a>]) -> Vec<CellRow<'a>> {
    let mut rows = Vec::new();
    for f in finished {
        for (label, records) in &f.runs {
            let refs: Vec<&EpisodeRecord> = records.iter().collect();
            let agg = Aggregate::of(&refs, true);
            for m in METRICS {
                rows.push(CellRow {
                    cell: f.cell,
                    evaluation: label.clone(),
                    metric: m.name,
                    estimate: agg.estimate(m.name),
                    episodes: records.len(),
                });
            }
        }
    }
    rows
}

/// Finished cells grouped by setting, in the study's order.
fn group_settings<'a>(finished: &'a [Finished<'a>]) -> Vec<Setting<'a>> {
    let mut settings: Vec<Setting<'a>> = Vec::new();
    for f in finished {
        match settings
            .iter_mut()
            .find(|(c, _)| c.setting() == f.cell.setting())
        {
            Some((_, v)) => v.push(f),
            None => settings.push((f.cell, vec![f])),
        }
    }
    settings
}

fn across_seeds<'a>(
    settings: &[Setting<'a>],
    labels: &[String],
) -> (Vec<SettingRow<'a>>, Estimates) {
    let mut rows = Vec::new();
    let mut estimates = Estimates::new();
    for (cell, group) in settings {
        for label in labels {
            let models: Vec<Vec<&EpisodeRecord>> = group
                .iter()
                .map(|f| f.runs[label].iter().collect())
                .collect();
            let episodes: usize = models.iter().map(Vec::len).sum();
            for m in ratio_metrics() {
                let stream = stream(&[&cell.setting(), label, m.name]);
                let Some(e) = across_models::across_seeds(m, &models, stream) else {
                    continue;
                };
                estimates.insert((cell.setting(), label.clone(), m.name), e.clone());
                rows.push(SettingRow {
                    cell,
                    evaluation: label.clone(),
                    metric: m.name,
                    estimate: e,
                    episodes,
                });
            }
        }
    }
    (rows, estimates)
}

/// The power law per series and headline metric, and the plots of metric against minutes.
fn minutes(
    settings: &[Setting],
    heads: &Heads,
    estimates: &Estimates,
) -> (Vec<Fit>, Vec<MinutesPlot>) {
    let mut series_names: Vec<String> = Vec::new();
    for (c, _) in settings {
        if !series_names.contains(&series_key(c)) {
            series_names.push(series_key(c));
        }
    }
    let mut fits = Vec::new();
    let mut plots = Vec::new();
    for (label, names) in heads {
        for &name in names.iter() {
            let m = summary::any_metric(name).expect("headline metrics are declared");
            let mut lines = Vec::new();
            for s in &series_names {
                let points: Vec<(f64, SeedEstimate)> = settings
                    .iter()
                    .filter(|(c, _)| series_key(c) == *s)
                    .filter_map(|(c, _)| {
                        let minutes = c.minutes?;
                        let e = estimates.get(&(c.setting(), label.clone(), name))?;
                        (!e.value.is_nan()).then(|| (minutes, e.clone()))
                    })
                    .collect();
                if points.is_empty() {
                    continue;
                }
                let xs: Vec<f64> = points.iter().map(|p| p.0).collect();
                let es: Vec<SeedEstimate> = points.iter().map(|p| p.1.clone()).collect();
                if let Some(law) = across_models::power_law(m, &xs, &es) {
                    fits.push(Fit {
                        series: s.clone(),
                        evaluation: label.clone(),
                        metric: name,
                        law,
                        points: xs.len(),
                        seeds: es.iter().map(|e| e.seeds).min().unwrap_or(0),
                    });
                }
                lines.push((s.clone(), points));
            }
            if !lines.is_empty() {
                plots.push(MinutesPlot {
                    evaluation: label.clone(),
                    metric: m,
                    lines,
                });
            }
        }
    }
    (fits, plots)
}

/// Recovery rate against |dy| on evaluation `label`, one line per setting; None where the
/// evaluation has no offsets or a setting's models share none.
fn offsets(label: &str, settings: &[Setting]) -> Option<OffsetsPlot> {
    let rate = summary::metric("recovery_rate").expect("declared");
    let mut lines = Vec::new();
    for (cell, group) in settings {
        let mut offsets: Vec<f64> = group
            .iter()
            .flat_map(|f| f.runs[label].iter().filter_map(|r| r.dy_m.map(f64::abs)))
            .collect();
        offsets.sort_by(f64::total_cmp);
        offsets.dedup();
        let mut points = Vec::new();
        for &dy in &offsets {
            let models: Vec<Vec<&EpisodeRecord>> = group
                .iter()
                .map(|f| {
                    f.runs[label]
                        .iter()
                        .filter(|r| r.dy_m.is_some_and(|d| d.abs() == dy))
                        .collect()
                })
                .collect();
            let stream = stream(&[&cell.setting(), label, "dy", &f6(dy)]);
            points.push((dy, across_models::across_seeds(rate, &models, stream)?));
        }
        if !points.is_empty() {
            lines.push((cell.setting(), points));
        }
    }
    (!lines.is_empty()).then(|| OffsetsPlot {
        evaluation: label.to_string(),
        lines,
    })
}

#[cfg(test)]
#[path = "results_tests.rs"]
mod tests;
