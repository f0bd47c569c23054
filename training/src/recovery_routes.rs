//! Recovery-route captures (the seed's later "recovery-route generator", whose data its
//! released checkpoint never saw): the expert starts at one of the recovery protocol's
//! controlled offsets and its correction back to the lane is recorded. They exist for the
//! recovery-attribution study — does a policy recover because it was shown recoveries,
//! or because small start jitter generalises?
//!
//! Base points are the spawn points whose route runs straight for the protocol's window
//! ([`routes::recovery_set`]), minus the protocol's own base points in that town, so the
//! protocol never measures a start a policy was trained on. Base point j takes
//! `offsets_per_base` offsets of the grid in rotation (offsets j*n .. j*n + n - 1, modulo
//! the grid), j counting on across towns — a town with fewer base points than the grid
//! has offsets must not start the rotation again, or the grid's last offsets (the
//! largest: dy +3 m) are never shown — so the whole grid is covered evenly once there are
//! enough captures ([`uncovered`] says which offsets are not). A capture is kept when the
//! protocol would call it recovered (reached and held the lane within its window) without a
//! collision; otherwise it is reported and left out. Captures are independent, run in
//! parallel and are written as they finish (the same bytes for any number of workers); a
//! committed recording is not taken again (resume).

use std::path::Path;
use std::sync::Arc;

use bench_core::eval::run::protocol::RecoverySection;
use bench_core::world::map::{Maneuver, SpawnRules};
use bench_core::world::routes::{self, RouteCase};
use bench_core::world::scene::Scene;
use rayon::prelude::*;

use crate::capture::{CaptureConfig, RecoveryOffset, roll_out_recovery, route_length_m};
use crate::dataset::{self, ManifestRow};
use crate::error::DataError;

/// How a recovery-route collection runs.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoveryCollectConfig {
    /// Seeds every capture's sensor noise and lighting.
    pub seed: u64,
    /// Length and LiDAR noise of each capture.
    pub capture: CaptureConfig,
    /// The protocol's grid, window, hold and tolerances.
    pub section: RecoverySection,
    /// The protocol's starting speed, m/s.
    pub initial_speed_mps: f64,
    /// How many of the protocol's base points per town to leave out (its `per_town`).
    pub protocol_bases: usize,
    /// The protocol's route length, metres (its base points are chosen with it).
    pub protocol_length_m: f64,
    /// Offsets taken per base point.
    pub offsets_per_base: usize,
    /// Use only the first this many base points of each town (smoke tests).
    pub max_bases: Option<usize>,
    /// Worker threads.
    pub jobs: usize,
}

/// One capture to take.
#[derive(Debug, Clone)]
pub struct RecoveryJob {
    /// The base point and its straight route.
    pub base: RouteCase,
    /// The offset from it.
    pub offset: RecoveryOffset,
}

/// What became of one job.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoveryOutcome {
    /// The town.
    pub town: String,
    /// The base point's spawn index.
    pub spawn_index: usize,
    /// The offset.
    pub offset: RecoveryOffset,
    /// The committed recording's row (None: not recovered, or a collision).
    pub row: Option<ManifestRow>,
    /// When the held stretch began, seconds (None: not recovered).
    pub time_to_recover_s: Option<f64>,
    /// Contact starts during the capture.
    pub collisions: usize,
}

/// The grid's offsets in the protocol's order: every dy, and for each every dpsi.
pub fn grid(section: &RecoverySection) -> Vec<RecoveryOffset> {
    section
        .dy_m
        .iter()
        .flat_map(|&dy_m| {
            section
                .dpsi_deg
                .iter()
                .map(move |&dpsi_deg| RecoveryOffset { dy_m, dpsi_deg })
        })
        .collect()
}

/// The recording of a recovery capture: `town-a_0017_rec_dy+2_dpsi-15`.
pub fn recording_name(town: &str, spawn_index: usize, offset: RecoveryOffset) -> String {
    format!(
        "{town}_{spawn_index:04}_rec_dy{:+}_dpsi{:+}",
        offset.dy_m, offset.dpsi_deg
    )
}

/// Whether a manifest row is a recovery capture's (by its name).
pub fn is_recovery(recording: &str) -> bool {
    recording.contains("_rec_dy")
}

