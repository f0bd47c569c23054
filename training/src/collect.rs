//! The paper's route generator over a town: every spawn point, the feasible maneuvers at
//! its next fork (straight only where no fork is near), up to `retries` attempts that each
//! draw a maneuver and a start perturbation from the attempt's own seed, drive the expert
//! and keep the capture only if the executed maneuver is the planned one, the drive was
//! clean (no collision, no off-road event) and the maneuver's quota for the town is not
//! full. Spawn points run in parallel; quotas are settled afterwards in spawn order (a
//! spawn point turned away by a full quota tries again with that maneuver excluded), so
//! the result is the same for any number of workers. Each kept capture is written as one
//! safetensors file plus a one-row CSV, atomically; a spawn point whose row exists is done
//! (resume).
//!
//! `passes` > 1 visits every spawn point again, each pass with its own draws (pass 0 draws
//! exactly as a one-pass collection, so a collection grows by adding passes), its first
//! attempts preferring a maneuver the spawn point has not yet been recorded with: the
//! seed's 448 captures from two towns' 118 spawn points need several per spawn point, and
//! other maneuvers add turns rather than repeats. Pass p's recordings are named
//! `TOWN_SPAWN_pP`; quotas count every pass.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use bench_core::world::map::{Maneuver, SpawnPoint, SpawnRules};
use bench_core::world::scene::Scene;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::capture::{Capture, CaptureConfig, Sensors, roll_out_with};
use crate::dataset;
use crate::error::DataError;
use bench_core::episode::env::StartPerturbation;

/// How a collection runs.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectConfig {
    /// Seeds every draw.
    pub seed: u64,
    /// Length and LiDAR noise of each capture.
    pub capture: CaptureConfig,
    /// Attempts per spawn point before giving up on it.
    pub retries: usize,
    /// Captures per maneuver per town (None: no limit).
    pub quota: Option<usize>,
    /// Worker threads.
    pub jobs: usize,
    /// Use only the first this many spawn points of each town (smoke tests, quick looks).
    pub max_spawns: Option<usize>,
    /// Captures sought per spawn point, one per pass (1: the paper's generator).
    pub passes: usize,
    /// Start each capture from the paper's jittered pose (false: exactly at the spawn
    /// point; the draws are made either way, so everything else about a capture stays).
    pub start_jitter: bool,
}

/// What happened at one spawn point.
#[derive(Debug, Clone, PartialEq)]
pub struct SpawnOutcome {
    /// The town.
    pub town: String,
    /// The spawn point.
    pub spawn_index: usize,
    /// The pass (0 first).
    pub pass: usize,
    /// Maneuvers its next fork offers.
    pub feasible: Vec<Maneuver>,
    /// The kept capture's manifest row, if any.
    pub row: Option<dataset::ManifestRow>,
    /// Captures tried.
    pub attempts: usize,
}

fn attempt_seed(seed: u64, town: &str, spawn: usize, pass: usize, attempt: usize) -> u64 {
    // Pass 0 keeps the one-pass key, so its captures are those of a one-pass collection.
    let key = match pass {
        0 => format!("{seed}|{town}|{spawn}|{attempt}"),
        p => format!("{seed}|{town}|{spawn}|p{p}|{attempt}"),
    };
    bench_core::seed::fnv1a(key.as_bytes())
}

/// The feasible maneuvers at the fork ahead of `spawn` (straight where there is none).
pub fn feasible(scene: &Scene, spawn: &SpawnPoint) -> Vec<Maneuver> {
    scene
        .map
        .fork_ahead(spawn.at)
        .map(|f| f.maneuvers())
        .unwrap_or_else(|| vec![Maneuver::Straight])
}

