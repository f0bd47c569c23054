//! `roadtest collect --recovery`: recovery-route captures over towns, added to a dataset.

use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Result, anyhow};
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
        outcomes.extend(
            recovery_routes::collect_recovery_town(scene, name, out, &cfg, todo, &|_| bar.inc(1))
                .map_err(|e| anyhow!(e))?,
        );
    }
    bar.finish_and_clear();
    let rows: Vec<_> = outcomes.iter().filter_map(|o| o.row.clone()).collect();
    training::dataset::write_manifest(out, rows.clone(), |r| {
        recovery_routes::is_recovery(&r.recording)
    })
    .map_err(BadInput)?;
    print_report(&outcomes);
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

/// Kept captures per offset and town, with the expert's median time to recover.
fn print_report(outcomes: &[RecoveryOutcome]) {
    println!(
        "{:<10} {:>7} {:>9} {:>6} {:>6} {:>8} {:>10}",
        "town", "dy_m", "dpsi_deg", "tried", "kept", "windows", "median_s"
    );
    let mut keys: Vec<(String, i64, i64)> = outcomes
        .iter()
        .map(|o| {
            (
                o.town.clone(),
                (o.offset.dy_m * 1000.0).round() as i64,
                (o.offset.dpsi_deg * 1000.0).round() as i64,
            )
        })
        .collect();
    keys.sort();
    keys.dedup();
    let line = |label: &str, dy: String, dpsi: String, os: Vec<&RecoveryOutcome>| {
        let kept: Vec<_> = os.iter().filter_map(|o| o.row.as_ref()).collect();
        let windows: usize = kept.iter().map(|r| r.windows.iter().sum::<usize>()).sum();
        let mut times: Vec<f64> = os.iter().filter_map(|o| o.time_to_recover_s).collect();
        times.sort_by(f64::total_cmp);
        let median = times
            .get(times.len() / 2)
            .map_or("-".to_string(), |t| format!("{t:.2}"));
        println!(
            "{label:<10} {dy:>7} {dpsi:>9} {:>6} {:>6} {windows:>8} {median:>10}",
            os.len(),
            kept.len()
        );
    };
    for (town, dy, dpsi) in &keys {
        let os = outcomes
            .iter()
            .filter(|o| {
                &o.town == town
                    && (o.offset.dy_m * 1000.0).round() as i64 == *dy
                    && (o.offset.dpsi_deg * 1000.0).round() as i64 == *dpsi
            })
            .collect();
        line(
            town,
            format!("{:+}", *dy as f64 / 1000.0),
            format!("{:+}", *dpsi as f64 / 1000.0),
            os,
        );
    }
    line(
        "all",
        String::new(),
        String::new(),
        outcomes.iter().collect(),
    );
}
