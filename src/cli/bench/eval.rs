//! `roadtest bench eval`: the full closed loop (sensors, policy, physics, monitor) against
//! the policy's pure inference on the very observations the loop produced, in one run.

use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use bench_core::episode::env::{Env, EnvConfig, EpisodeStart};
use bench_core::episode::policy::{Inputs, Observation};
use bench_core::world::map::RoutePath;
use bench_core::world::routes::route_set;
use bench_core::world::scene::Scene;
use bench_core::world::sim::VehicleSpec;

use crate::cli::resolve::resolve_map;
use crate::cli::{BadInput, Context};

/// An environment at the start of the first `length_m` route of `map` (a built-in town
/// or an OpenDRIVE file), at `speed_mps`, observing `inputs` with `history_k` frames.
pub fn env_on_route(
    ctx: &Context,
    map: &str,
    length_m: f64,
    speed_mps: f64,
    inputs: Inputs,
    history_k: usize,
) -> Result<Env> {
    let scene = Arc::new(Scene::new(resolve_map(ctx, map)?));
    scene.ground();
    let case = route_set(&scene.map, 1, length_m)
        .pop()
        .ok_or_else(|| BadInput(format!("{map}: no {length_m} m route")))?;
    let start = EpisodeStart {
        route: Arc::new(RoutePath::new(&scene.map, &case.route)),
        pose: case.spawn.pose,
        speed_mps,
        seed: 0,
    };
    let config = EnvConfig {
        inputs,
        history_k,
        ..EnvConfig::default()
    };
    Ok(Env::new(scene, config, &start))
}

pub fn bench_eval(
    ctx: &Context,
    policy: &str,
    engine: policies::onnx::EngineChoice,
    map: &str,
    steps: usize,
) -> Result<ExitCode> {
    let loaded = policies::load(policy, &VehicleSpec::default(), engine)?;
    let mut p = (loaded.factory)()?;
    let mut env = env_on_route(ctx, map, 600.0, 8.0, p.inputs(), p.history_k())?;
    let scene = env.scene().clone();
    // Warm up (first calls allocate), then the loop, keeping every observation.
    for _ in 0..5 {
        p.act(&[env.observation()])?;
    }
    let mut seen: Vec<Observation> = Vec::with_capacity(steps);
    let (mut loop_s, mut act_in_loop_s) = (0.0, 0.0);
    for _ in 0..steps {
        let t = Instant::now();
        let obs = env.observation();
        let ta = Instant::now();
        let action = p.act(&[obs])?[0];
        act_in_loop_s += ta.elapsed().as_secs_f64();
        env.step(&action);
        loop_s += t.elapsed().as_secs_f64();
        seen.push(env.observation().clone());
    }
    p.reset(0);
    let t = Instant::now();
    for o in &seen {
        std::hint::black_box(p.act(&[o])?);
    }
    let infer_s = t.elapsed().as_secs_f64();
    // A split policy's single graph on the same observations, for comparison.
    let single_s = if loaded.engine.ends_with("/split") {
        Some(single_graph_s(policy, engine, &seen)?)
    } else {
        None
    };
    let n = steps as f64;
    println!(
        "bench eval: policy {} ({}), {} steps on {}, one thread, batch 1",
        loaded.name, loaded.engine, steps, scene.map.name
    );
    println!(
        "{:<40} {:>10} {:>10} {:>12}",
        "measurement", "steps/s", "ms/step", "x inference"
    );
    let row = |label: &str, secs: f64| {
        println!(
            "{:<40} {:>10.0} {:>10.3} {:>12.2}",
            label,
            n / secs,
            1e3 * secs / n,
            secs / infer_s
        );
    };
    row("pure inference (baseline)", infer_s);
    row("full loop: sensors + policy + physics", loop_s);
    row("  of which the policy call", act_in_loop_s);
    row("  of which the environment", loop_s - act_in_loop_s);
    if let Some(single_s) = single_s {
        row("pure inference, single graph", single_s);
    }
    println!(
        "overhead ratio (full loop / pure inference): {:.2}",
        loop_s / infer_s
    );
    Ok(ExitCode::SUCCESS)
}

/// Seconds of pure inference of `policy`'s single graph over `seen`, after a warm-up.
fn single_graph_s(
    policy: &str,
    engine: policies::onnx::EngineChoice,
    seen: &[Observation],
) -> Result<f64> {
    let single = policies::load_with(
        policy,
        &VehicleSpec::default(),
        engine,
        policies::onnx::Graphs::Single,
    )?;
    let mut p = (single.factory)()?;
    for o in seen.iter().take(5) {
        p.act(&[o])?;
    }
    let t = Instant::now();
    for o in seen {
        std::hint::black_box(p.act(&[o])?);
    }
    Ok(t.elapsed().as_secs_f64())
}
