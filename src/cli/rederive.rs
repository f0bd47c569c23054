//! `roadtest rederive RUN...`: write finished runs' outputs again from their own
//! `episodes.csv` (what `tests/results.rs` checks). The outputs are a pure function of
//! the rows, so a change of output format (a new summary column, another interval) is
//! applied to committed runs without driving them again. With `--leaderboard FILE`, FILE
//! is written anew with one row per run, in the order the runs were made, each row as
//! `evaluate --leaderboard` appends it. A policy folder (`policy.toml` and `metrics.csv`,
//! no `episodes.csv`) gets its training curve redrawn from `metrics.csv`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, Result};
use bench_core::eval::outputs::leaderboard::{self, LeaderboardRow};
use bench_core::eval::{Protocol, RunReport, carla_json, run::rundir};
use clap::Args;

use super::{BadInput, Context};

#[derive(Args)]
#[command(
    after_help = "Examples:\n  roadtest rederive results/recovery-bundled\n  roadtest rederive --leaderboard results/leaderboard.csv results/*/\n  roadtest rederive policies/bundled   (a policy folder: its training curve)"
)]
pub struct RederiveArgs {
    /// Write this leaderboard anew: a row per run, in the order the runs were made.
    #[arg(long, value_name = "FILE")]
    leaderboard: Option<PathBuf>,
    /// Run directories (or policy folders).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
}

pub fn run(ctx: &Context, args: RederiveArgs) -> Result<ExitCode> {
    let mut rows = Vec::new();
    for dir in &args.dirs {
        if !dir.join("episodes.csv").is_file() && dir.join("metrics.csv").is_file() {
            redraw_curve(dir)?;
            continue;
        }
        rows.push(rederive(ctx, dir)?);
    }
    if let Some(board) = &args.leaderboard {
        rows.sort_by(|a, b| a.created_utc.cmp(&b.created_utc));
        let _ = std::fs::remove_file(board);
        for row in &rows {
            leaderboard::append(board, row)?;
        }
        println!("{}: {} rows", board.display(), rows.len());
    }
    Ok(ExitCode::SUCCESS)
}

/// Re-derive one run's outputs; its leaderboard row.
fn rederive(ctx: &Context, dir: &Path) -> Result<LeaderboardRow> {
    let (id, records) = rundir::read_finished(dir)?;
    // The protocol as the run names it: a built-in's file name under protocols/.
    let name = Path::new(&id.protocol_file).file_name().ok_or_else(|| {
        BadInput(format!(
            "{}: run.toml names no protocol file",
            dir.display()
        ))
    })?;
    let file = ctx.scenarios()?.join("protocols").join(name);
    let text = bench_core::fsutil::read_to_string(&file)
        .map_err(|e| BadInput(format!("{}: cannot read the protocol: {e}", file.display())))?;
    let protocol = Protocol::from_toml(&file.display().to_string(), &text)
        .map_err(|e| BadInput(e.to_string()))?;
    rundir::write_outputs(dir, &protocol, &records, &id.policy_name)?;
    if dir.join("carla.json").is_file() {
        bench_core::fsutil::write(
            &dir.join("carla.json"),
            carla_json(&protocol, &records).as_bytes(),
        )?;
    }
    let run: toml::Table = bench_core::fsutil::read_to_string(dir.join("run.toml"))?
        .parse()
        .map_err(|e| BadInput(format!("{}: run.toml: {e}", dir.display())))?;
    // A run.toml without [run] (or one of these keys) gives an empty field, not a panic.
    let field = |key: &str| {
        (run.get("run").and_then(|r| r.get(key)))
            .and_then(|v| v.as_str())
            .unwrap_or_default()
            .to_string()
    };
    let report = RunReport::new(&protocol, &records);
    println!("{}: {} episodes re-derived", dir.display(), records.len());
    Ok(LeaderboardRow::new(
        &id,
        protocol.protocol.kind.as_str(),
        report.overall(),
        &field("git_revision"),
        &field("created_utc"),
        dir,
    ))
}

/// `curve.svg` and `curve.png` of a policy folder, from its `metrics.csv`, titled as
/// `train --export` titles them.
fn redraw_curve(dir: &Path) -> Result<()> {
    let read = |f: &str| {
        let path = dir.join(f);
        bench_core::fsutil::read_to_string(&path)
            .with_context(|| format!("{}: cannot read", path.display()))
    };
    let manifest: toml::Table = read("policy.toml")?
        .parse()
        .map_err(|e| BadInput(format!("{}: policy.toml: {e}", dir.display())))?;
    let name = (manifest.get("policy").and_then(|p| p.get("name")))
        .and_then(|v| v.as_str())
        .ok_or_else(|| BadInput(format!("{}: policy.toml: no [policy] name", dir.display())))?;
    let rows = training::history::parse_history_csv(&read("metrics.csv")?, "metrics.csv")?;
    let title = training::curve::title(name);
    let svg = training::curve::svg(&title, &rows)?;
    bench_core::fsutil::write(&dir.join("curve.svg"), svg.as_bytes())?;
    let png = training::curve::png(&title, &rows)?;
    bench_core::fsutil::write(&dir.join("curve.png"), &png)?;
    println!(
        "{}: curve redrawn from {} evaluations",
        dir.display(),
        rows.len()
    );
    Ok(())
}
