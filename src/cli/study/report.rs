//! `roadtest study report`: join a study's finished cells into tables and plots.
//!
//! - `cells.csv`: one row per cell, evaluation and metric (the run's own estimate and
//!   interval, as its summary.csv has it).
//! - `settings.csv`: one row per setting (the cell's axes without the training seed),
//!   evaluation and metric: the mean over training seeds with the hierarchical interval
//!   of `bench_core::eval::scaling`.
//! - `power_law.csv` and `EVAL-METRIC.png/.svg` where the study varies data minutes:
//!   the fitted slope with its interval, and the metric against minutes on a log axis.
//! - `offsets-EVAL.png/.svg` for recovery evaluations: recovery rate by |offset|.
//! - `perturb_effects.csv`, `perturb-PROTOCOL-METRIC.png/.svg` where the study evaluates
//!   perturbations: their paired effects ([`super::effects`]).
//! - `differences.csv` where settings differ other than by data size: each setting
//!   against the reference ([`super::contrasts`]).
//! - `report.md`: the headline metrics as a table, for a README.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context as _, Result};
use bench_core::eval::record::f6;
use bench_core::eval::scaling::{self, PowerLaw, SeedEstimate};
use bench_core::eval::summary::{self, Metric, Statistic};
use bench_core::eval::{Aggregate, EpisodeRecord, METRICS, parse_episodes_csv};
use bench_core::viz::{Legend, LineChart, Series, chart};

use super::plan::{Cell, NO_PERTURB, Study, minutes_label};
use super::run::{CELL_DONE, eval_label};
use super::{contrasts, effects};

/// The metrics the plots, fits and report.md show for a route evaluation ...
const ROUTE_HEADLINE: &[&str] = &["route_completion", "interventions_per_km"];
/// ... and for a recovery evaluation (its episodes end at the window: route completion
/// and interventions mean nothing there). At a recovery rate near 1 the time to recover
/// is what still tells models apart.
const RECOVERY_HEADLINE: &[&str] = &["recovery_rate", "time_to_recover_mean_s"];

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

/// A finished cell's episodes, by evaluation label.
pub(super) struct Finished<'a> {
    pub cell: &'a Cell,
    pub runs: BTreeMap<String, Vec<EpisodeRecord>>,
}

fn load<'a>(study: &'a Study, out: &Path, labels: &[String]) -> Result<Vec<Finished<'a>>> {
    let mut done = Vec::new();
    for cell in &study.cells {
        let dir = out.join("cells").join(&cell.name);
        if !dir.join(CELL_DONE).exists() {
            continue;
        }
        let mut runs = BTreeMap::new();
        for label in labels {
            let path = dir.join("eval").join(label).join("episodes.csv");
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("{}: cannot read", path.display()))?;
            let records = parse_episodes_csv(&text, &path.display().to_string())?;
            runs.insert(label.clone(), records);
        }
        done.push(Finished { cell, runs });
    }
    Ok(done)
}

/// A stable stream number for a setting's resampling.
pub(super) fn stream(parts: &[&str]) -> u64 {
    bench_core::seed::fnv1a(parts.join("\u{1f}").as_bytes())
}

pub(super) fn num(v: f64) -> String {
    if v.is_nan() { String::new() } else { f6(v) }
}

/// What a report found: written files and the cells it joined.
pub struct Written {
    pub cells_done: usize,
    pub files: Vec<String>,
}

