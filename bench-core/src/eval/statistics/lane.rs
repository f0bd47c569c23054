//! Choosing a lane: the episodes of a suite on which policies of different quality
//! disagree most (`roadtest lane`). An episode every policy passes, or every policy
//! fails, says nothing about a change; one that the baseline passes and worse policies
//! often fail is where a regression shows. The pool's runs rank the episodes; the lane
//! keeps the first N.

use crate::eval::run::outcome::Outcome;
use crate::eval::run::record::EpisodeRecord;

/// Whether an episode succeeded: recovered (a recovery trial), else ended completed
/// without the safety driver's help.
pub fn success(r: &EpisodeRecord) -> bool {
    r.recovered
        .unwrap_or(r.outcome == Outcome::Completed && r.interventions == 0)
}

/// One episode of the suite, ranked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ranked {
    /// Its index in the suite.
    pub index: usize,
    /// Pool runs whose success differs from the baseline's here.
    pub disagree: usize,
    /// Whether the baseline succeeded.
    pub baseline_success: bool,
}

/// Every episode of `baseline` with the pool runs that disagree with it there, most
/// disagreement first (ties: baseline successes first, since a lane is for drops; then
/// by index). Every pool run must hold the baseline's episodes; an error names the run.
pub fn rank(
    baseline: &[EpisodeRecord],
    pool: &[(String, Vec<EpisodeRecord>)],
) -> Result<Vec<Ranked>, String> {
    let mut by_index: std::collections::BTreeMap<usize, (bool, usize)> = baseline
        .iter()
        .map(|r| (r.index, (success(r), 0)))
        .collect();
    for (name, records) in pool {
        if records.len() != baseline.len() {
            return Err(format!(
                "{name}: {} episodes, the baseline {}: the pool must run the baseline's protocol in full",
                records.len(),
                baseline.len()
            ));
        }
        for r in records {
            let Some((base, n)) = by_index.get_mut(&r.index) else {
                return Err(format!(
                    "{name}: episode {} is not in the baseline",
                    r.index
                ));
            };
            if success(r) != *base {
                *n += 1;
            }
        }
    }
    let mut ranked: Vec<Ranked> = by_index
        .into_iter()
        .map(|(index, (baseline_success, disagree))| Ranked {
            index,
            disagree,
            baseline_success,
        })
        .collect();
    ranked.sort_by_key(|r| (std::cmp::Reverse(r.disagree), !r.baseline_success, r.index));
    Ok(ranked)
}

/// The first `n` of `ranked` that any pool run disagrees on, as ascending indices
/// (fewer when fewer episodes tell the pool apart).
pub fn choose(ranked: &[Ranked], n: usize) -> Vec<usize> {
    let mut chosen: Vec<usize> = ranked
        .iter()
        .filter(|r| r.disagree > 0)
        .take(n)
        .map(|r| r.index)
        .collect();
    chosen.sort_unstable();
    chosen
}

/// The share of `indices`' episodes of `records` that succeeded (NaN for none).
pub fn success_rate(records: &[EpisodeRecord], indices: Option<&[usize]>) -> f64 {
    let kept: Vec<&EpisodeRecord> = records
        .iter()
        .filter(|r| indices.is_none_or(|i| i.binary_search(&r.index).is_ok()))
        .collect();
    kept.iter().filter(|r| success(r)).count() as f64 / kept.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(outcomes: &[bool]) -> Vec<EpisodeRecord> {
        outcomes
            .iter()
            .enumerate()
            .map(|(index, &ok)| EpisodeRecord {
                index,
                recovered: Some(ok),
                ..EpisodeRecord::default()
            })
            .collect()
    }

    #[test]
    fn episodes_the_pool_splits_on_come_first_and_agreed_ones_are_left_out() {
        let base = run(&[true, true, true, false, true]);
        let pool = vec![
            ("worse".to_string(), run(&[true, false, false, false, true])),
            ("worst".to_string(), run(&[true, false, true, true, false])),
        ];
        let ranked = rank(&base, &pool).unwrap();
        let order: Vec<(usize, usize)> = ranked.iter().map(|r| (r.index, r.disagree)).collect();
        // 1: both disagree; 2 and 4: one each (baseline successes, by index); 3: one, a
        // baseline failure, after them; 0: none.
        assert_eq!(order, [(1, 2), (2, 1), (4, 1), (3, 1), (0, 0)]);
        assert_eq!(choose(&ranked, 2), [1, 2]);
        assert_eq!(
            choose(&ranked, 10),
            [1, 2, 3, 4],
            "episode 0 tells nothing apart"
        );
        assert_eq!(success_rate(&base, Some(&[1, 2, 3])), 2.0 / 3.0);
        assert_eq!(success_rate(&base, None), 0.8);
        let short = vec![("short".to_string(), run(&[true]))];
        assert!(
            rank(&base, &short)
                .unwrap_err()
                .contains("short: 1 episodes")
        );
    }
}
