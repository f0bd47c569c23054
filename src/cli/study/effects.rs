//! What each evaluation-time perturbation does to a study's models: the metric under the
//! perturbed protocol minus under the protocol as it is, paired by model and episode
//! (`bench_core::eval::scaling::paired_across_seeds`: the same models drove the same
//! routes both ways, so what the routes share cancels and a small effect is not lost in
//! the route-to-route spread that each run's own interval carries).
//!
//! - `perturb_effects.csv`: one row per setting, protocol, perturbation and metric.
//! - `perturb-PROTOCOL-METRIC.png/.svg`: a heat map of settings x perturbations, for the
//!   headline metrics that are shares in [0, 1].
//! - report.md's tables: per protocol and headline metric, the value as it is, then each
//!   perturbation's effect with its interval and how many clusters it changed.

use std::collections::BTreeMap;

use anyhow::{Result, anyhow};
use bench_core::eval::EpisodeRecord;
use bench_core::eval::record::f6;
use bench_core::eval::scaling::{self, PairedEffect, SeedEstimate};
use bench_core::eval::summary::{self, Statistic};
use bench_core::viz::{HeatCell, Heatmap};

use super::plan::{Cell, NO_PERTURB, Study};
use super::report::{Finished, stream};
use super::run::eval_label;

/// One perturbation's effect on one setting's models.
pub struct Effect {
    pub setting: String,
    /// The protocol's label as it is (its evaluation without a perturbation).
    pub protocol: String,
    pub perturb: String,
    pub metric: &'static str,
    pub effect: PairedEffect,
}

/// The perturbations the study evaluates besides the protocol as it is; empty when it
/// has none or does not evaluate the protocol as it is (nothing to pair with).
pub fn perturbations(study: &Study) -> Vec<&str> {
    if !study.perturbs.iter().any(|p| p == NO_PERTURB) {
        return Vec::new();
    }
    study
        .perturbs
        .iter()
        .filter(|p| *p != NO_PERTURB)
        .map(String::as_str)
        .collect()
}

/// Every (setting, protocol, perturbation, headline metric) effect; `heads` gives the
/// headline metrics of each evaluation label.
pub fn compute(
    study: &Study,
    settings: &[(&Cell, Vec<&Finished>)],
    heads: &[(String, &'static [&'static str])],
) -> Result<Vec<Effect>> {
    let mut out = Vec::new();
    for protocol in &study.file.study.protocols {
        let base = eval_label(protocol, NO_PERTURB);
        for perturb in perturbations(study) {
            let label = eval_label(protocol, perturb);
            let names = heads.iter().find(|(l, _)| *l == base).map(|(_, n)| *n);
            for &name in names.unwrap_or_default() {
                let m = summary::any_metric(name).expect("headline metrics are declared");
                for (cell, group) in settings {
                    let runs = |l: &str| -> Vec<Vec<&EpisodeRecord>> {
                        group.iter().map(|f| f.runs[l].iter().collect()).collect()
                    };
                    let effect = scaling::paired_across_seeds(
                        m,
                        &runs(&base),
                        &runs(&label),
                        stream(&[&cell.setting(), &label, name, "paired"]),
                    )
                    .map_err(|e| {
                        anyhow!("setting {}: {base} against {label}: {e}", cell.setting())
                    })?;
                    if let Some(effect) = effect {
                        out.push(Effect {
                            setting: cell.setting(),
                            protocol: base.clone(),
                            perturb: perturb.to_string(),
                            metric: name,
                            effect,
                        });
                    }
                }
            }
        }
    }
    Ok(out)
}

/// The effect of `perturb` on `setting`'s models under `protocol` (as it is), if any.
fn find<'a>(
    effects: &'a [Effect],
    setting: &str,
    protocol: &str,
    perturb: &str,
    metric: &str,
) -> Option<&'a Effect> {
    effects.iter().find(|e| {
        e.setting == setting && e.protocol == protocol && e.perturb == perturb && e.metric == metric
    })
}

/// The (protocol, metric) pairs that have effects, in the order `compute` made them.
fn tables(effects: &[Effect]) -> Vec<(&str, &'static str)> {
    let mut out: Vec<(&str, &'static str)> = Vec::new();
    for e in effects {
        if !out.contains(&(e.protocol.as_str(), e.metric)) {
            out.push((e.protocol.as_str(), e.metric));
        }
    }
    out
}

/// `perturb_effects.csv`.
pub fn csv(study: &Study, effects: &[Effect]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "study",
        "setting",
        "evaluation",
        "perturb",
        "metric",
        "effect",
        "lo",
        "hi",
        "training_seeds",
        "clusters_changed",
        "clusters",
    ])?;
    for e in effects {
        let p = &e.effect;
        w.write_record([
            study.file.study.name.clone(),
            e.setting.clone(),
            e.protocol.clone(),
            e.perturb.clone(),
            e.metric.to_string(),
            f6(p.value),
            f6(p.lo),
            f6(p.hi),
            p.seeds.to_string(),
            p.differing_clusters.to_string(),
            p.clusters.to_string(),
        ])?;
    }
    Ok(w.into_inner()?)
}

