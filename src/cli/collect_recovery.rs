//! `roadtest collect --recovery`: recovery-route captures over towns, added to a dataset.

use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Result;
use bench_core::eval::Design;
use bench_core::world::scene::Scene;
use training::collect::CollectConfig;
use training::recovery_routes::{self, RecoveryCollectConfig, RecoveryOutcome};

use super::resolve::resolve_map;
use super::{BadInput, Context};

/// Take recovery captures from `protocol`'s grid on `towns` into `out`.
pub fn run(
    ctx: &Context,
    out: &Path,
    towns: &[String],
    collect: &CollectConfig,
    protocol: &str,
    offsets_per_base: usize,
) -> Result<ExitCode> {
    let (p, path, _) = super::resolve::load_protocol(ctx, protocol)?;
    let Design::Recovery(section) = &p.design else {
        return Err(BadInput(format!(
            "{}: --protocol {protocol}: kind {:?}, expected a recovery protocol (its grid is what --recovery starts from)",
            path.display(),
            p.protocol.kind.as_str()
        ))
        .into());
    };
    if offsets_per_base == 0 {
        return Err(BadInput("--offsets-per-base must be at least 1".into()).into());
    }
    let cfg = RecoveryCollectConfig {
        seed: collect.seed,
        capture: collect.capture,
        section: section.clone(),
        initial_speed_mps: p.protocol.initial_speed_mps,
        protocol_bases: p.routes.per_town,
        protocol_length_m: p.routes.length_m,
        offsets_per_base,
        max_bases: collect.max_spawns,
        jobs: collect.jobs,
    };
    let mut scenes = Vec::new();
    let mut captures = 0;
    for t in towns {
        let map = resolve_map(ctx, t)?;
        let scene = Arc::new(Scene::new(map));
        let jobs = recovery_routes::jobs(&scene, &cfg, captures);
        captures += jobs.len();
        scenes.push((scene.map.name.clone(), scene, jobs));
    }
    let uncovered = recovery_routes::uncovered(section, scenes.iter().flat_map(|s| &s.2));
    let bar = super::progress_bar(captures as u64, "recovery captures");
    let mut outcomes: Vec<RecoveryOutcome> = Vec::new();
    for (name, scene, todo) in &scenes {
        bar.set_message(name.clone());
        outcomes.extend(recovery_routes::collect_recovery_town(
            scene,
            name,
            out,
            &cfg,
            todo,
            &|_| bar.inc(1),
        )?);
    }
    bar.finish_and_clear();
    let rows: Vec<_> = outcomes.iter().filter_map(|o| o.row.clone()).collect();
    training::dataset::write_manifest(out, rows.clone(), |r| {
        recovery_routes::is_recovery(&r.recording)
    })?;
    print!("{}", recovery_routes::report_table(&outcomes));
    let grid = recovery_routes::grid(section).len();
    let bases = captures / offsets_per_base.min(grid).max(1);
    println!(
        "{} recovery recordings in {} ({} towns, {bases} base points x {offsets_per_base} offsets of {}'s grid); manifest {}",
        rows.len(),
        out.display(),
        scenes.len(),
        p.protocol.name,
        out.join(training::dataset::MANIFEST_FILE).display()
    );
    warn_uncovered(&uncovered, grid, bases, offsets_per_base);
    Ok(ExitCode::SUCCESS)
}

/// Say which offsets of the grid got no capture, and the `--offsets-per-base` that covers
/// the grid.
fn warn_uncovered(
    uncovered: &[training::capture::RecoveryOffset],
    grid: usize,
    bases: usize,
    offsets_per_base: usize,
) {
    if uncovered.is_empty() {
        return;
    }
    let offsets: Vec<String> = uncovered
        .iter()
        .map(|o| format!("dy {:+} m dpsi {:+} deg", o.dy_m, o.dpsi_deg))
        .collect();
    eprintln!(
        "warning: {} of the grid's {grid} offsets have no capture ({}): {bases} base points x {offsets_per_base} is fewer than the grid; --offsets-per-base {} covers it",
        uncovered.len(),
        offsets.join(", "),
        grid.div_ceil(bases.max(1))
    );
}
