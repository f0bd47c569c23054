//! `roadtest collect`: the paper's route generator over towns, writing a dataset.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Context as _, Result};
use bench_core::world::map::SpawnRules;
use bench_core::world::scene::Scene;
use clap::Args;
use training::collect::{CollectConfig, collect_town};
use training::dataset::{self, ManifestRow};

use super::resolve::{builtins, resolve_map};
use super::{BadInput, Context};

#[derive(Args)]
#[command(
    after_help = "Examples:\n  roadtest collect --out data/demos\n  roadtest collect --towns town-a --frames 200 --retries 5 --out data/small\n  roadtest collect --out data/demos --resume\n  roadtest collect --out data/seed-scale --passes 5 --resume   # the paper's scale, in resumable pieces\n  roadtest collect --recovery --out data/recovery               # the expert's corrections from the recovery grid's offsets\n  roadtest collect --traffic 3 --out data/demos-traffic           # demonstrations among other cars\n  roadtest collect --recovery --offsets-per-base 3 --out data/demos --resume   # added to a collection"
)]
pub struct CollectArgs {
    /// Comma-separated towns (built-in names or .xodr files); default: the training towns.
    #[arg(long, value_delimiter = ',')]
    towns: Vec<String>,
    #[arg(long, default_value = "data/demos")]
    out: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Frames per capture (default 600 = the paper's 30 s; 120 = 6 s with --recovery).
    #[arg(long)]
    frames: Option<usize>,
    /// LiDAR range noise of the demonstrations, metres (standard deviation).
    #[arg(long, default_value_t = training::capture::CAPTURE_LIDAR_NOISE_STD_M)]
    lidar_noise_std_m: f64,
    /// Attempts per spawn point before giving up on it.
    #[arg(long, default_value_t = 20)]
    retries: usize,
    /// Captures per maneuver per town (default: no limit).
    #[arg(long)]
    quota: Option<usize>,
    #[arg(long)]
    jobs: Option<usize>,
    /// Use only the first N spawn points of each town (quick looks).
    #[arg(long)]
    max_spawns: Option<usize>,
    /// Captures per spawn point, one per pass, each with its own draws and, where the fork
    /// allows, a maneuver not yet recorded there (1: the paper's generator).
    #[arg(long, default_value_t = 1)]
    passes: usize,
    /// Other cars per km of driving lane during the captures (reactive, IDM; NoCrash's
    /// regular is 3, dense 15). A capture with a collision is not kept.
    #[arg(long, default_value_t = 0.0)]
    traffic: f64,
    /// Start every capture exactly at its spawn point instead of the paper's jittered
    /// start (heading +-3 deg, lateral +-0.25 m, longitudinal +-0.5 m): the no-jitter arm
    /// of the recovery-attribution study.
    #[arg(long)]
    no_start_jitter: bool,
    /// Continue a collection in --out (finished recordings are kept).
    #[arg(long)]
    resume: bool,
    /// Recovery-route captures instead: the expert starts at the recovery protocol's
    /// offsets from straight lanes that are not the protocol's base points, and its
    /// correction is recorded (kept when the protocol would call it recovered). They join
    /// the collection in --out, beside any route-generator recordings.
    #[arg(long)]
    recovery: bool,
    /// With --recovery: the protocol whose grid, window, tolerances, starting speed and
    /// base points are used.
    #[arg(long, default_value = "recovery", requires = "recovery")]
    protocol: String,
    /// With --recovery: offsets per base point, taken from the grid in rotation.
    #[arg(long, default_value_t = 1, requires = "recovery")]
    offsets_per_base: usize,
}

pub fn run(ctx: &Context, args: CollectArgs) -> Result<ExitCode> {
    let towns: Vec<String> = if args.towns.is_empty() {
        builtins(ctx)?
            .iter()
            .filter(|t| t.spec.town.role == bench_core::world::towns::Role::Train)
            .map(|t| t.name().to_string())
            .collect()
    } else {
        args.towns.clone()
    };
    let frames = checked_frames(&args)?;
    let manifest = args.out.join(dataset::MANIFEST_FILE);
    if manifest.exists() && !args.resume {
        return Err(BadInput(format!(
            "{}: holds a collection; pass --resume to continue it, or choose another --out",
            args.out.display()
        ))
        .into());
    }
    dataset::check_format(&args.out, true)?;
    std::fs::create_dir_all(args.out.join(dataset::RECORDINGS_DIR))
        .with_context(|| format!("{}: cannot create", args.out.display()))?;
    let jobs = super::jobs_or_all_cores(args.jobs);
    let cfg = CollectConfig {
        seed: args.seed,
        capture: training::capture::CaptureConfig {
            frames,
            lidar_noise_std_m: args.lidar_noise_std_m,
            traffic_per_km: args.traffic,
        },
        retries: args.retries,
        quota: args.quota,
        jobs,
        max_spawns: args.max_spawns,
        passes: args.passes,
        start_jitter: !args.no_start_jitter,
    };
    if args.recovery {
        return super::collect_recovery::run(
            ctx,
            &args.out,
            &towns,
            &cfg,
            &args.protocol,
            args.offsets_per_base,
        );
    }
    let (scenes, total) = scenes(ctx, &towns, &args)?;
    let bar = super::progress_bar(total, "spawn points");
    let mut rows: Vec<ManifestRow> = Vec::new();
    for (name, scene) in &scenes {
        bar.set_message(name.clone());
        let outcomes = collect_town(scene, name, &args.out, &cfg, &|_| bar.inc(1))?;
        rows.extend(outcomes.into_iter().filter_map(|o| o.row));
    }
    bar.finish_and_clear();
    dataset::write_manifest(&args.out, rows.clone(), |r| {
        !training::recovery_routes::is_recovery(&r.recording)
    })?;
    print!("{}", dataset::training_set_table(&rows));
    println!(
        "{} recordings in {} ({} towns); manifest {}",
        rows.len(),
        args.out.display(),
        scenes.len(),
        manifest.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// Each town's scene, and the spawn-point visits the collection makes over all of them.
#[allow(clippy::type_complexity)]
fn scenes(
    ctx: &Context,
    towns: &[String],
    args: &CollectArgs,
) -> Result<(Vec<(String, Arc<Scene>)>, u64)> {
    let mut scenes = Vec::new();
    let mut total = 0u64;
    for t in towns {
        let map = resolve_map(ctx, t)?;
        let name = map.name.clone();
        total += map
            .spawn_points(&SpawnRules::default())
            .len()
            .min(args.max_spawns.unwrap_or(usize::MAX)) as u64
            * args.passes as u64;
        scenes.push((name, Arc::new(Scene::new(map))));
    }
    Ok((scenes, total))
}

/// The capture length, once every numeric argument is checked.
fn checked_frames(args: &CollectArgs) -> Result<usize> {
    if !(1..=64).contains(&args.passes) {
        return Err(BadInput(format!("--passes {}: expected 1..=64", args.passes)).into());
    }
    let default_frames = if args.recovery {
        RECOVERY_FRAMES
    } else {
        training::capture::CAPTURE_FRAMES
    };
    let frames = args.frames.unwrap_or(default_frames);
    if !(1..=100_000).contains(&frames) || args.retries == 0 {
        return Err(
            BadInput("--frames must be in 1..=100000 and --retries at least 1".into()).into(),
        );
    }
    if !(0.0..=bench_core::eval::run::protocol::MAX_DENSITY_PER_KM).contains(&args.traffic) {
        return Err(BadInput(format!(
            "--traffic {}: expected 0..={} cars per km of driving lane",
            args.traffic,
            bench_core::eval::run::protocol::MAX_DENSITY_PER_KM
        ))
        .into());
    }
    if !(0.0..=1.0).contains(&args.lidar_noise_std_m) {
        return Err(BadInput("--lidar-noise-std-m must be in [0, 1] m".into()).into());
    }
    Ok(frames)
}

/// A recovery capture's default length: the protocol's 5 s window and 1 s hold.
pub const RECOVERY_FRAMES: usize = 120;