/// The town's captures to take, in base-point order; `first` is the rotation index of
/// the town's first capture (the number of captures of the towns before it).
pub fn jobs(scene: &Scene, cfg: &RecoveryCollectConfig, first: usize) -> Vec<RecoveryJob> {
    let map = &scene.map;
    let length_m = route_length_m(&cfg.capture).max(cfg.protocol_length_m);
    let protocol: Vec<usize> = routes::recovery_set(map, cfg.protocol_bases, cfg.protocol_length_m)
        .iter()
        .map(|c| c.spawn.index)
        .collect();
    // One route per spawn point, in spawn order: a set as large as the spawn list.
    let all = map.spawn_points(&SpawnRules::default()).len();
    let mut bases: Vec<RouteCase> = routes::recovery_set(map, all, length_m)
        .into_iter()
        .filter(|c| !protocol.contains(&c.spawn.index))
        .collect();
    bases.sort_by_key(|c| c.spawn.index);
    bases.truncate(cfg.max_bases.unwrap_or(usize::MAX));
    let grid = grid(&cfg.section);
    let n = cfg.offsets_per_base.min(grid.len());
    bases
        .into_iter()
        .enumerate()
        .flat_map(|(j, base)| (0..n).map(move |i| (first + j * n + i, base.clone())))
        .map(|(k, base)| RecoveryJob {
            base,
            offset: grid[k % grid.len()],
        })
        .collect()
}

/// The grid's offsets that no job takes.
pub fn uncovered<'a>(
    section: &RecoverySection,
    jobs: impl IntoIterator<Item = &'a RecoveryJob>,
) -> Vec<RecoveryOffset> {
    let taken: Vec<RecoveryOffset> = jobs.into_iter().map(|j| j.offset).collect();
    grid(section)
        .into_iter()
        .filter(|o| !taken.contains(o))
        .collect()
}

fn capture_seed(seed: u64, town: &str, spawn: usize, o: RecoveryOffset) -> u64 {
    let key = format!(
        "{seed}|{town}|{spawn}|rec|{}|{}",
        o.dy_m.to_bits(),
        o.dpsi_deg.to_bits()
    );
    bench_core::seed::fnv1a(key.as_bytes())
}

/// Take `todo` (the town's [`jobs`]) into `out`. `on_done` sees every job as it settles.
pub fn collect_recovery_town(
    scene: &Arc<Scene>,
    town: &str,
    out: &Path,
    cfg: &RecoveryCollectConfig,
    todo: &[RecoveryJob],
    on_done: &(dyn Fn(&RecoveryOutcome) + Sync),
) -> Result<Vec<RecoveryOutcome>, DataError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(cfg.jobs.max(1))
        .build()?;
    pool.install(|| {
        todo.par_iter()
            .with_max_len(1)
            .map(|job| {
                let outcome = take(scene, town, out, cfg, job)?;
                on_done(&outcome);
                Ok(outcome)
            })
            .collect()
    })
}

fn take(
    scene: &Arc<Scene>,
    town: &str,
    out: &Path,
    cfg: &RecoveryCollectConfig,
    job: &RecoveryJob,
) -> Result<RecoveryOutcome, DataError> {
    let spawn = &job.base.spawn;
    let name = recording_name(town, spawn.index, job.offset);
    let done = RecoveryOutcome {
        town: town.into(),
        spawn_index: spawn.index,
        offset: job.offset,
        row: None,
        time_to_recover_s: None,
        collisions: 0,
    };
    // Resume: a committed recording that reads back whole is done.
    if let Some(row) = dataset::read_row(out, &name)? {
        if crate::batch::load_recording(out, &row).is_ok() {
            return Ok(RecoveryOutcome {
                row: Some(row),
                ..done
            });
        }
        dataset::remove_recording(out, &name);
    }
    let c = roll_out_recovery(
        scene,
        &job.base,
        job.offset,
        &cfg.section,
        cfg.initial_speed_mps,
        &cfg.capture,
        capture_seed(cfg.seed, town, spawn.index, job.offset),
    )?;
    let outcome = RecoveryOutcome {
        time_to_recover_s: c.time_to_recover_s,
        collisions: c.collisions,
        ..done
    };
    if c.time_to_recover_s.is_none() || c.collisions > 0 {
        return Ok(outcome);
    }
    let feasible = crate::collect::feasible(scene, spawn);
    let row = ManifestRow {
        recording: name,
        // The base point lies on straight road; the lane, not a fork, is what it follows.
        planned: Maneuver::Straight,
        verified: Maneuver::Straight,
        ..ManifestRow::of(town, 0, &c, &feasible, 1)
    };
    let path = dataset::write_candidate(out, &row, &c)?;
    dataset::commit_candidate(out, &path, &row)?;
    Ok(RecoveryOutcome {
        row: Some(row),
        ..outcome
    })
}

