//! Which windows train and which validate: the paper's split per recording and per
//! direction (first 70 % of each recording's windows of a direction train), a held-out
//! route split the paper lacked (whole recordings validate), and subsets by duration for
//! scaling studies. Every choice is a deterministic function of recording names.

use std::path::Path;

use crate::dataset::ManifestRow;
use crate::windows::{Direction, Window, per_direction_holdout, windows};

/// A window of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WindowRef {
    /// Index of the recording in the dataset.
    pub recording: usize,
    /// The window.
    pub window: Window,
}

/// The training and validation windows.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Split {
    /// Windows that train.
    pub train: Vec<WindowRef>,
    /// Windows that validate.
    pub val: Vec<WindowRef>,
}

/// FNV-1a spread by SplitMix64: the held-out cut compares whole values.
/// A recording's route: its name without a collection pass suffix (`town-a_0012_p2` ->
/// `town-a_0012`).
fn route_of(recording: &str) -> &str {
    match recording.rsplit_once("_p") {
        Some((route, pass)) if !pass.is_empty() && pass.bytes().all(|b| b.is_ascii_digit()) => {
            route
        }
        _ => recording,
    }
}

fn name_hash(name: &str) -> u64 {
    bench_core::seed::splitmix(bench_core::seed::fnv1a(name.as_bytes()))
}

/// Recordings making up at least `minutes` of driving, chosen in a fixed pseudo-random
/// order of their names (the same subset every time; a longer subset contains a shorter).
pub fn subset_by_minutes(rows: &[ManifestRow], minutes: f64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.sort_by_key(|&i| (name_hash(&rows[i].recording), i));
    let mut out = Vec::new();
    let mut total = 0.0;
    for i in order {
        if total >= minutes {
            break;
        }
        total += rows[i].frames as f64 * 0.05 / 60.0;
        out.push(i);
    }
    out.sort();
    out
}

/// The paper's split over `labels[r]` (per-frame directions of recording `r`).
pub fn per_recording_split(labels: &[Vec<Direction>], recordings: &[usize]) -> Split {
    let mut s = Split::default();
    for &r in recordings {
        let (train, val) = per_direction_holdout(&windows(&labels[r]));
        s.train.extend(train.into_iter().map(|window| WindowRef {
            recording: r,
            window,
        }));
        s.val.extend(val.into_iter().map(|window| WindowRef {
            recording: r,
            window,
        }));
    }
    s
}

/// Held-out routes: about `val_share` of the recordings (by name hash) validate whole.
pub fn held_out_route_split(
    rows: &[ManifestRow],
    labels: &[Vec<Direction>],
    recordings: &[usize],
    val_share: f64,
) -> Split {
    let mut s = Split::default();
    let cut = (val_share.clamp(0.0, 1.0) * u64::MAX as f64) as u64;
    for &r in recordings {
        // All passes at one spawn point drive from the same place: they validate together.
        let target = if name_hash(route_of(&rows[r].recording)) < cut {
            &mut s.val
        } else {
            &mut s.train
        };
        target.extend(windows(&labels[r]).into_iter().map(|window| WindowRef {
            recording: r,
            window,
        }));
    }
    s
}

/// A recording's `direction` tensor (0 left, 1 straight, 2 right) as directions.
pub fn decode_directions(
    data: &[u8],
    path: &Path,
) -> Result<Vec<Direction>, crate::error::DataError> {
    data.iter()
        .map(|&d| match d {
            0 => Ok(Direction::Left),
            1 => Ok(Direction::Straight),
            2 => Ok(Direction::Right),
            other => Err(crate::error::DataError::format(
                path.display(),
                format!("tensor `direction` holds {other}, expected 0, 1 or 2"),
            )),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use Direction::{Left as L, Straight as S};
    use bench_core::world::map::Maneuver;

    fn row(name: &str, frames: usize) -> ManifestRow {
        ManifestRow {
            recording: name.into(),
            town: "t".into(),
            spawn_index: 0,
            feasible: vec![Maneuver::Left],
            planned: Maneuver::Left,
            verified: Maneuver::Left,
            dpsi0_deg: 0.0,
            lateral_m: 0.0,
            longitudinal_m: 0.0,
            frames,
            attempts: 1,
            windows: [0; 3],
        }
    }

    #[test]
    fn duration_subsets_are_nested_and_long_enough() {
        let rows: Vec<ManifestRow> = (0..20).map(|i| row(&format!("t_{i:04}"), 600)).collect();
        let small = subset_by_minutes(&rows, 1.5);
        let large = subset_by_minutes(&rows, 4.0);
        assert_eq!(small.len(), 3, "0.5 min each: three reach 1.5 min");
        assert_eq!(large.len(), 8);
        assert!(
            small.iter().all(|i| large.contains(i)),
            "a longer subset contains a shorter"
        );
        assert_eq!(subset_by_minutes(&rows, 1000.0).len(), 20);
    }

    #[test]
    fn splits_per_recording_and_by_route() {
        let labels = vec![vec![S; 14], [vec![S; 9], vec![L; 5]].concat()];
        let s = per_recording_split(&labels, &[0, 1]);
        // Every frame ends a window (the first four padded with frame 0). Recording 0: 14
        // straight windows -> floor(9.8) = 9 train. Recording 1: windows ending 0..=10 are
        // straight (at 10: S S S L L, 60 %), 11..=13 left -> floor(7.7) = 7 and
        // floor(2.1) = 2 train.
        assert_eq!(s.train.iter().filter(|w| w.recording == 0).count(), 9);
        let r1: Vec<_> = s
            .train
            .iter()
            .filter(|w| w.recording == 1)
            .map(|w| (w.window.end, w.window.direction))
            .collect();
        let mut want: Vec<_> = (0..7).map(|end| (end, S)).collect();
        want.extend([(11, L), (12, L)]);
        assert_eq!(r1, want);
        let rows: Vec<ManifestRow> = (0..40).map(|i| row(&format!("t_{i:04}"), 14)).collect();
        let labels: Vec<Vec<Direction>> = (0..40).map(|_| vec![S; 14]).collect();
        let all: Vec<usize> = (0..40).collect();
        let h = held_out_route_split(&rows, &labels, &all, 0.25);
        let val_recs: std::collections::BTreeSet<usize> =
            h.val.iter().map(|w| w.recording).collect();
        assert!(
            h.train.iter().all(|w| !val_recs.contains(&w.recording)),
            "whole recordings held out"
        );
        assert!(
            (4..=16).contains(&val_recs.len()),
            "about a quarter: {}",
            val_recs.len()
        );
    }

    #[test]
    fn passes_of_one_spawn_point_share_a_route() {
        assert_eq!(route_of("town-a_0012_p2"), "town-a_0012");
        assert_eq!(route_of("town-a_0012"), "town-a_0012");
        assert_eq!(route_of("my_port_0003"), "my_port_0003");
        assert_eq!(route_of("my_port_0003_p1"), "my_port_0003");
    }
}