/// The shortest names that tell the settings apart: the parts of `Cell::setting` that
/// differ between them (all of it when nothing does).
fn short_names(settings: &[(&Cell, Vec<&Finished>)]) -> Vec<String> {
    let parts = |c: &Cell| -> Vec<String> {
        vec![
            c.collection.clone(),
            c.inputs.clone().unwrap_or_default(),
            super::plan::minutes_label(c.minutes),
        ]
    };
    let all: Vec<Vec<String>> = settings.iter().map(|(c, _)| parts(c)).collect();
    let varies: Vec<bool> = (0..3)
        .map(|k| all.iter().any(|p| p[k] != all[0][k]))
        .collect();
    settings
        .iter()
        .zip(&all)
        .map(|((c, _), p)| {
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

/// A signed effect to three decimals; one too small for them in two significant digits,
/// so a tiny but one-signed effect does not read as "-0.000".
fn signed(v: f64) -> String {
    if v != 0.0 && v.abs() < 5e-4 {
        format!("{v:+.1e}")
    } else if v == 0.0 {
        "0.000".into()
    } else {
        format!("{v:+.3}")
    }
}

/// Heat maps (settings x the protocol as it is and each perturbation) of the headline
/// metrics that are shares, coloured by the value under each; file stem and chart.
pub fn heatmaps(
    study: &Study,
    settings: &[(&Cell, Vec<&Finished>)],
    estimates: &BTreeMap<(String, String, &'static str), SeedEstimate>,
    effects: &[Effect],
) -> Vec<(String, Heatmap)> {
    let perturbs = perturbations(study);
    let names = short_names(settings);
    let mut out = Vec::new();
    for (protocol, metric) in tables(effects) {
        let m = summary::any_metric(metric).expect("declared");
        if !matches!(
            m.statistic,
            Statistic::MeanFraction(_) | Statistic::Proportion { .. }
        ) {
            continue;
        }
        let mut cells = Vec::new();
        for (i, (cell, _)) in settings.iter().enumerate() {
            let row = settings.len() - 1 - i;
            let setting = cell.setting();
            if let Some(e) = estimates.get(&(setting.clone(), protocol.to_string(), metric)) {
                cells.push(HeatCell {
                    col: 0,
                    row,
                    value: e.value,
                    label: format!("{:.3}", e.value),
                    detail: format!("[{:.3}, {:.3}]", e.lo, e.hi),
                });
            }
            for (k, p) in perturbs.iter().enumerate() {
                let label = eval_label(protocol, p);
                let value = estimates.get(&(setting.clone(), label, metric));
                let effect = find(effects, &setting, protocol, p, metric);
                if let (Some(v), Some(e)) = (value, effect) {
                    cells.push(HeatCell {
                        col: k + 1,
                        row,
                        value: v.value,
                        label: format!("{:.3}", v.value),
                        detail: format!("{} vs as is", signed(e.effect.value)),
                    });
                }
            }
        }
        let seeds = settings.iter().map(|(_, g)| g.len()).min().unwrap_or(0);
        out.push((
                format!("perturb-{protocol}-{metric}"),
                Heatmap {
                    title: format!(
                        "{}: {} on {protocol} under each perturbation",
                        study.file.study.name,
                        metric.replace('_', " ")
                    ),
                    x_label: "route context at evaluation".into(),
                    y_label: "model inputs".into(),
                    columns: std::iter::once("as it is")
                        .chain(perturbs.iter().copied())
                        .map(String::from)
                        .collect(),
                    rows: names.iter().rev().cloned().collect(),
                    scale_label: metric.replace('_', " "),
                    cells,
                    note: format!(
                        "mean of {seeds}+ training seeds; the effect is paired (same models, same episodes); report.md has its interval"
                    ),
                },
            ));
    }
    out
}

/// report.md's section: one table per protocol and headline metric.
pub fn markdown(
    settings: &[(&Cell, Vec<&Finished>)],
    estimates: &BTreeMap<(String, String, &'static str), SeedEstimate>,
    effects: &[Effect],
    perturbs: &[&str],
) -> String {
    let mut md = String::from(
        "\nEvaluation-time perturbations: the value as it is, then each perturbation's paired effect (perturbed minus as it is, the same models on the same episodes) [95 % hierarchical bootstrap interval] and the clusters (models x routes) whose outcome it changed:\n",
    );
    let mut undefined = false;
    for (protocol, metric) in tables(effects) {
        md.push_str(&format!(
            "\n{protocol}: {metric}\n\n| setting | seeds | as it is |"
        ));
        for p in perturbs {
            md.push_str(&format!(" {p} |"));
        }
        md.push_str("\n|---|---|---|");
        md.push_str(&"---|".repeat(perturbs.len()));
        md.push('\n');
        for (cell, group) in settings {
            let setting = cell.setting();
            md.push_str(&format!("| {setting} | {} |", group.len()));
            match estimates.get(&(setting.clone(), protocol.to_string(), metric)) {
                Some(e) if !e.value.is_nan() => {
                    md.push_str(&format!(" {:.3} [{:.3}, {:.3}] |", e.value, e.lo, e.hi))
                }
                _ => md.push_str(" |"),
            }
            for p in perturbs {
                match find(effects, &setting, protocol, p, metric) {
                    Some(e) if e.effect.value.is_nan() => {
                        undefined = true;
                        md.push_str(" n/a |")
                    }
                    Some(e) => {
                        let x = &e.effect;
                        md.push_str(&format!(
                            " {} [{}, {}] ({}/{}) |",
                            signed(x.value),
                            signed(x.lo),
                            signed(x.hi),
                            x.differing_clusters,
                            x.clusters
                        ))
                    }
                    None => md.push_str(" |"),
                }
            }
            md.push('\n');
        }
    }
    if undefined {
        md.push_str("\nn/a: the metric is undefined as it is or under the perturbation (nothing to divide by: no km driven, no trial), so the effect is too.\n");
    }
    md
}

#[cfg(test)]
mod tests {
    use super::signed;

    #[test]
    fn effects_are_signed_and_tiny_ones_keep_their_sign() {
        assert_eq!(signed(0.0421), "+0.042");
        assert_eq!(signed(-0.349), "-0.349");
        assert_eq!(signed(0.0), "0.000");
        assert_eq!(signed(-2.1e-5), "-2.1e-5");
        assert_eq!(signed(3e-4), "+3.0e-4");
    }
}