/// Attempts at one spawn point with `excluded` maneuvers left out (their quota is full);
/// the first verified, clean capture and how many attempts it took. The first
/// [`PREFER_ATTEMPTS`] attempts draw only from maneuvers not in `had` (recorded here in an
/// earlier pass) when there are such; the rest from all that remain, so a rare maneuver
/// (a straight that the next junction turns) costs a few attempts, not all of them.
fn try_spawn(
    scene: &Arc<Scene>,
    town: &str,
    spawn: &SpawnPoint,
    pass: usize,
    cfg: &CollectConfig,
    excluded: &[Maneuver],
    had: &[Maneuver],
) -> (Option<Capture>, usize) {
    let choices: Vec<Maneuver> = feasible(scene, spawn)
        .into_iter()
        .filter(|m| !excluded.contains(m))
        .collect();
    if choices.is_empty() {
        return (None, 0);
    }
    let new: Vec<Maneuver> = choices
        .iter()
        .copied()
        .filter(|m| !had.contains(m))
        .collect();
    for attempt in 0..cfg.retries {
        let mut rng =
            ChaCha8Rng::seed_from_u64(attempt_seed(cfg.seed, town, spawn.index, pass, attempt));
        let pool = if attempt < PREFER_ATTEMPTS && !new.is_empty() {
            &new
        } else {
            &choices
        };
        let planned = pool[rng.random_range(0..pool.len())];
        let drawn = StartPerturbation::draw(&mut rng);
        let start = if cfg.start_jitter {
            drawn
        } else {
            StartPerturbation::NONE
        };
        let seed = rng.random();
        let drive =
            |sensors| roll_out_with(scene, spawn, planned, &start, &cfg.capture, seed, sensors);
        let kept = |c: &Capture| {
            c.executed == Some(planned) && c.collisions == 0 && c.off_road_events == 0
        };
        // Most attempts fail verification (a spawn point whose fork never verifies spends
        // all of them), so each is first driven without the camera and LiDAR, and only a
        // kept drive is driven again, the same drive, with them.
        let Ok(dry) = drive(Sensors::Off) else {
            continue;
        };
        if !kept(&dry) {
            continue;
        }
        let Ok(c) = drive(Sensors::On) else {
            continue;
        };
        if kept(&c) {
            return (Some(c), attempt + 1);
        }
    }
    (None, cfg.retries)
}

/// Attempts that prefer a maneuver a spawn point has not been recorded with.
pub const PREFER_ATTEMPTS: usize = 3;

/// Run the generator over one town, writing into `out`: `cfg.passes` passes over its
/// spawn points. `on_spawn` sees every settled spawn point of every pass (for progress).
pub fn collect_town(
    scene: &Arc<Scene>,
    town: &str,
    out: &Path,
    cfg: &CollectConfig,
    on_spawn: &(dyn Fn(&SpawnOutcome) + Sync),
) -> Result<Vec<SpawnOutcome>, DataError> {
    let mut all: Vec<SpawnOutcome> = Vec::new();
    for pass in 0..cfg.passes.max(1) {
        let outcomes = collect_pass(scene, town, out, cfg, pass, &all, on_spawn)?;
        all.extend(outcomes);
    }
    Ok(all)
}

/// The spawn points of this pass already settled on disk: resumed rows whose recording
/// reads back whole (a truncated or corrupt file is removed and collected again).
fn settled(
    scene: &Arc<Scene>,
    town: &str,
    out: &Path,
    pass: usize,
    spawns: &[SpawnPoint],
) -> Result<BTreeMap<usize, SpawnOutcome>, DataError> {
    let mut outcomes: BTreeMap<usize, SpawnOutcome> = BTreeMap::new();
    for sp in spawns {
        let row =
            dataset::read_row(out, &dataset::recording_name(town, sp.index, pass))?.filter(|row| {
                match crate::batch::load_recording(out, row) {
                    Ok(_) => true,
                    Err(_) => {
                        dataset::remove_recording(out, &row.recording);
                        false
                    }
                }
            });
        if let Some(row) = row {
            outcomes.insert(
                sp.index,
                SpawnOutcome {
                    town: town.into(),
                    spawn_index: sp.index,
                    pass,
                    feasible: feasible(scene, sp),
                    row: Some(row),
                    attempts: 0,
                },
            );
        }
    }
    Ok(outcomes)
}