/// Write the report of `study` (its folder `out`) into `dir`.
pub fn write(study: &Study, out: &Path, dir: &Path) -> Result<Written> {
    let labels = super::run::eval_labels(study);
    let finished = load(study, out, &labels)?;
    let heads: Vec<(String, &'static [&'static str])> = labels
        .iter()
        .map(|l| (l.clone(), headline(l, &finished)))
        .collect();
    let mut files = Vec::new();
    let mut put = |name: &str, bytes: &[u8]| -> Result<()> {
        bench_core::fsutil::write(&dir.join(name), bytes)?;
        files.push(dir.join(name).display().to_string());
        Ok(())
    };

    // cells.csv
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "study",
        "cell",
        "setting",
        "collection",
        "inputs",
        "minutes",
        "training_seed",
        "evaluation",
        "metric",
        "value",
        "lo",
        "hi",
        "episodes",
    ])?;
    for f in &finished {
        let c = f.cell;
        for (label, records) in &f.runs {
            let refs: Vec<&EpisodeRecord> = records.iter().collect();
            let agg = Aggregate::of(&refs, true);
            for m in METRICS {
                let e = agg.estimate(m.name);
                w.write_record([
                    study.file.study.name.clone(),
                    c.name.clone(),
                    c.setting(),
                    c.collection.clone(),
                    c.inputs.clone().unwrap_or_default(),
                    minutes_label(c.minutes),
                    c.training_seed.to_string(),
                    label.clone(),
                    m.name.to_string(),
                    num(e.value),
                    num(e.lo),
                    num(e.hi),
                    records.len().to_string(),
                ])?;
            }
        }
    }
    put("cells.csv", &w.into_inner()?)?;

    // settings.csv: group finished cells by setting, in the study's order.
    let mut settings: Vec<(&Cell, Vec<&Finished>)> = Vec::new();
    for f in &finished {
        match settings
            .iter_mut()
            .find(|(c, _)| c.setting() == f.cell.setting())
        {
            Some((_, v)) => v.push(f),
            None => settings.push((f.cell, vec![f])),
        }
    }
    let mut estimates: BTreeMap<(String, String, &'static str), SeedEstimate> = BTreeMap::new();
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "study",
        "setting",
        "collection",
        "inputs",
        "minutes",
        "evaluation",
        "metric",
        "value",
        "lo",
        "hi",
        "training_seeds",
        "episodes",
    ])?;
    for (cell, group) in &settings {
        for label in &labels {
            let models: Vec<Vec<&EpisodeRecord>> = group
                .iter()
                .map(|f| f.runs[label].iter().collect())
                .collect();
            let episodes: usize = models.iter().map(Vec::len).sum();
            for m in ratio_metrics() {
                let Some(e) =
                    scaling::across_seeds(m, &models, stream(&[&cell.setting(), label, m.name]))
                else {
                    continue;
                };
                w.write_record([
                    study.file.study.name.clone(),
                    cell.setting(),
                    cell.collection.clone(),
                    cell.inputs.clone().unwrap_or_default(),
                    minutes_label(cell.minutes),
                    label.clone(),
                    m.name.to_string(),
                    num(e.value),
                    num(e.lo),
                    num(e.hi),
                    e.seeds.to_string(),
                    episodes.to_string(),
                ])?;
                estimates.insert((cell.setting(), label.clone(), m.name), e);
            }
        }
    }
    put("settings.csv", &w.into_inner()?)?;

    // Data size: the power law per series (collection and inputs) and its plot.
    let series_key = |c: &Cell| {
        let mut parts = vec![c.collection.clone()];
        parts.extend(c.inputs.clone());
        parts.join("-")
    };
    let mut series_names: Vec<String> = Vec::new();
    for (c, _) in &settings {
        if !series_names.contains(&series_key(c)) {
            series_names.push(series_key(c));
        }
    }
    let mut fits: Vec<(String, String, &'static str, PowerLaw, usize)> = Vec::new();
    if study.has_minutes_axis() {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record([
            "study",
            "series",
            "evaluation",
            "metric",
            "fitted_to",
            "slope",
            "slope_lo",
            "slope_hi",
            "per_doubling",
            "points",
            "training_seeds",
            "points_at_floor",
        ])?;
        for (label, names) in &heads {
            for &name in names.iter() {
                let m = summary::any_metric(name).expect("declared");
                let mut lines = Vec::new();
                for s in &series_names {
                    let points: Vec<(f64, &SeedEstimate)> = settings
                        .iter()
                        .filter(|(c, _)| series_key(c) == *s && c.minutes.is_some())
                        .filter_map(|(c, _)| {
                            let e = estimates.get(&(c.setting(), label.clone(), name))?;
                            (!e.value.is_nan()).then_some((c.minutes.unwrap(), e))
                        })
                        .collect();
                    if points.is_empty() {
                        continue;
                    }
                    let xs: Vec<f64> = points.iter().map(|p| p.0).collect();
                    let es: Vec<SeedEstimate> = points.iter().map(|p| p.1.clone()).collect();
                    let seeds = es.iter().map(|e| e.seeds).min().unwrap_or(0);
                    if let Some(fit) = scaling::power_law(m, &xs, &es) {
                        let share = scaling::fit_target(m, 0.25) != 0.25;
                        w.write_record([
                            study.file.study.name.clone(),
                            s.clone(),
                            label.clone(),
                            name.to_string(),
                            (if share {
                                format!("1 - {name}")
                            } else {
                                name.to_string()
                            }),
                            num(fit.slope),
                            num(fit.lo),
                            num(fit.hi),
                            num(fit.per_doubling),
                            xs.len().to_string(),
                            seeds.to_string(),
                            fit.at_floor.to_string(),
                        ])?;
                        fits.push((s.clone(), label.clone(), name, fit.clone(), seeds));
                    }
                    lines.push((s.clone(), points));
                }
                if lines.is_empty() {
                    continue;
                }
                let chart = minutes_chart(study, label, m, &lines, &fits);
                put(&format!("{label}-{name}.png"), &chart::png(&chart)?)?;
                put(
                    &format!("{label}-{name}.svg"),
                    chart::svg(&chart)?.as_bytes(),
                )?;
            }
        }
        put("power_law.csv", &w.into_inner()?)?;
    }

    // Recovery by offset, per setting.
    for label in &labels {
        if let Some(chart) = offsets_chart(study, label, &settings) {
            put(&format!("offsets-{label}.png"), &chart::png(&chart)?)?;
            put(
                &format!("offsets-{label}.svg"),
                chart::svg(&chart)?.as_bytes(),
            )?;
        }
    }

    // Evaluation-time perturbations: paired effects against the protocol as it is.
    let perturbs = effects::perturbations(study);
    let effects = if perturbs.is_empty() {
        Vec::new()
    } else {
        effects::compute(study, &settings, &heads)?
    };
    if !effects.is_empty() {
        put("perturb_effects.csv", &effects::csv(study, &effects)?)?;
        for (stem, chart) in effects::heatmaps(study, &settings, &estimates, &effects) {
            put(&format!("{stem}.png"), &chart::png(&chart)?)?;
            put(&format!("{stem}.svg"), chart::svg(&chart)?.as_bytes())?;
        }
    }

    // report.md: with perturbations, the main table is the protocols as they are and
    // the perturbations get a table each.
    let as_is: Vec<String> = (study.file.study.protocols.iter())
        .map(|p| eval_label(p, NO_PERTURB))
        .collect();
    let main_heads: Vec<(String, &'static [&'static str])> = heads
        .iter()
        .filter(|(l, _)| effects.is_empty() || as_is.contains(l))
        .cloned()
        .collect();
    let mut md = markdown(study, &main_heads, &settings, &estimates, &fits);
    if !study.has_minutes_axis() {
        let contrasts = contrasts::compute(&settings, &main_heads, &estimates);
        if !contrasts.is_empty() {
            put(
                "differences.csv",
                &contrasts::csv(&study.file.study.name, &contrasts)?,
            )?;
            md.push_str(&contrasts::markdown(&contrasts));
        }
    }
    if !effects.is_empty() {
        md.push_str(&effects::markdown(
            &settings, &estimates, &effects, &perturbs,
        ));
    }
    put("report.md", md.as_bytes())?;
    Ok(Written {
        cells_done: finished.len(),
        files,
    })
}

