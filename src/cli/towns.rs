//! `roadtest towns ...`

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use bench_core::viz::{self, Overlay};
use bench_core::world::map::{Maneuver, RoadMap, SpawnRules};
use bench_core::world::report::MapReport;
use bench_core::world::towns;
use clap::Subcommand;

use super::resolve::{builtins, resolve_map, resolve_map_with};
use super::{BadInput, Context};

#[derive(Subcommand)]
pub enum TownsCommand {
    /// The built-in towns: role, size, driving km, spawn points, junctions.
    List,
    /// Load maps and report what a simulator needs to know; exits 2 on a map that
    /// cannot be used.
    #[command(
        after_help = "Examples:\n  roadtest towns check carla-maps/*.xodr\n  roadtest towns check town-a town-c"
    )]
    Check {
        /// OpenDRIVE files or built-in town names.
        #[arg(required = true)]
        maps: Vec<String>,
        /// Load without the repair pre-pass, to see what it changes.
        #[arg(long)]
        no_repair: bool,
    },
    /// Draw a town top-down: lanes by type, markings, junctions, numbered spawn points,
    /// optionally a route.
    #[command(
        after_help = "Examples:\n  roadtest towns show town-a --png town-a.png\n  roadtest towns show town-c --png r.png --route-from 12 --turns left,right --route-length-m 400"
    )]
    Show {
        /// A built-in town name or an OpenDRIVE file.
        map: String,
        /// Where to write the picture.
        #[arg(long)]
        png: PathBuf,
        /// Draw the route that starts at this spawn point.
        #[arg(long)]
        route_from: Option<usize>,
        /// Maneuvers at the route's first junctions, e.g. left,straight.
        #[arg(long, value_delimiter = ',')]
        turns: Vec<Maneuver>,
        /// Route length, metres, in (0, 100000].
        #[arg(long, default_value_t = 400.0, value_parser = route_length)]
        route_length_m: f64,
        /// Longer side of the picture in pixels, 16..=16384.
        #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(16..=16_384))]
        max_px: u32,
    },
    /// Regenerate the built-in towns' OpenDRIVE from their specs.
    Generate {
        /// Only compare: exit 1 if a committed .xodr differs from its regeneration.
        #[arg(long)]
        check: bool,
    },
}

/// `--route-length-m`: a route a map can be drawn with.
fn route_length(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|m| m.is_finite() && *m > 0.0 && *m <= 100_000.0)
        .ok_or_else(|| format!("{s:?} is not a length in (0, 100000] m"))
}

pub fn run(ctx: &Context, cmd: TownsCommand) -> Result<ExitCode> {
    match cmd {
        TownsCommand::List => list(ctx),
        TownsCommand::Check { maps, no_repair } => check(ctx, &maps, !no_repair),
        TownsCommand::Show {
            map,
            png,
            route_from,
            turns,
            route_length_m,
            max_px,
        } => show(ctx, &map, &png, route_from, &turns, route_length_m, max_px),
        TownsCommand::Generate { check } => generate(ctx, check),
    }
}

fn list(ctx: &Context) -> Result<ExitCode> {
    println!(
        "{:<8} {:<7} {:>5} {:>11} {:>10} {:>6} {:>9}  description",
        "town", "role", "nodes", "extent_m", "driving_km", "spawns", "junctions"
    );
    for town in builtins(ctx)? {
        let map = RoadMap::from_file(&town.xodr_path)?;
        let (lo, hi) = map.bounds();
        let g = &town.spec.grid;
        println!(
            "{:<8} {:<7} {:>5} {:>11} {:>10.2} {:>6} {:>9}  {}",
            town.name(),
            town.spec.town.role.to_string(),
            format!("{}x{}", g.block_x_m.len() + 1, g.block_y_m.len() + 1),
            format!("{:.0}x{:.0}", hi.x - lo.x, hi.y - lo.y),
            map.driving_length_m() / 1000.0,
            map.spawn_points(&SpawnRules::default()).len(),
            map.junction_count(),
            town.spec.town.description
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn check(ctx: &Context, maps: &[String], repair: bool) -> Result<ExitCode> {
    let mut failed = 0;
    for name in maps {
        let map = match resolve_map_with(ctx, name, repair) {
            Ok(map) => map,
            Err(err) => {
                eprintln!("error: {err:#}");
                failed += 1;
                continue;
            }
        };
        let report = MapReport::of(&map);
        print!("{report}");
        let problems = report.problems();
        for p in &problems {
            eprintln!("error: {}: {p}", report.source);
        }
        if !problems.is_empty() {
            failed += 1;
        }
    }
    Ok(if failed > 0 {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}

fn show(
    ctx: &Context,
    name: &str,
    png: &Path,
    route_from: Option<usize>,
    turns: &[Maneuver],
    route_length_m: f64,
    max_px: u32,
) -> Result<ExitCode> {
    let map = resolve_map(ctx, name)?;
    let spawns = map.spawn_points(&SpawnRules::default());
    let mut overlay = Overlay {
        title: format!("{}: {} spawn points", map.name, spawns.len()),
        spawn_points: &spawns,
        ..Overlay::default()
    };
    if let Some(k) = route_from {
        let sp = spawns.get(k).ok_or_else(|| {
            BadInput(format!(
                "--route-from {k}: {} has spawn points 0..{}",
                map.name,
                spawns.len().saturating_sub(1)
            ))
        })?;
        let route = map
            .plan_route(sp.at, turns, route_length_m)
            .map_err(|e| BadInput(format!("route from spawn {k}: {e}")))?;
        overlay.route = viz::lane_points_to_world(&map, &route.sample(&map, 2.0));
        overlay.title = format!(
            "{}: {} spawn points; a {route_length_m:.0} m route from spawn {k}",
            map.name,
            spawns.len(),
        );
    }
    let bytes = viz::draw_map(&map, &overlay, max_px)?;
    bench_core::fsutil::write(png, &bytes)?;
    println!("wrote {} ({} spawn points)", png.display(), spawns.len());
    Ok(ExitCode::SUCCESS)
}

fn generate(ctx: &Context, check_only: bool) -> Result<ExitCode> {
    if ctx.builtin() && !check_only {
        return Err(BadInput(
            "towns generate writes the towns' .xodr files: pass --scenarios DIR (scenarios/ of a checkout, or a folder from `roadtest scenarios export`)".into(),
        )
        .into());
    }
    let mut differs = 0;
    for town in builtins(ctx)? {
        let generated = towns::generate(&town.spec, &town.spec_path.display().to_string())?;
        // Refuse to write a town the map layer would not accept.
        let map = RoadMap::from_xml(
            town.name(),
            &town.xodr_path.display().to_string(),
            &generated.xodr,
        )?;
        if !map.warnings.is_empty() {
            return Err(BadInput(format!(
                "{}: the generated map has {} importer warnings (first: {})",
                town.spec_path.display(),
                map.warnings.len(),
                map.warnings[0].message
            ))
            .into());
        }
        let current = bench_core::fsutil::read_to_string(&town.xodr_path).unwrap_or_default();
        let same = current == generated.xodr;
        if check_only {
            println!(
                "{:<8} {}",
                town.name(),
                if same { "identical" } else { "DIFFERS" }
            );
            differs += usize::from(!same);
        } else {
            bench_core::fsutil::write(&town.xodr_path, generated.xodr.as_bytes())?;
            println!(
                "{:<8} {} ({} bytes{})",
                town.name(),
                town.xodr_path.display(),
                generated.xodr.len(),
                if same { ", unchanged" } else { "" }
            );
        }
    }
    Ok(if differs > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
