//! `roadtest replay RUN --episode N`: what a kept replay record says (steps, distance,
//! the events and when), and with `--check` whether making the episode again here drives
//! it exactly as recorded, step by step (the records' exact digests), and with `--video`
//! a video of the episode made again (MP4, WebP or GIF: [`super::film`]).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use bench_core::eval::run::replay::{self, Replay, event};
use bench_core::eval::run::rundir;
use bench_core::viz::video::VideoKind;
use clap::Args;

use super::verify::{Remake, remake};
use super::{BadInput, Context};

#[derive(Args)]
#[command(
    after_help = "Examples:\n  roadtest replay results/recovery-bundled-v1 --episode 87\n  roadtest replay runs/my-run --episode 3 --check\n  roadtest replay runs/my-run --episode 3 --video ep3.mp4   (or .webp, .gif)\n\nReplays are kept for failed episodes (evaluate --record failed, the default; --record all keeps every one).\nExit codes of --check: 0 the episode re-ran exactly, 1 it differs (the first step named), 2 it cannot be re-made here."
)]
pub struct ReplayArgs {
    /// A finished run directory.
    run: PathBuf,
    /// The episode (its index in the run); with --check and no --episode, every episode
    /// the run kept a replay of.
    #[arg(long)]
    episode: Option<usize>,
    /// Make the episode again here and compare it with the record, step by step.
    #[arg(long)]
    check: bool,
    /// Film the episode, made again here, into this file: .mp4 (H.264) or .webp through
    /// the system's ffmpeg, .gif without it. The camera (224 px), the LiDAR BEV, a map
    /// around the car and a strip with the speed, the action and the events.
    #[arg(long, value_name = "FILE")]
    video: Option<PathBuf>,
    #[command(flatten)]
    remake: Remake,
}

fn read(path: &std::path::Path) -> Result<Replay> {
    let bytes = bench_core::fsutil::read(path).map_err(|e| {
        BadInput(format!(
            "{}: cannot read it ({e}); evaluate keeps replays of failed episodes (--record failed), or of all with --record all",
            path.display()
        ))
    })?;
    Ok(Replay::decode(&bytes, &path.display().to_string()).map_err(|e| BadInput(e.to_string()))?)
}

/// The events of a record, one line each, with the time they happened.
fn events(r: &Replay) -> Vec<String> {
    let mut out = Vec::new();
    for (t, s) in r.steps.iter().enumerate() {
        for (bit, what) in [
            (event::PROP_CONTACT, "touched a prop"),
            (event::VEHICLE_CONTACT, "touched a car"),
            (event::LEFT_ROAD, "left the driving lanes"),
            (event::INTERVENTION, "the safety driver stepped in"),
        ] {
            if s.events & bit != 0 {
                out.push(format!(
                    "  {:7.2} s  step {t:5}  {what}",
                    (t + 1) as f64 * bench_core::world::sim::STEP_S
                ));
            }
        }
    }
    out
}

/// The episodes `dir` kept a replay of, in order.
fn kept(dir: &std::path::Path) -> Vec<usize> {
    let mut out: Vec<usize> = std::fs::read_dir(dir.join(replay::REPLAYS_DIR))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter_map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    name.strip_suffix(".replay")?.parse().ok()
                })
                .collect()
        })
        .unwrap_or_default();
    out.sort_unstable();
    out
}

fn summary(path: &std::path::Path, recorded: &Replay) {
    let driven_m: f64 = recorded
        .steps
        .windows(2)
        .map(|w| (w[1].pose.position_m - w[0].pose.position_m).norm())
        .sum();
    let cars = recorded.steps.first().map_or(0, |s| s.cars.len());
    println!(
        "{}: {} steps ({:.2} s), {driven_m:.1} m driven, {cars} other cars",
        path.display(),
        recorded.steps.len(),
        recorded.steps.len() as f64 * bench_core::world::sim::STEP_S
    );
    for line in events(recorded) {
        println!("{line}");
    }
}