/// One attempt round over the pending spawn points, in parallel: a capture that verified
/// is written as a candidate. (spawn index, candidate file, its row, attempts).
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn attempt_all(
    scene: &Arc<Scene>,
    town: &str,
    out: &Path,
    cfg: &CollectConfig,
    pass: usize,
    pending: &[&SpawnPoint],
    excluded: &BTreeMap<usize, Vec<Maneuver>>,
    had: &BTreeMap<usize, Vec<Maneuver>>,
) -> Result<Vec<(usize, Option<PathBuf>, Option<dataset::ManifestRow>, usize)>, DataError> {
    pending
        .par_iter()
        .with_max_len(1)
        .map(|sp| {
            let ex = excluded.get(&sp.index).cloned().unwrap_or_default();
            let had = had.get(&sp.index).map_or(&[][..], Vec::as_slice);
            let (capture, attempts) = try_spawn(scene, town, sp, pass, cfg, &ex, had);
            match capture {
                Some(c) => {
                    let row =
                        dataset::ManifestRow::of(town, pass, &c, &feasible(scene, sp), attempts);
                    let path = dataset::write_candidate(out, &row, &c)?;
                    Ok((sp.index, Some(path), Some(row), attempts))
                }
                None => Ok((sp.index, None, None, attempts)),
            }
        })
        .collect()
}

/// One pass over the town's spawn points; `before` are the earlier passes' outcomes
/// (their maneuvers are avoided where the fork allows, and their captures fill quotas).
fn collect_pass(
    scene: &Arc<Scene>,
    town: &str,
    out: &Path,
    cfg: &CollectConfig,
    pass: usize,
    before: &[SpawnOutcome],
    on_spawn: &(dyn Fn(&SpawnOutcome) + Sync),
) -> Result<Vec<SpawnOutcome>, DataError> {
    let mut spawns = scene.map.spawn_points(&SpawnRules::default());
    spawns.truncate(cfg.max_spawns.unwrap_or(usize::MAX));
    let mut outcomes = settled(scene, town, out, pass, &spawns)?;
    // The maneuvers each spawn point has from earlier passes: preferred against.
    let had: BTreeMap<usize, Vec<Maneuver>> = spawns
        .iter()
        .map(|sp| {
            let ms = before
                .iter()
                .filter(|o| o.spawn_index == sp.index)
                .filter_map(|o| o.row.as_ref().map(|r| r.verified))
                .collect();
            (sp.index, ms)
        })
        .collect();
    let mut excluded: BTreeMap<usize, Vec<Maneuver>> = BTreeMap::new();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(cfg.jobs.max(1))
        .build()?;
    loop {
        let pending: Vec<&SpawnPoint> = spawns
            .iter()
            .filter(|s| !outcomes.contains_key(&s.index))
            .collect();
        if pending.is_empty() {
            break;
        }
        // Drive in parallel; captures are written as candidates and settled below.
        let tried =
            pool.install(|| attempt_all(scene, town, out, cfg, pass, &pending, &excluded, &had))?;
        let mut changed = false;
        for (index, path, row, attempts) in tried {
            let sp = spawns.iter().find(|s| s.index == index).expect("spawn");
            let accept = row.as_ref().is_some_and(|r| {
                let used = outcomes
                    .values()
                    .chain(before)
                    .filter(|o| o.row.as_ref().is_some_and(|x| x.verified == r.verified))
                    .count();
                cfg.quota.is_none_or(|q| used < q)
            });
            if let (true, Some(path), Some(row)) = (accept, &path, &row) {
                dataset::commit_candidate(out, path, row)?;
            } else if let (Some(path), Some(row)) = (&path, &row) {
                // Quota full: drop the file and try this spawn point without that maneuver.
                let _ = std::fs::remove_file(path);
                excluded.entry(index).or_default().push(row.verified);
                changed = true;
                continue;
            }
            let o = SpawnOutcome {
                town: town.into(),
                spawn_index: index,
                pass,
                feasible: feasible(scene, sp),
                row: if accept { row } else { None },
                attempts,
            };
            on_spawn(&o);
            outcomes.insert(index, o);
            changed = true;
        }
        if !changed {
            break;
        }
    }
    Ok(outcomes.into_values().collect())
}
