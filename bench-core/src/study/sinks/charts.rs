//! The report's charts, each as PNG and SVG: a headline metric against data minutes, the
//! recovery rate by offset, and the perturbations' heat maps.

use super::{Charts, Files, Sink, signed};
use crate::eval::statistics::summary::{self, Metric, Statistic};
use crate::study::StudyError;
use crate::study::across_models::fit_target;
use crate::study::effects;
use crate::study::plan::{Cell, eval_label, minutes_label};
use crate::study::results::{Fit, Line, StudyResults};
use crate::viz::{Chart, HeatCell, Heatmap, Legend, LineChart, Series, chart};

fn both(stem: &str, c: &impl Chart, files: &mut Files) -> Result<(), StudyError> {
    files.push((format!("{stem}.png"), chart::png(c)?));
    files.push((format!("{stem}.svg"), chart::svg(c)?.into_bytes()));
    Ok(())
}

impl Sink for Charts {
    fn files(&self, r: &StudyResults) -> Result<Files, StudyError> {
        let mut files = Files::new();
        let fits = r.fits.as_deref().unwrap_or_default();
        for p in &r.minutes_plots {
            let c = minutes_chart(r.name(), &p.evaluation, p.metric, &p.lines, fits);
            both(
                &format!("{}-{}", p.evaluation, p.metric.name),
                &c,
                &mut files,
            )?;
        }
        for p in &r.offsets {
            let c = offsets_chart(r.name(), &p.evaluation, &p.lines);
            both(&format!("offsets-{}", p.evaluation), &c, &mut files)?;
        }
        for (stem, c) in heatmaps(r) {
            both(&stem, &c, &mut files)?;
        }
        Ok(files)
    }
}

fn minutes_chart(study: &str, label: &str, m: &Metric, lines: &[Line], fits: &[Fit]) -> LineChart {
    let series: Vec<Series> = lines
        .iter()
        .map(|(name, pts)| {
            let slope = fits
                .iter()
                .find(|f| f.series == *name && f.evaluation == label && f.metric == m.name)
                .map(|f| format!(", {}", slope_text(f)))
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
            "{study}: {} on {label} against demonstration minutes",
            m.name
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
fn slopes(label: &str, m: &Metric, fits: &[Fit]) -> String {
    let target = if fit_target(m, 0.25) != 0.25 {
        "1 - m"
    } else {
        "m"
    };
    let each: Vec<String> = fits
        .iter()
        .filter(|f| f.evaluation == label && f.metric == m.name)
        .map(|f| format!("{} {}", f.series, slope_text(f)))
        .collect();
    format!("slope of {target}: {}", each.join("; "))
}

/// A fit as the chart states it: saturated when every setting scores perfectly (the
/// slope would be the floor's, not the data's), else the slope with its interval and how
/// many settings sit at the floor.
fn slope_text(f: &Fit) -> String {
    let f = &f.law;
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
fn offsets_chart(study: &str, label: &str, lines: &[Line]) -> LineChart {
    let series: Vec<Series> = lines
        .iter()
        .map(|(name, pts)| Series {
            name: name.clone(),
            points: pts.iter().map(|(dy, e)| (*dy, e.value)).collect(),
            band: pts.iter().map(|(dy, e)| (*dy, e.lo, e.hi)).collect(),
            markers: true,
            ..Series::default()
        })
        .collect();
    let xmax = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .fold(0.0, f64::max);
    LineChart {
        title: format!("{study}: recovery rate on {label} by lateral offset"),
        x_label: "|lateral offset| at the start, m".into(),
        y_label: "recovery rate".into(),
        x_range: 0.0..(xmax + 0.5),
        y_range: 0.0..1.05,
        series,
        legend: Legend::LowerMiddle,
        note: "all heading offsets pooled; band: 95 % hierarchical bootstrap over training seeds, then base points".into(),
        ..LineChart::default()
    }
}

/// The shortest names that tell the settings apart: the parts of `Cell::setting` that
/// differ between them (all of it when nothing does).
fn short_names(cells: &[&Cell]) -> Vec<String> {
    let parts = |c: &Cell| -> Vec<String> {
        vec![
            c.collection.clone(),
            c.inputs.clone().unwrap_or_default(),
            minutes_label(c.minutes),
        ]
    };
    let all: Vec<Vec<String>> = cells.iter().map(|c| parts(c)).collect();
    let varies: Vec<bool> = (0..3)
        .map(|k| all.iter().any(|p| p[k] != all[0][k]))
        .collect();
    cells
        .iter()
        .zip(&all)
        .map(|(c, p)| {
            let kept: Vec<&str> = (0..3)
                .filter(|&k| varies[k])
                .map(|k| p[k].as_str())
                .collect();
            if kept.is_empty() {
                c.setting()
            } else {
                kept.join("-")
            }
        })
        .collect()
}

/// Heat maps (settings x the protocol as it is and each perturbation) of the headline
/// metrics that are shares, coloured by the value under each; file stem and chart.
fn heatmaps(r: &StudyResults) -> Vec<(String, Heatmap)> {
    let cells: Vec<&Cell> = r.settings.iter().map(|(c, _)| *c).collect();
    let names = short_names(&cells);
    let mut out = Vec::new();
    for (protocol, metric) in effects::tables(&r.effects) {
        let m = summary::any_metric(metric).expect("declared");
        if !matches!(
            m.statistic,
            Statistic::MeanFraction(_) | Statistic::Proportion { .. }
        ) {
            continue;
        }
        let mut heat = Vec::new();
        for (i, cell) in cells.iter().enumerate() {
            let row = cells.len() - 1 - i;
            let setting = cell.setting();
            if let Some(e) = r
                .estimates
                .get(&(setting.clone(), protocol.to_string(), metric))
            {
                heat.push(HeatCell {
                    col: 0,
                    row,
                    value: e.value,
                    label: format!("{:.3}", e.value),
                    detail: format!("[{:.3}, {:.3}]", e.lo, e.hi),
                });
            }
            for (k, p) in r.perturbs.iter().enumerate() {
                let label = eval_label(protocol, p);
                let value = r.estimates.get(&(setting.clone(), label, metric));
                let effect = effects::find(&r.effects, &setting, protocol, p, metric);
                if let (Some(v), Some(e)) = (value, effect) {
                    heat.push(HeatCell {
                        col: k + 1,
                        row,
                        value: v.value,
                        label: format!("{:.3}", v.value),
                        detail: format!("{} vs as is", signed(e.effect.value)),
                    });
                }
            }
        }
        let seeds = r.settings.iter().map(|(_, g)| g.len()).min().unwrap_or(0);
        out.push((
            format!("perturb-{protocol}-{metric}"),
            Heatmap {
                title: format!(
                    "{}: {} on {protocol} under each perturbation",
                    r.name(),
                    metric.replace('_', " ")
                ),
                x_label: "route context at evaluation".into(),
                y_label: "model inputs".into(),
                columns: std::iter::once("as it is")
                    .chain(r.perturbs.iter().copied())
                    .map(String::from)
                    .collect(),
                rows: names.iter().rev().cloned().collect(),
                scale_label: metric.replace('_', " "),
                cells: heat,
                note: format!(
                    "mean of {seeds}+ training seeds; the effect is paired (same models, same episodes); report.md has its interval"
                ),
            },
        ));
    }
    out
}