pub fn run(ctx: &Context, args: ReplayArgs) -> Result<ExitCode> {
    let episodes = match (args.episode, args.check) {
        (Some(n), _) => vec![n],
        (None, true) => kept(&args.run),
        (None, false) => bail!(BadInput(
            "name the episode to show with --episode N (--check alone checks every kept replay)"
                .into()
        )),
    };
    if episodes.is_empty() {
        bail!(BadInput(format!(
            "{}: keeps no replay (evaluate --record failed keeps those of failed episodes, --record all every one)",
            args.run.display()
        )));
    }
    if let Some(video) = &args.video {
        let Some(n) = args.episode else {
            bail!(BadInput(
                "--video: name the episode to film with --episode N".into()
            ));
        };
        return film(ctx, &args, n, video);
    }
    if !args.check {
        let path = replay::path(&args.run, episodes[0]);
        summary(&path, &read(&path)?);
        return Ok(ExitCode::SUCCESS);
    }
    let mut recorded = Vec::new();
    for &n in &episodes {
        recorded.push((n, read(&replay::path(&args.run, n))?));
    }
    let (records, mut plan) = remake(ctx, &args.run, &args.remake, "all")?;
    if let Some(n) = episodes
        .iter()
        .find(|n| !records.iter().any(|r| r.index == **n))
    {
        bail!(BadInput(format!(
            "{}: holds no episode {n}",
            args.run.display()
        )));
    }
    plan.specs
        .retain(|s| episodes.binary_search(&s.index).is_ok());
    rundir::create(&plan.out)?;
    let started = std::time::Instant::now();
    let ran = super::evaluate::run_pending(&plan);
    let again: Vec<Result<Replay>> = episodes
        .iter()
        .map(|&n| read(&replay::path(&plan.out, n)))
        .collect();
    let _ = std::fs::remove_dir_all(&plan.out);
    ran?;
    let secs = started.elapsed().as_secs_f64();
    let mut steps = 0;
    for ((n, recorded), again) in recorded.iter().zip(again) {
        let again = again?;
        steps += recorded.steps.len();
        if let Some(t) = recorded.first_difference(&again) {
            let at = |r: &Replay| {
                r.steps.get(t).map_or("no such step".to_string(), |s| {
                    format!(
                        "ego at ({:.2}, {:.2}) m, {:.2} m/s",
                        s.pose.position_m.x, s.pose.position_m.y, s.speed_mps
                    )
                })
            };
            println!(
                "replay {} episode {n}: differs from step {t} ({:.2} s) of {} recorded, {} re-made: recorded {}, re-made {}",
                args.run.display(),
                (t + 1) as f64 * bench_core::world::sim::STEP_S,
                recorded.steps.len(),
                again.steps.len(),
                at(recorded),
                at(&again)
            );
            return Ok(ExitCode::from(1));
        }
    }
    let which = match episodes[..] {
        [n] => format!("episode {n}"),
        _ => format!("{} episodes", episodes.len()),
    };
    println!(
        "replay {} {which}: re-made in {secs:.1} s, all {steps} steps exactly as recorded",
        args.run.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `--video`: film episode `n` into `video`.
fn film(ctx: &Context, args: &ReplayArgs, n: usize, video: &std::path::Path) -> Result<ExitCode> {
    let Some(kind) = VideoKind::of(video) else {
        bail!(BadInput(format!(
            "--video {}: the file name must end in .mp4, .webp or .gif",
            video.display()
        )));
    };
    let kept = replay::path(&args.run, n);
    let recorded = kept.exists().then(|| read(&kept)).transpose()?;
    let (records, plan) = remake(ctx, &args.run, &args.remake, "none")?;
    let Some(rec) = records.iter().find(|r| r.index == n) else {
        bail!(BadInput(format!(
            "{}: holds no episode {n}",
            args.run.display()
        )));
    };
    let title = super::film::title(&args.run, rec, &plan);
    let town = plan.town(&rec.town)?;
    let filmed = super::film::film(
        &plan,
        &town,
        n,
        kind,
        title,
        recorded.as_ref(),
        0..usize::MAX,
    )?;
    bench_core::fsutil::write(video, &filmed.bytes)?;
    println!(
        "wrote {}: episode {n}, {} frames ({:.1} s at {} fps, {}x{}), {:.0} KB, made in {:.1} s; {}",
        video.display(),
        filmed.frames,
        filmed.frames as f64 / f64::from(super::film::FPS),
        super::film::FPS,
        bench_core::viz::film::WIDTH_PX,
        bench_core::viz::film::HEIGHT_PX,
        filmed.bytes.len() as f64 / 1024.0,
        filmed.secs,
        filmed.record_words()
    );
    Ok(match filmed.against_record {
        Some(Some(_)) => ExitCode::from(1),
        _ => ExitCode::SUCCESS,
    })
}
