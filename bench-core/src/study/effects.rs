//! What each evaluation-time perturbation does to a study's models: the metric under the
//! perturbed protocol minus under the protocol as it is, paired by model and episode
//! ([`super::across_models::paired_across_seeds`]: the same models drove the same routes
//! both ways, so what the routes share cancels and a small effect is not lost in the
//! route-to-route spread that each run's own interval carries). The sinks write them as
//! `perturb_effects.csv`, heat maps and report.md's tables.

use super::StudyError;
use super::across_models::{self, PairedEffect};
use super::finished::{Heads, Setting, stream};
use super::plan::{NO_PERTURB, Study, eval_label};
use crate::eval::EpisodeRecord;
use crate::eval::statistics::summary;

/// One perturbation's effect on one setting's models.
pub struct Effect {
    /// The setting.
    pub setting: String,
    /// The protocol's label as it is (its evaluation without a perturbation).
    pub protocol: String,
    /// The perturbation.
    pub perturb: String,
    /// The metric.
    pub metric: &'static str,
    /// Perturbed minus as it is, with its paired interval.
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
    settings: &[Setting],
    heads: &Heads,
) -> Result<Vec<Effect>, StudyError> {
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
                    let effect = across_models::paired_across_seeds(
                        m,
                        &runs(&base),
                        &runs(&label),
                        stream(&[&cell.setting(), &label, name, "paired"]),
                    )
                    .map_err(|e| {
                        StudyError::Statistics(format!(
                            "setting {}: {base} against {label}: {e}",
                            cell.setting()
                        ))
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
pub fn find<'a>(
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
pub fn tables(effects: &[Effect]) -> Vec<(&str, &'static str)> {
    let mut out: Vec<(&str, &'static str)> = Vec::new();
    for e in effects {
        if !out.contains(&(e.protocol.as_str(), e.metric)) {
            out.push((e.protocol.as_str(), e.metric));
        }
    }
    out
}
