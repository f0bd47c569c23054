//! `roadtest render`: drive the expert from a spawn point and write what a policy sees.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use bench_core::world::traffic::{TrafficConfig, TrafficVehicle};

use anyhow::Result;
use bench_core::episode::env::{Env, EnvConfig, EpisodeStart};
use bench_core::episode::expert::{Expert, ExpertConfig};
use bench_core::episode::pictures;
use bench_core::episode::policy::{Inputs, Policy};
use bench_core::geom::Point2;
use bench_core::world::map::RoutePath;
use bench_core::world::map::SpawnRules;
use bench_core::world::routes::rotated_route;
use bench_core::world::scene::Scene;
use clap::Args;

use super::resolve::resolve_map;
use super::{BadInput, Context};

#[derive(Args)]
#[command(
    after_help = "Examples:\n  roadtest render --town town-a --spawn 3 --steps 120 --out render/\n  roadtest render --town carla-maps/Town02.xodr --spawn 0 --debug-waypoints --out render/\n  roadtest render --town town-a --spawn 3 --steps 200 --traffic 20 --out render-traffic/"
)]
pub struct RenderArgs {
    /// A built-in town name or an OpenDRIVE file.
    #[arg(long, default_value = "town-a")]
    town: String,
    /// Spawn point index (see `roadtest towns show`).
    #[arg(long, default_value_t = 0)]
    spawn: usize,
    /// Expert steps (50 ms each) before the pictures are taken, at most 72,000 (an hour).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(0..=72_000))]
    steps: u32,
    /// Which maneuver rotation the route takes at forks (0: left first, 1: right, 2: straight).
    #[arg(long, default_value_t = 0)]
    route_phase: usize,
    /// Draw the debug waypoints into the camera image (the paper's privileged-RGB condition).
    #[arg(long)]
    debug_waypoints: bool,
    /// Vary the lighting with this seed (default: the standard lighting).
    #[arg(long)]
    lighting_seed: Option<u64>,
    /// Vehicle spec (TOML `[vehicle]` table; default: scenarios/vehicles/sedan.toml).
    #[arg(long)]
    vehicle: Option<PathBuf>,
    /// Other cars on the roads (reactive traffic), placed from the lighting seed; at most 500.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u16).range(0..=500))]
    traffic: u16,
    #[arg(long)]
    out: PathBuf,
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> Result<()> {
    let path = dir.join(name);
    Ok(bench_core::fsutil::write(&path, bytes)?)
}

/// What the policy sees now, and the drive so far over the map, as files in `dir`.
fn write_pictures(dir: &Path, env: &Env, path: &RoutePath, trajectory: Vec<Point2>) -> Result<()> {
    for (name, bytes) in pictures::of(env, path, trajectory)? {
        write(dir, name, &bytes)?;
    }
    Ok(())
}

pub fn run(ctx: &Context, args: RenderArgs) -> Result<ExitCode> {
    let map = resolve_map(ctx, &args.town)?;
    let spawns = map.spawn_points(&SpawnRules::default());
    let Some(spawn) = spawns.get(args.spawn).copied() else {
        return Err(BadInput(format!(
            "--spawn {}: {} has {} spawn points (0..{})",
            args.spawn,
            map.name,
            spawns.len(),
            spawns.len().saturating_sub(1)
        ))
        .into());
    };
    let (route, maneuvers) =
        rotated_route(&map, &spawn, args.route_phase, 800.0).ok_or_else(|| {
            BadInput(format!(
                "--spawn {}: no 800 m route from there (the lane graph dead-ends)",
                args.spawn
            ))
        })?;
    let vehicle = super::load_vehicle(args.vehicle.as_deref())?;
    let scene = Arc::new(Scene::new(map));
    let path = Arc::new(RoutePath::new(&scene.map, &route));
    let config = EnvConfig {
        inputs: Inputs::ALL,
        debug_waypoints: args.debug_waypoints,
        vary_lighting: args.lighting_seed.is_some(),
        vehicle: vehicle.clone(),
        traffic: (args.traffic > 0).then(|| TrafficConfig {
            count: usize::from(args.traffic),
            reactive: true,
            vehicle: TrafficVehicle::default(),
        }),
        full_camera_image: true,
        ..EnvConfig::default()
    };
    let start = EpisodeStart {
        route: path.clone(),
        pose: spawn.pose,
        speed_mps: 0.0,
        seed: args.lighting_seed.unwrap_or(0),
    };
    let mut env = Env::new(scene.clone(), config, &start);
    let mut expert = Expert::new(ExpertConfig::default(), &vehicle);
    let mut trajectory = vec![spawn.pose.position_m];
    for _ in 0..args.steps {
        let action = expert.act(&[env.observation()])?[0];
        env.step(&action);
        trajectory.push(env.state().pose.position_m);
    }
    write_pictures(&args.out, &env, &path, trajectory)?;
    let state = env.state();
    let m = env.monitor();
    println!(
        "{} spawn {} ({}): {} steps, {:.1} m driven, {:.1} m/s, {} collisions, {} vehicle collisions, {} off-road events, {} other cars",
        scene.map.name,
        spawn.index,
        maneuvers
            .iter()
            .map(|m| m.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        m.steps,
        m.distance_m,
        state.speed_mps,
        m.collisions.len(),
        m.vehicle_collisions.len(),
        m.off_road_events,
        env.traffic().map_or(0, |t| t.cars().len())
    );
    println!(
        "wrote rgb.png (96x96), rgb_x4.png, rgb_224.png, lidar_bev.png, waypoints.png/.svg, trajectory.png to {}",
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
