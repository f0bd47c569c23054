//! Settings against the study's reference: where a study compares settings other than by
//! data size (an ablation's inputs, recovery attribution's collections), each setting's
//! headline metric minus the reference setting's — the first setting of the study's
//! order that has a finished cell — with the MOVER interval of
//! [`super::across_models::difference`] over the two settings' hierarchical intervals.
//! Studies with a minutes axis answer their question with the power law instead.

use super::across_models::{self, Difference};
use super::finished::{Estimates, Heads, Setting};

/// One setting against the reference on one evaluation's metric.
pub struct Contrast {
    /// The setting.
    pub setting: String,
    /// The evaluation label.
    pub evaluation: String,
    /// The metric.
    pub metric: &'static str,
    /// The reference setting.
    pub reference: String,
    /// The setting's estimate minus the reference's.
    pub difference: Difference,
    /// Training seeds behind the setting and behind the reference.
    pub seeds: (usize, usize),
}

/// The contrasts of every setting but the reference, on `heads` (evaluation label ->
/// its headline metrics), in the study's order.
pub fn compute(settings: &[Setting], heads: &Heads, estimates: &Estimates) -> Vec<Contrast> {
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
                    difference: across_models::difference(a, b),
                    seeds: (b.seeds, a.seeds),
                });
            }
        }
    }
    out
}
