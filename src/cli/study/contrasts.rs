//! Settings against the study's reference: where a study compares settings other than by
//! data size (an ablation's inputs, recovery attribution's collections), each setting's
//! headline metric minus the reference setting's — the first setting of the study's
//! order that has a finished cell — with the MOVER interval of
//! `bench_core::eval::scaling::difference` over the two settings' hierarchical intervals.
//! Studies with a minutes axis answer their question with the power law instead.

use std::collections::BTreeMap;

use anyhow::Result;
use bench_core::eval::scaling::{self, Difference, SeedEstimate};

use super::plan::Cell;
use super::report::Finished;

/// One setting against the reference on one evaluation's metric.
pub struct Contrast {
    pub setting: String,
    pub evaluation: String,
    pub metric: &'static str,
    pub reference: String,
    pub difference: Difference,
    /// Training seeds behind the setting and behind the reference.
    pub seeds: (usize, usize),
}

/// The contrasts of every setting but the reference, on `heads` (evaluation label ->
/// its headline metrics), in the study's order.
pub fn compute(
    settings: &[(&Cell, Vec<&Finished>)],
    heads: &[(String, &'static [&'static str])],
    estimates: &BTreeMap<(String, String, &'static str), SeedEstimate>,
) -> Vec<Contrast> {
    let Some((reference, _)) = settings.first() else {
        return Vec::new();
    };
    let reference = reference.setting();
    let mut out = Vec::new();
    for (cell, _) in settings.iter().skip(1) {
        for (label, names) in heads {
            for &metric in names.iter() {
                let key = |s: &str| (s.to_string(), label.clone(), metric);
                let (Some(a), Some(b)) = (
                    estimates.get(&key(&reference)),
                    estimates.get(&key(&cell.setting())),
                ) else {
                    continue;
                };
                out.push(Contrast {
                    setting: cell.setting(),
                    evaluation: label.clone(),
                    metric,
                    reference: reference.clone(),
                    difference: scaling::difference(a, b),
                    seeds: (b.seeds, a.seeds),
                });
            }
        }
    }
    out
}

/// `differences.csv`: a row per contrast.
pub fn csv(study: &str, contrasts: &[Contrast]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "study",
        "setting",
        "reference",
        "evaluation",
        "metric",
        "difference",
        "lo",
        "hi",
        "training_seeds",
        "reference_training_seeds",
    ])?;
    for c in contrasts {
        w.write_record([
            study.to_string(),
            c.setting.clone(),
            c.reference.clone(),
            c.evaluation.clone(),
            c.metric.to_string(),
            super::report::num(c.difference.value),
            super::report::num(c.difference.lo),
            super::report::num(c.difference.hi),
            c.seeds.0.to_string(),
            c.seeds.1.to_string(),
        ])?;
    }
    Ok(w.into_inner()?)
}

/// The report.md table: a row per setting, a column per evaluation and metric.
pub fn markdown(contrasts: &[Contrast]) -> String {
    let Some(first) = contrasts.first() else {
        return String::new();
    };
    let mut cols: Vec<(&str, &str)> = Vec::new();
    let mut rows: Vec<(&str, usize)> = Vec::new();
    for c in contrasts {
        if !cols.contains(&(c.evaluation.as_str(), c.metric)) {
            cols.push((c.evaluation.as_str(), c.metric));
        }
        if !rows.iter().any(|(s, _)| *s == c.setting) {
            rows.push((c.setting.as_str(), c.seeds.0));
        }
    }
    let mut md = format!(
        "\nEach setting minus the reference `{}` ({} seeds) [95 % interval recovered from the two settings' intervals, MOVER: the models are trained separately, so nothing is paired]:\n\n",
        first.reference, first.seeds.1
    );
    md.push_str(&super::report::setting_table_header(&cols));
    for (setting, seeds) in rows {
        md.push_str(&format!("| {setting} | {seeds} |"));
        for (l, m) in &cols {
            let found = contrasts
                .iter()
                .find(|c| c.setting == setting && c.evaluation == *l && c.metric == *m);
            match found.map(|c| c.difference) {
                Some(d) if !d.value.is_nan() => {
                    md.push_str(&format!(" {:+.3} [{:+.3}, {:+.3}] |", d.value, d.lo, d.hi))
                }
                _ => md.push_str(" n/a |"),
            }
        }
        md.push('\n');
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn contrast(setting: &str, evaluation: &str, metric: &'static str, d: [f64; 3]) -> Contrast {
        Contrast {
            setting: setting.into(),
            evaluation: evaluation.into(),
            metric,
            reference: "ref".into(),
            difference: Difference {
                value: d[0],
                lo: d[1],
                hi: d[2],
            },
            seeds: (3, 2),
        }
    }

    #[test]
    fn the_table_has_a_row_per_setting_and_says_n_a_for_an_undefined_difference() {
        let nan = f64::NAN;
        let md = markdown(&[
            contrast("b", "e", "route_completion", [0.5, 0.25, 0.75]),
            contrast("b", "e", "interventions_per_km", [-2.0, -3.0, -1.0]),
            contrast("c", "e", "route_completion", [-0.1, -0.2, 0.05]),
            contrast("c", "e", "interventions_per_km", [nan, nan, nan]),
        ]);
        assert!(md.contains("reference `ref` (2 seeds)"), "{md}");
        assert!(
            md.contains("| setting | seeds | e: route_completion | e: interventions_per_km |"),
            "{md}"
        );
        assert!(
            md.contains("| b | 3 | +0.500 [+0.250, +0.750] | -2.000 [-3.000, -1.000] |"),
            "{md}"
        );
        assert!(
            md.contains("| c | 3 | -0.100 [-0.200, +0.050] | n/a |"),
            "{md}"
        );
        assert_eq!(markdown(&[]), "");
    }
}
