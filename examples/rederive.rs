//! Re-derive finished runs' outputs from their own `episodes.csv` (what `tests/results.rs`
//! checks): `cargo run --release --example rederive -- [--leaderboard FILE] results/RUN...`.
//! The outputs are a pure function of the rows, so a change of output format (a new
//! summary column, another interval) is applied to the reference runs without driving
//! them again. With `--leaderboard FILE`, FILE is written anew with one row per run, in
//! the order the runs were made, each row as `evaluate --leaderboard` appends it.
//! A policy folder (`policy.toml` and `metrics.csv`, no `episodes.csv`) gets its training
//! curve redrawn from `metrics.csv`.

use std::path::{Path, PathBuf};

use bench_core::eval::leaderboard::{self, LeaderboardRow};
use bench_core::eval::{Protocol, RunReport, carla_json, parse_episodes_csv, rundir};

fn main() -> Result<(), String> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let board = match args.iter().position(|a| a == "--leaderboard") {
        Some(i) if i + 1 < args.len() => {
            let file = PathBuf::from(args.remove(i + 1));
            args.remove(i);
            Some(file)
        }
        Some(_) => return Err("--leaderboard needs a file".into()),
        None => None,
    };
    let mut rows = Vec::new();
    for dir in &args {
        let dir = Path::new(dir);
        if !dir.join("episodes.csv").is_file() && dir.join("metrics.csv").is_file() {
            redraw_curve(dir)?;
            continue;
        }
        let (id, _) = rundir::read_run_toml(dir).map_err(|e| e.to_string())?;
        let file = Path::new("scenarios/protocols").join(
            Path::new(&id.protocol_file)
                .file_name()
                .ok_or("no protocol file")?,
        );
        let text =
            std::fs::read_to_string(&file).map_err(|e| format!("{}: {e}", file.display()))?;
        let protocol =
            Protocol::from_toml(&file.display().to_string(), &text).map_err(|e| e.to_string())?;
        let csv = std::fs::read_to_string(dir.join("episodes.csv")).map_err(|e| e.to_string())?;
        let records = parse_episodes_csv(&csv, "episodes.csv").map_err(|e| e.to_string())?;
        rundir::write_outputs(dir, &protocol, &records, &id.policy_name)
            .map_err(|e| e.to_string())?;
        if dir.join("carla.json").is_file() {
            std::fs::write(dir.join("carla.json"), carla_json(&records))
                .map_err(|e| e.to_string())?;
        }
        let run: toml::Table = std::fs::read_to_string(dir.join("run.toml"))
            .map_err(|e| e.to_string())?
            .parse()
            .map_err(|e| format!("{}: {e}", dir.display()))?;
        let field = |key: &str| run["run"][key].as_str().unwrap_or_default().to_string();
        let report = RunReport::new(&protocol, &records);
        rows.push(LeaderboardRow::new(
            &id,
            protocol.protocol.kind.as_str(),
            report.overall(),
            &field("git_revision"),
            &field("created_utc"),
            dir,
        ));
        println!("{}: {} episodes re-derived", dir.display(), records.len());
    }
    if let Some(board) = board {
        rows.sort_by(|a, b| a.created_utc.cmp(&b.created_utc));
        let _ = std::fs::remove_file(&board);
        for row in &rows {
            leaderboard::append(&board, row).map_err(|e| e.to_string())?;
        }
        println!("{}: {} rows", board.display(), rows.len());
    }
    Ok(())
}

/// `curve.svg` and `curve.png` of a policy folder, from its `metrics.csv`, titled as
/// `train --export` titles them.
fn redraw_curve(dir: &Path) -> Result<(), String> {
    let read = |f: &str| {
        std::fs::read_to_string(dir.join(f)).map_err(|e| format!("{}: {e}", dir.join(f).display()))
    };
    let manifest: toml::Table = read("policy.toml")?
        .parse()
        .map_err(|e| format!("{}: {e}", dir.display()))?;
    let name = manifest["policy"]["name"]
        .as_str()
        .ok_or("policy.toml: no [policy] name")?;
    let rows = training::train::parse_history_csv(&read("metrics.csv")?, "metrics.csv")?;
    let title = training::curve::title(name);
    let svg = training::curve::svg(&title, &rows).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("curve.svg"), svg).map_err(|e| e.to_string())?;
    let png = training::curve::png(&title, &rows).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("curve.png"), png).map_err(|e| e.to_string())?;
    println!(
        "{}: curve redrawn from {} evaluations",
        dir.display(),
        rows.len()
    );
    Ok(())
}