fn minutes_chart(
    study: &Study,
    label: &str,
    m: &Metric,
    lines: &[(String, Vec<(f64, &SeedEstimate)>)],
    fits: &[(String, String, &'static str, PowerLaw, usize)],
) -> LineChart {
    let series: Vec<Series> = lines
        .iter()
        .map(|(name, pts)| {
            let slope = fits
                .iter()
                .find(|f| f.0 == *name && f.1 == label && f.2 == m.name)
                .map(|f| format!(", {}", slope_text(&f.3)))
                .unwrap_or_default();
            Series {
                name: format!("{name}{slope}"),
                points: pts.iter().map(|(x, e)| (*x, e.value)).collect(),
                band: pts.iter().map(|(x, e)| (*x, e.lo, e.hi)).collect(),
                markers: true,
                ..Series::default()
            }
        })
        .collect();
    let xs: Vec<f64> = lines.iter().flat_map(|l| l.1.iter().map(|p| p.0)).collect();
    let (lo, hi) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min),
        xs.iter().copied().fold(0.0, f64::max),
    );
    let seeds = lines
        .iter()
        .flat_map(|l| l.1.iter().map(|p| p.1.seeds))
        .min()
        .unwrap_or(0);
    LineChart {
        title: format!(
            "{}: {} on {label} against demonstration minutes",
            study.file.study.name, m.name
        ),
        x_label: "minutes of verified demonstrations (log scale)".into(),
        y_label: m.name.replace('_', " "),
        x_range: (lo / 1.3)..(hi * 1.3),
        x_log: true,
        y_range: LineChart::fit_y(&series, false),
        series,
        legend: if m.higher_is_better {
            Legend::LowerRight
        } else {
            Legend::UpperRight
        },
        note: format!(
            "mean of {seeds}+ training seeds; band: 95 % hierarchical bootstrap (seeds, then clusters); {}",
            slopes(label, m, fits)
        ),
        ..LineChart::default()
    }
}

