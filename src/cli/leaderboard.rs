//! `roadtest merge` (shards into one run) and `roadtest leaderboard` (runs ranked per
//! protocol), and the leaderboard rows `evaluate --leaderboard` appends.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, Result, bail};
use bench_core::eval::{Aggregate, EpisodeRecord};
use clap::Args;

use super::evaluate::{load_protocol, print_summary};
use super::rundir::{self, Provenance, RunIdentity};
use super::{BadInput, Context};

pub const LEADERBOARD_COLUMNS: &str = "protocol,policy,policy_sha256,engine,episodes,km,route_completion,driving_score,collisions_per_km,off_road_events_per_km,interventions_per_km,recovery_rate,policy_failures,git_revision,created_utc,run_dir";

pub fn append_leaderboard(
    path: &Path,
    id: &RunIdentity,
    a: &Aggregate,
    run_dir: &Path,
) -> Result<()> {
    let mut text = std::fs::read_to_string(path).unwrap_or_default();
    if text.is_empty() {
        text = format!("{LEADERBOARD_COLUMNS}\n");
    } else if !text.starts_with(LEADERBOARD_COLUMNS) {
        bail!(BadInput(format!(
            "{}: not a roadtest leaderboard (header differs)",
            path.display()
        )));
    }
    let f = |v: f64| {
        if v.is_finite() {
            format!("{v:.6}")
        } else {
            String::new()
        }
    };
    text.push_str(&format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
        id.protocol_name,
        id.policy_name,
        id.policy_sha256,
        id.engine,
        a.episodes,
        f(a.km),
        f(a.route_completion.value),
        f(a.driving_score.value),
        f(a.collisions_per_km.value),
        f(a.off_road_per_km.value),
        f(a.interventions_per_km.value),
        f(a.recovery.value),
        a.policy_failures,
        rundir::git_revision(),
        rundir::utc_now(),
        run_dir.display().to_string().replace(',', ";"),
    ));
    bench_core::fsutil::write_atomic(path, text.as_bytes())
        .with_context(|| format!("{}: cannot write", path.display()))
}

#[derive(Args)]
#[command(
    after_help = "Example:\n  roadtest merge --out runs/recovery runs/recovery-0 runs/recovery-1"
)]
pub struct MergeArgs {
    /// Where the merged run goes.
    #[arg(long)]
    out: PathBuf,
    /// Shard run directories (from evaluate --shard i/N).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
}

pub fn merge(ctx: &Context, args: MergeArgs) -> Result<ExitCode> {
    let (first, _) = rundir::read_run_toml(&args.dirs[0])?;
    let mut records = Vec::new();
    for dir in &args.dirs {
        let (id, shard) = rundir::read_run_toml(dir)?;
        if id.protocol_sha256 != first.protocol_sha256 || id.policy_sha256 != first.policy_sha256 {
            bail!(BadInput(format!(
                "{}: shard {shard} is of another protocol or policy than {}",
                dir.display(),
                args.dirs[0].display()
            )));
        }
        records.extend(rundir::read_episodes(dir)?);
    }
    records.sort_by_key(|r: &EpisodeRecord| r.index);
    let before = records.len();
    records.dedup_by_key(|r| r.index);
    if records.len() != before {
        bail!(BadInput(format!(
            "{} episodes appear in more than one shard",
            before - records.len()
        )));
    }
    if records.len() != first.episodes_total {
        bail!(BadInput(format!(
            "the shards hold {} of the protocol's {} episodes",
            records.len(),
            first.episodes_total
        )));
    }
    let (protocol, _, sha) = load_protocol(ctx, &first.protocol_file)?;
    if sha != first.protocol_sha256 {
        bail!(BadInput(format!(
            "{}: the protocol file changed since the shards ran",
            first.protocol_file
        )));
    }
    std::fs::create_dir_all(args.out.join(rundir::EPISODES_DIR))?;
    for r in &records {
        rundir::write_episode(&args.out, r)?;
    }
    let towns: Vec<String> = {
        let mut t: Vec<String> = records.iter().map(|r| r.town.clone()).collect();
        t.dedup();
        t
    };
    rundir::write_run_toml(
        &args.out,
        &Provenance {
            id: &first,
            shard: (0, 1),
            episodes_in_shard: records.len(),
            jobs: 0,
            seeds: &protocol.protocol.seeds,
            towns: &towns,
            policy_spec: &format!("merged from {} shards", args.dirs.len()),
        },
    )?;
    let overall = rundir::write_outputs(&args.out, &protocol, &records)?;
    print_summary(&protocol, &records, &overall);
    println!(
        "merged {} episodes from {} shards into {}",
        records.len(),
        args.dirs.len(),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

#[derive(Args)]
pub struct LeaderboardArgs {
    /// The leaderboard CSV.
    #[arg(long, default_value = "results/leaderboard.csv")]
    file: PathBuf,
}

pub fn leaderboard(args: LeaderboardArgs) -> Result<ExitCode> {
    let text = std::fs::read_to_string(&args.file)
        .map_err(|e| BadInput(format!("{}: cannot read: {e}", args.file.display())))?;
    let mut lines = text.lines();
    if lines.next() != Some(LEADERBOARD_COLUMNS) {
        bail!(BadInput(format!(
            "{}: not a roadtest leaderboard (header differs)",
            args.file.display()
        )));
    }
    let rows: Vec<Vec<&str>> = lines
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').collect())
        .collect();
    let col = |name: &str| {
        LEADERBOARD_COLUMNS
            .split(',')
            .position(|c| c == name)
            .expect("column")
    };
    let mut protocols: Vec<&str> = rows.iter().map(|r| r[0]).collect();
    protocols.sort();
    protocols.dedup();
    for p in protocols {
        let recovery = rows
            .iter()
            .any(|r| r[0] == p && !r[col("recovery_rate")].is_empty());
        let key = if recovery {
            col("recovery_rate")
        } else {
            col("driving_score")
        };
        let mut ranked: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == p).collect();
        let val = |r: &Vec<&str>| r[key].parse::<f64>().unwrap_or(f64::NEG_INFINITY);
        ranked.sort_by(|a, b| val(b).total_cmp(&val(a)));
        println!(
            "{p} (ranked by {})",
            if recovery {
                "recovery rate"
            } else {
                "driving score"
            }
        );
        println!(
            "  {:<4} {:<20} {:<12} {:>6} {:>8} {:>8} {:>8} {:>10}  created",
            "rank", "policy", "engine", "eps", "score", "compl.", "coll/km", "offrd/km"
        );
        for (k, r) in ranked.iter().enumerate() {
            println!(
                "  {:<4} {:<20} {:<12} {:>6} {:>8} {:>8} {:>8} {:>10}  {}",
                k + 1,
                r[col("policy")],
                r[col("engine")],
                r[col("episodes")],
                short(r[key]),
                short(r[col("route_completion")]),
                short(r[col("collisions_per_km")]),
                short(r[col("off_road_events_per_km")]),
                r[col("created_utc")]
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn short(v: &str) -> String {
    v.parse::<f64>()
        .map(|x| format!("{x:.3}"))
        .unwrap_or_else(|_| "-".into())
}
