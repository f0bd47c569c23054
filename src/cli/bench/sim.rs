//! `roadtest bench sim`: environment steps per second on one core, sensor by sensor,
//! against physics alone measured in the same run; what the expert costs; and the full rig
//! with 0, 10 and 30 other cars.

use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use bench_core::bench;
use bench_core::episode::env::EpisodeStart;
use bench_core::episode::policy::Inputs;
use bench_core::world::map::RoutePath;
use bench_core::world::routes::route_set;
use bench_core::world::scene::Scene;
use bench_core::world::traffic::{TrafficConfig, TrafficVehicle};

use crate::cli::Context;
use crate::cli::resolve::resolve_map;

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
    let (actions, expert_s) = bench::expert_actions(&scene, &starts, steps)?;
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
    for (label, inputs) in bench::configurations() {
        let ms =
            1e3 * bench::replay_s(&scene, &starts, &actions, inputs, None, rounds) / total_steps;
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
        let ms =
            1e3 * bench::replay_s(&scene, &starts, &actions, Inputs::ALL, on, rounds) / total_steps;
        if cars == 0 {
            alone = ms;
        }
        row(&format!("{cars} cars"), ms, alone);
    }
    Ok(ExitCode::SUCCESS)
}
