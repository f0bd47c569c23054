//! `report.md`: the headline metrics per setting, the power laws, each setting against
//! the reference, and the perturbations' paired effects.

use super::{Files, Markdown, Sink, signed};
use crate::study::StudyError;
use crate::study::across_models::LOG_FLOOR;
use crate::study::contrasts::Contrast;
use crate::study::effects;
use crate::study::results::{Fit, StudyResults};

impl Sink for Markdown {
    fn files(&self, r: &StudyResults) -> Result<Files, StudyError> {
        let mut md = settings_table(r);
        md.push_str(&fits_table(r.fits.as_deref().unwrap_or_default()));
        md.push_str(&contrasts_table(&r.contrasts));
        if !r.effects.is_empty() {
            md.push_str(&effects_tables(r));
        }
        Ok(vec![("report.md".into(), md.into_bytes())])
    }
}

/// The head of a table with a row per setting: `setting`, `seeds`, then an
/// `EVALUATION: METRIC` column per entry of `cols`.
fn setting_table_header(cols: &[(impl std::fmt::Display, impl std::fmt::Display)]) -> String {
    let mut md = String::from("| setting | seeds |");
    for (l, m) in cols {
        md.push_str(&format!(" {l}: {m} |"));
    }
    md.push_str("\n|---|---|");
    md.push_str(&"---|".repeat(cols.len()));
    md.push('\n');
    md
}

fn settings_table(r: &StudyResults) -> String {
    let head = &r.study.file.study;
    let mut md = format!(
        "# Study {}\n\n{}\n\nMean over training seeds [95 % hierarchical bootstrap interval]; `seeds` models per setting.\n\n",
        head.name, head.description
    );
    let defined = |setting: String, l: &str, m: &'static str| {
        r.estimates
            .get(&(setting, l.to_string(), m))
            .filter(|e| !e.value.is_nan())
    };
    let cols: Vec<(String, &'static str)> = (r.main_heads.iter())
        .flat_map(|(l, heads)| heads.iter().map(move |m| (l.clone(), *m)))
        .filter(|(l, m)| (r.settings.iter()).any(|(c, _)| defined(c.setting(), l, m).is_some()))
        .collect();
    md.push_str(&setting_table_header(&cols));
    for (cell, group) in &r.settings {
        md.push_str(&format!("| {} | {} |", cell.setting(), group.len()));
        for (l, m) in &cols {
            match defined(cell.setting(), l, m) {
                Some(e) => md.push_str(&format!(" {:.3} [{:.3}, {:.3}] |", e.value, e.lo, e.hi)),
                None => md.push_str(" |"),
            }
        }
        md.push('\n');
    }
    md
}

fn fits_table(fits: &[Fit]) -> String {
    if fits.is_empty() {
        return String::new();
    }
    let mut md = format!(
        "\nPower law against demonstration minutes (a share where more is better is fitted as its shortfall 1 - m; a perfect setting counts as {LOG_FLOOR} on the log axis, so a fit with settings at that floor is partly the floor's, and one with every setting there is saturated):\n\n| series | evaluation | metric | slope [95 %] | x per doubling | settings at the floor |\n|---|---|---|---|---|---|\n"
    );
    for Fit {
        series: s,
        evaluation: l,
        metric: m,
        law: f,
        ..
    } in fits
    {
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
    md
}

/// A row per setting, a column per evaluation and metric; empty without contrasts.
fn contrasts_table(contrasts: &[Contrast]) -> String {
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
    md.push_str(&setting_table_header(&cols));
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

/// One table per protocol and headline metric: the value as it is, then each
/// perturbation's effect with its interval and the clusters it changed.
fn effects_tables(r: &StudyResults) -> String {
    let mut md = String::from(
        "\nEvaluation-time perturbations: the value as it is, then each perturbation's paired effect (perturbed minus as it is, the same models on the same episodes) [95 % hierarchical bootstrap interval] and the clusters (models x routes) whose outcome it changed:\n",
    );
    let mut undefined = false;
    for (protocol, metric) in effects::tables(&r.effects) {
        md.push_str(&format!(
            "\n{protocol}: {metric}\n\n| setting | seeds | as it is |"
        ));
        for p in &r.perturbs {
            md.push_str(&format!(" {p} |"));
        }
        md.push_str("\n|---|---|---|");
        md.push_str(&"---|".repeat(r.perturbs.len()));
        md.push('\n');
        for (cell, group) in &r.settings {
            let setting = cell.setting();
            md.push_str(&format!("| {setting} | {} |", group.len()));
            match r
                .estimates
                .get(&(setting.clone(), protocol.to_string(), metric))
            {
                Some(e) if !e.value.is_nan() => {
                    md.push_str(&format!(" {:.3} [{:.3}, {:.3}] |", e.value, e.lo, e.hi))
                }
                _ => md.push_str(" |"),
            }
            for p in &r.perturbs {
                match effects::find(&r.effects, &setting, protocol, p, metric) {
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
    use super::*;
    use crate::study::across_models::Difference;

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
        let md = contrasts_table(&[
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
        assert_eq!(contrasts_table(&[]), "");
    }
}
