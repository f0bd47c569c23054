//! `roadtest bench sim`: environment steps per second on one core, sensor by sensor,
//! against physics alone measured in the same run; what the expert costs; and the full rig
//! with 0, 10 and 30 other cars.

use std::hint::black_box;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use bench_core::episode::env::{Env, EnvConfig, EpisodeStart};
use bench_core::episode::expert::{Expert, ExpertConfig};
use bench_core::episode::policy::{Action, Inputs, Policy};
use bench_core::world::map::RoutePath;
use bench_core::world::routes::route_set;
use bench_core::world::scene::Scene;
use bench_core::world::sim::VehicleSpec;
use bench_core::world::traffic::{TrafficConfig, TrafficVehicle};

use crate::cli::Context;
use crate::cli::resolve::resolve_map;

/// The expert's actions along each start (it drives once per route; every
/// configuration then replays them, so all step through the same trajectories), and the
/// seconds its `act` took in all.
fn expert_actions(
    scene: &Arc<Scene>,
    starts: &[EpisodeStart],
    steps: usize,
) -> Result<(Vec<Vec<Action>>, f64)> {
    let mut expert = Expert::new(ExpertConfig::default(), &VehicleSpec::default());
    let mut actions: Vec<Vec<Action>> = Vec::new();
    let mut expert_s = 0.0;
    for start in starts {
        let config = EnvConfig {
            inputs: Inputs::NONE,
            ..EnvConfig::default()
        };
        let mut env = Env::new(scene.clone(), config, start);
        expert.reset(0);
        let mut seq = Vec::with_capacity(steps);
        for _ in 0..steps {
            let t = Instant::now();
            let a = expert.act(&[env.observation()])?[0];
            expert_s += t.elapsed().as_secs_f64();
            env.step(&a);
            seq.push(a);
        }
        actions.push(seq);
    }
    Ok((actions, expert_s))
}

/// The configurations measured, baseline first.
fn configurations() -> [(&'static str, Inputs); 5] {
    let only = |f: fn(&mut Inputs)| {
        let mut i = Inputs::NONE;
        f(&mut i);
        i
    };
    [
        ("physics + monitor (baseline)", Inputs::NONE),
        (
            "+ telemetry + waypoints",
            only(|i| {
                i.telemetry = true;
                i.waypoints = true;
            }),
        ),
        ("+ LiDAR (2,500 rays, BEV)", only(|i| i.lidar = true)),
        ("+ camera (224 px, resize)", only(|i| i.rgb = true)),
        ("full rig", Inputs::ALL),
    ]
}

/// Median seconds over `rounds` of replaying `actions` from `starts` with `inputs` on.
fn replay_s(
    scene: &Arc<Scene>,
    starts: &[EpisodeStart],
    actions: &[Vec<Action>],
    inputs: Inputs,
    traffic: Option<&TrafficConfig>,
    rounds: usize,
) -> f64 {
    let mut per_round: Vec<f64> = (0..rounds.max(1))
        .map(|_| {
            let t = Instant::now();
            for (start, seq) in starts.iter().zip(actions) {
                let config = EnvConfig {
                    inputs,
                    traffic: traffic.cloned(),
                    ..EnvConfig::default()
                };
                let mut env = Env::new(scene.clone(), config, start);
                for a in seq {
                    black_box(env.step(a));
                }
                black_box(env.observation());
            }
            t.elapsed().as_secs_f64()
        })
        .collect();
    per_round.sort_by(f64::total_cmp);
    per_round[per_round.len() / 2]
}

pub fn bench_sim(ctx: &Context, name: &str, steps: usize, rounds: usize) -> Result<ExitCode> {
    let map = resolve_map(ctx, name)?;
    let scene = Arc::new(Scene::new(map));
    let t = Instant::now();
    scene.ground();
    let ground_s = t.elapsed().as_secs_f64();
    let cases = route_set(&scene.map, 4, 600.0);
    anyhow::ensure!(
        !cases.is_empty(),
        "{}: no routes to benchmark along",
        scene.map.name
    );
    let starts: Vec<EpisodeStart> = cases
        .iter()
        .map(|c| EpisodeStart {
            route: Arc::new(RoutePath::new(&scene.map, &c.route)),
            pose: c.spawn.pose,
            speed_mps: 8.0,
            seed: c.index as u64,
        })
        .collect();
    let (actions, expert_s) = expert_actions(&scene, &starts, steps)?;
    let total_steps = (steps * starts.len()) as f64;
    println!(
        "bench sim: {} ({} props), {} routes x {} steps, median of {} rounds, one thread; ground texture built in {:.2} s",
        scene.map.name,
        scene.props.len(),
        starts.len(),
        steps,
        rounds,
        ground_s
    );
    println!(
        "{:<32} {:>12} {:>10} {:>12}",
        "configuration", "steps/s", "ms/step", "x baseline"
    );
    let mut baseline = 0.0;
    let row = |label: &str, ms: f64, baseline: f64| {
        println!(
            "{:<32} {:>12.0} {:>10.3} {:>12.2}",
            label,
            1e3 / ms,
            ms,
            ms / baseline
        );
    };
    for (label, inputs) in configurations() {
        let ms = 1e3 * replay_s(&scene, &starts, &actions, inputs, None, rounds) / total_steps;
        if baseline == 0.0 {
            baseline = ms;
        }
        row(label, ms, baseline);
    }
    row("expert act (alone)", 1e3 * expert_s / total_steps, baseline);
    // Other cars on the full rig: their IDM and junction rule, kinematic bodies in the
    // physics, boxes for the camera and the LiDAR. The same replayed actions.
    println!(
        "{:<32} {:>12} {:>10} {:>12}",
        "full rig with traffic (reactive)", "steps/s", "ms/step", "x 0 cars"
    );
    let mut alone = 0.0;
    for cars in [0usize, 10, 30] {
        let traffic = TrafficConfig {
            count: cars,
            reactive: true,
            vehicle: TrafficVehicle::default(),
        };
        let on = (cars > 0).then_some(&traffic);
        let ms = 1e3 * replay_s(&scene, &starts, &actions, Inputs::ALL, on, rounds) / total_steps;
        if cars == 0 {
            alone = ms;
        }
        row(&format!("{cars} cars"), ms, alone);
    }
    Ok(ExitCode::SUCCESS)
}