/// Kept captures per offset and town, with the expert's median time to recover.
pub fn report_table(outcomes: &[RecoveryOutcome]) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<10} {:>7} {:>9} {:>6} {:>6} {:>8} {:>10}",
        "town", "dy_m", "dpsi_deg", "tried", "kept", "windows", "median_s"
    );
    let mut keys: Vec<(String, i64, i64)> = outcomes
        .iter()
        .map(|o| {
            (
                o.town.clone(),
                (o.offset.dy_m * 1000.0).round() as i64,
                (o.offset.dpsi_deg * 1000.0).round() as i64,
            )
        })
        .collect();
    keys.sort();
    keys.dedup();
    let mut line = |label: &str, dy: String, dpsi: String, os: Vec<&RecoveryOutcome>| {
        let kept: Vec<_> = os.iter().filter_map(|o| o.row.as_ref()).collect();
        let windows: usize = kept.iter().map(|r| r.windows.iter().sum::<usize>()).sum();
        let mut times: Vec<f64> = os.iter().filter_map(|o| o.time_to_recover_s).collect();
        times.sort_by(f64::total_cmp);
        let median = times
            .get(times.len() / 2)
            .map_or("-".to_string(), |t| format!("{t:.2}"));
        let _ = writeln!(
            out,
            "{label:<10} {dy:>7} {dpsi:>9} {:>6} {:>6} {windows:>8} {median:>10}",
            os.len(),
            kept.len()
        );
    };
    for (town, dy, dpsi) in &keys {
        let os = outcomes
            .iter()
            .filter(|o| {
                &o.town == town
                    && (o.offset.dy_m * 1000.0).round() as i64 == *dy
                    && (o.offset.dpsi_deg * 1000.0).round() as i64 == *dpsi
            })
            .collect();
        line(
            town,
            format!("{:+}", *dy as f64 / 1000.0),
            format!("{:+}", *dpsi as f64 / 1000.0),
            os,
        );
    }
    line(
        "all",
        String::new(),
        String::new(),
        outcomes.iter().collect(),
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base_points_avoid_the_protocols_and_offsets_rotate_over_the_grid() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/towns/town-a.xodr");
        let scene = Scene::new(bench_core::world::map::RoadMap::from_file(path).unwrap());
        let section = RecoverySection {
            dy_m: vec![-1.0, 1.0],
            dpsi_deg: vec![0.0, 15.0, 30.0],
            window_s: 5.0,
            hold_s: 1.0,
            e_y_tol_m: 0.5,
            e_psi_tol_deg: 5.0,
        };
        let cfg = RecoveryCollectConfig {
            seed: 0,
            capture: CaptureConfig::default(),
            section,
            initial_speed_mps: 8.05,
            protocol_bases: 6,
            protocol_length_m: 120.0,
            offsets_per_base: 4,
            max_bases: None,
            jobs: 1,
        };
        let protocol: Vec<usize> = routes::recovery_set(&scene.map, 6, 120.0)
            .iter()
            .map(|c| c.spawn.index)
            .collect();
        assert_eq!(protocol.len(), 6);
        let jobs = jobs(&scene, &cfg, 0);
        let bases: Vec<usize> = jobs.iter().map(|j| j.base.spawn.index).collect();
        assert!(bases.len() >= 4 * 10, "{} jobs", bases.len());
        assert!(
            bases.iter().all(|b| !protocol.contains(b)),
            "{bases:?} vs {protocol:?}"
        );
        assert!(bases.windows(2).all(|w| w[0] <= w[1]), "spawn order");
        // Four offsets per base point, in rotation over the six of the grid.
        let g = grid(&cfg.section);
        assert_eq!(g.len(), 6);
        for (k, job) in jobs.iter().enumerate() {
            assert_eq!(job.offset, g[k % 6]);
            assert_eq!(job.base.spawn.index, bases[k / 4 * 4]);
        }
        assert!(uncovered(&cfg.section, &jobs).is_empty());
        // A second town's rotation goes on from the first's: with one offset per base
        // point and a first town of fewer base points than the grid, the rest of the grid
        // falls to the next town instead of its first offsets again.
        let one = RecoveryCollectConfig {
            offsets_per_base: 1,
            max_bases: Some(4),
            ..cfg.clone()
        };
        let a = super::jobs(&scene, &one, 0);
        assert_eq!(a.len(), 4);
        assert_eq!(uncovered(&one.section, &a), vec![g[4], g[5]]);
        let b = super::jobs(&scene, &one, a.len());
        let offsets: Vec<_> = b.iter().map(|j| j.offset).collect();
        assert_eq!(offsets, vec![g[4], g[5], g[0], g[1]]);
        assert!(uncovered(&one.section, a.iter().chain(&b)).is_empty());
        let name = recording_name("town-a", 17, g[1]);
        assert_eq!(name, "town-a_0017_rec_dy-1_dpsi+15");
        assert!(is_recovery(&name) && !is_recovery("town-a_0017_p2"));
    }
}
