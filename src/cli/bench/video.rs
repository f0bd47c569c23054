//! `roadtest bench video`: what filming an episode costs (`replay --video`), as seconds per
//! minute of driving and against driving it unfilmed, measured in the same run: the
//! expert drives one route with the full sensor rig, then drives it again while the
//! frames are drawn, then while they are encoded as GIF and (where ffmpeg runs) MP4.

use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use bench_core::episode::env::{Env, EnvConfig, EpisodeStart};
use bench_core::episode::expert::{Expert, ExpertConfig};
use bench_core::episode::policy::{Inputs, Policy};
use bench_core::eval::run::replay::ReplayStep;
use bench_core::viz::film::{self, Scenery};
use bench_core::viz::video::{self, VideoKind};
use bench_core::world::map::RoutePath;
use bench_core::world::routes::route_set;
use bench_core::world::scene::Scene;
use bench_core::world::sim::{STEP_S, VehicleSpec};

use crate::cli::Context;
use crate::cli::film::Reel;
use crate::cli::resolve::resolve_map;

/// What a pass does beside driving.
#[derive(Clone, Copy, PartialEq)]
enum Pass {
    Drive,
    Draw,
    Encode(VideoKind),
}

/// One pass over `steps` steps; its seconds and the video's bytes.
fn pass(
    scene: &Arc<Scene>,
    start: &EpisodeStart,
    steps: usize,
    what: Pass,
) -> Result<(f64, usize)> {
    let vehicle = VehicleSpec::default();
    let config = EnvConfig {
        inputs: Inputs::ALL,
        vehicle: vehicle.clone(),
        ..EnvConfig::default()
    };
    let mut env = Env::new(scene.clone(), config, start);
    let mut expert = Expert::new(ExpertConfig::default(), &vehicle);
    let props: Vec<_> = scene.props.iter().map(|p| p.boxes[0].corners()).collect();
    let kind = match what {
        Pass::Encode(kind) => Some(kind),
        _ => None,
    };
    let mut reel = Reel::new(
        &Scenery {
            map: &scene.map,
            route: &start.route.points,
            props,
            title: "bench video".into(),
            total_steps: steps,
            ego_half_m: (0.5 * vehicle.length_m, 0.5 * vehicle.width_m),
        },
        kind,
    )?;
    let started = Instant::now();
    for t in 0..steps {
        let action = expert.act(&[env.observation()])?[0];
        env.step(&action);
        if what == Pass::Drive {
            continue;
        }
        let state = env.state();
        let step = ReplayStep::new(
            state.pose,
            state.speed_mps,
            action,
            0,
            std::iter::empty(),
            false,
        );
        reel.step(&env, t, &step, &(0..steps));
    }
    let (bytes, _) = reel.finish()?;
    Ok((started.elapsed().as_secs_f64(), bytes.len()))
}

pub fn bench_video(ctx: &Context, name: &str, steps: usize) -> Result<ExitCode> {
    let map = resolve_map(ctx, name)?;
    let scene = Arc::new(Scene::new(map));
    let case = route_set(&scene.map, 1, 1500.0)
        .into_iter()
        .next()
        .ok_or_else(|| anyhow::anyhow!("{}: no route to film along", scene.map.name))?;
    let start = EpisodeStart {
        route: Arc::new(RoutePath::new(&scene.map, &case.route)),
        pose: case.spawn.pose,
        speed_mps: 0.0,
        seed: 0,
    };
    scene.ground();
    let minutes = steps as f64 * STEP_S / 60.0;
    println!(
        "bench video: {} route 0, {steps} steps ({:.1} min of driving), {} frames of {}x{} at {} fps",
        scene.map.name,
        minutes,
        steps / 2,
        film::WIDTH_PX,
        film::HEIGHT_PX,
        crate::cli::film::FPS
    );
    println!(
        "{:<36} {:>10} {:>12} {:>12} {:>10}",
        "pass", "s", "s/min driven", "x drive", "KB"
    );
    let mut passes = vec![
        ("drive (expert, full rig)", Pass::Drive),
        ("drive + draw frames", Pass::Draw),
        (
            "drive + draw + GIF (pure Rust)",
            Pass::Encode(VideoKind::Gif),
        ),
    ];
    if video::ffmpeg().is_some() {
        passes.push((
            "drive + draw + MP4 (ffmpeg, 1 thread)",
            Pass::Encode(VideoKind::Mp4),
        ));
    } else {
        println!("(no ffmpeg: the MP4 pass is left out)");
    }
    let mut baseline = 0.0;
    for (label, what) in passes {
        let (secs, bytes) = pass(&scene, &start, steps, what)?;
        if baseline == 0.0 {
            baseline = secs;
        }
        println!(
            "{label:<36} {secs:>10.2} {:>12.2} {:>12.2} {:>10.0}",
            secs / minutes,
            secs / baseline,
            bytes as f64 / 1024.0
        );
    }
    Ok(ExitCode::SUCCESS)
}