/// The fitted slopes of one chart, for its note (a single series has no legend).
fn slopes(
    label: &str,
    m: &Metric,
    fits: &[(String, String, &'static str, PowerLaw, usize)],
) -> String {
    let target = if scaling::fit_target(m, 0.25) != 0.25 {
        "1 - m"
    } else {
        "m"
    };
    let each: Vec<String> = fits
        .iter()
        .filter(|f| f.1 == label && f.2 == m.name)
        .map(|f| format!("{} {}", f.0, slope_text(&f.3)))
        .collect();
    format!("slope of {target}: {}", each.join("; "))
}

/// A fit as the report states it: saturated when every setting scores perfectly (the
/// slope would be the floor's, not the data's), else the slope with its interval and how
/// many settings sit at the floor.
fn slope_text(f: &PowerLaw) -> String {
    if f.saturated() {
        return "saturated (perfect at every size)".into();
    }
    let floor = if f.at_floor > 0 {
        format!(" ({} of {} at the floor)", f.at_floor, f.points)
    } else {
        String::new()
    };
    format!("slope {:.2} [{:.2}, {:.2}]{floor}", f.slope, f.lo, f.hi)
}

/// Recovery rate against |dy| (the offset grid's lateral magnitude), one line per setting.
fn offsets_chart(
    study: &Study,
    label: &str,
    settings: &[(&Cell, Vec<&Finished>)],
) -> Option<LineChart> {
    let rate = summary::metric("recovery_rate").expect("declared");
    let mut series = Vec::new();
    for (cell, group) in settings {
        let mut offsets: Vec<f64> = group
            .iter()
            .flat_map(|f| f.runs[label].iter().filter_map(|r| r.dy_m.map(f64::abs)))
            .collect();
        offsets.sort_by(f64::total_cmp);
        offsets.dedup();
        let mut points = Vec::new();
        let mut band = Vec::new();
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
            let e = scaling::across_seeds(
                rate,
                &models,
                stream(&[&cell.setting(), label, "dy", &f6(dy)]),
            )?;
            points.push((dy, e.value));
            band.push((dy, e.lo, e.hi));
        }
        if !points.is_empty() {
            series.push(Series {
                name: cell.setting(),
                points,
                band,
                markers: true,
                ..Series::default()
            });
        }
    }
    if series.is_empty() {
        return None;
    }
    let xmax = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .fold(0.0, f64::max);
    Some(LineChart {
        title: format!("{}: recovery rate on {label} by lateral offset", study.file.study.name),
        x_label: "|lateral offset| at the start, m".into(),
        y_label: "recovery rate".into(),
        x_range: 0.0..(xmax + 0.5),
        y_range: 0.0..1.05,
        series,
        legend: Legend::LowerMiddle,
        note: "all heading offsets pooled; band: 95 % hierarchical bootstrap over training seeds, then base points".into(),
        ..LineChart::default()
    })
}

/// The head of a report.md table with a row per setting: `setting`, `seeds`, then an
/// `EVALUATION: METRIC` column per entry of `cols`.
pub(super) fn setting_table_header(
    cols: &[(impl std::fmt::Display, impl std::fmt::Display)],
) -> String {
    let mut md = String::from("| setting | seeds |");
    for (l, m) in cols {
        md.push_str(&format!(" {l}: {m} |"));
    }
    md.push_str("\n|---|---|");
    md.push_str(&"---|".repeat(cols.len()));
    md.push('\n');
    md
}

fn markdown(
    study: &Study,
    labels: &[(String, &'static [&'static str])],
    settings: &[(&Cell, Vec<&Finished>)],
    estimates: &BTreeMap<(String, String, &'static str), SeedEstimate>,
    fits: &[(String, String, &'static str, PowerLaw, usize)],
) -> String {
    let mut md = format!(
        "# Study {}\n\n{}\n\nMean over training seeds [95 % hierarchical bootstrap interval]; `seeds` models per setting.\n\n",
        study.file.study.name, study.file.study.description
    );
    let cols: Vec<(String, &'static str)> = labels
        .iter()
        .flat_map(|(l, heads)| heads.iter().map(move |m| (l.clone(), *m)))
        .filter(|(l, m)| {
            settings.iter().any(|(c, _)| {
                estimates
                    .get(&(c.setting(), l.clone(), *m))
                    .is_some_and(|e| !e.value.is_nan())
            })
        })
        .collect();
    md.push_str(&setting_table_header(&cols));
    for (cell, group) in settings {
        md.push_str(&format!("| {} | {} |", cell.setting(), group.len()));
        for (l, m) in &cols {
            match estimates.get(&(cell.setting(), l.clone(), *m)) {
                Some(e) if !e.value.is_nan() => {
                    md.push_str(&format!(" {:.3} [{:.3}, {:.3}] |", e.value, e.lo, e.hi))
                }
                _ => md.push_str(" |"),
            }
        }
        md.push('\n');
    }
    if !fits.is_empty() {
        md.push_str(&format!("\nPower law against demonstration minutes (a share where more is better is fitted as its shortfall 1 - m; a perfect setting counts as {} on the log axis, so a fit with settings at that floor is partly the floor's, and one with every setting there is saturated):\n\n| series | evaluation | metric | slope [95 %] | x per doubling | settings at the floor |\n|---|---|---|---|---|---|\n", scaling::LOG_FLOOR));
        for (s, l, m, f, _) in fits {
            if f.saturated() {
                md.push_str(&format!(
                    "| {s} | {l} | {m} | saturated: perfect at every size | - | {} of {} |\n",
                    f.at_floor, f.points
                ));
            } else {
                md.push_str(&format!(
                    "| {s} | {l} | {m} | {:.2} [{:.2}, {:.2}] | {:.2} | {} of {} |\n",
                    f.slope, f.lo, f.hi, f.per_doubling, f.at_floor, f.points
                ));
            }
        }
    }
    md
}
