//! `roadtest merge` (shards into one run) and `roadtest leaderboard` (runs ranked per
//! protocol); both are bench-core's run directory and leaderboard behind arguments.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, Result, bail};
use bench_core::eval::run::replay;
use bench_core::eval::{outputs::leaderboard, run::rundir};
use clap::Args;

use super::resolve::load_protocol;
use super::{BadInput, Context};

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
    /// Replace a run already in --out.
    #[arg(long)]
    force: bool,
}

pub fn merge(ctx: &Context, args: MergeArgs) -> Result<ExitCode> {
    if rundir::holds_run(&args.out) && !args.force {
        bail!(BadInput(format!(
            "{}: holds a run already; pass --force to replace it, or choose another --out",
            args.out.display()
        )));
    }
    // Even with --force: the merge would replace the shard it reads.
    if let Some(shard) = (args.dirs.iter()).find(|d| bench_core::fsutil::same_file(d, &args.out)) {
        bail!(BadInput(format!(
            "--out {}: that is the shard {}; the merged run goes to a folder of its own",
            args.out.display(),
            shard.display()
        )));
    }
    let (first, records) = rundir::join_shards(&args.dirs)?;
    let file = super::builtin::resolve(&first.protocol_file)?;
    let (protocol, _, sha) = load_protocol(ctx, &file.display().to_string())?;
    if sha != first.protocol_sha256 {
        bail!(BadInput(format!(
            "{}: the protocol file changed since the shards ran",
            first.protocol_file
        )));
    }
    rundir::create(&args.out)?;
    let _lock = rundir::lock(&args.out)?;
    // Replaced whole: no episode of an earlier run may survive in the directory.
    let _ = std::fs::remove_dir_all(args.out.join(rundir::EPISODES_DIR));
    rundir::create(&args.out)?;
    for r in &records {
        rundir::write_episode(&args.out, r)?;
    }
    let kept = copy_replays(&args.dirs, &args.out)?;
    // The shards' policy argument where they agree: the merged run can then be made
    // again (verify, replay --check, videos) as one run.
    let specs: Vec<Option<String>> = args.dirs.iter().map(|d| policy_spec(d)).collect();
    let spec = match &specs[..] {
        [Some(first), rest @ ..] if rest.iter().all(|s| s.as_ref() == Some(first)) => first.clone(),
        _ => format!("merged from {} shards", args.dirs.len()),
    };
    let mut towns: Vec<String> = records.iter().map(|r| r.town.clone()).collect();
    towns.dedup();
    rundir::write_run_toml(
        &args.out,
        &rundir::Provenance {
            id: &first,
            shard: (0, 1),
            episodes_in_shard: records.len(),
            jobs: 0,
            seeds: &protocol.protocol.seeds,
            towns: &towns,
            policy_spec: &spec,
            git_revision: &super::git_revision(),
            note: rundir::route_note(&protocol, first.knows_route),
        },
    )?;
    let report = rundir::write_outputs(&args.out, &protocol, &records, &first.policy_name)?;
    print!("{}", report.table());
    println!(
        "merged {} episodes ({kept} replays) from {} shards into {}",
        records.len(),
        args.dirs.len(),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The `[policy] spec` a run's `run.toml` records, if it can be read.
fn policy_spec(dir: &Path) -> Option<String> {
    let table: toml::Table = bench_core::fsutil::read_to_string(dir.join(rundir::RUN_FILE))
        .ok()?
        .parse()
        .ok()?;
    Some(table.get("policy")?.get("spec")?.as_str()?.to_string())
}

/// Every replay record the shards kept, copied into `out` (whose old ones go first: the
/// directory is replaced whole); how many.
fn copy_replays(dirs: &[PathBuf], out: &Path) -> Result<usize> {
    let _ = std::fs::remove_dir_all(out.join(replay::REPLAYS_DIR));
    let mut kept = 0;
    for dir in dirs {
        let Ok(entries) = std::fs::read_dir(dir.join(replay::REPLAYS_DIR)) else {
            continue;
        };
        for e in entries {
            let from = e?.path();
            if from.extension().is_some_and(|x| x == "replay") {
                let bytes = bench_core::fsutil::read(&from)
                    .with_context(|| format!("{}: cannot read", from.display()))?;
                let name = from.file_name().expect("a file in the folder");
                bench_core::fsutil::write(&out.join(replay::REPLAYS_DIR).join(name), &bytes)?;
                kept += 1;
            }
        }
    }
    Ok(kept)
}

#[derive(Args)]
#[command(
    after_help = "Examples:\n  roadtest leaderboard\n  roadtest leaderboard --file runs/board.csv --format md > LEADERBOARD.md"
)]
pub struct LeaderboardArgs {
    /// The leaderboard CSV.
    #[arg(long, default_value = "results/leaderboard.csv")]
    file: PathBuf,
    /// text (a terminal) or md (Markdown tables).
    #[arg(long, value_enum, default_value = "text")]
    format: super::compare::FormatArg,
}

pub fn leaderboard(args: LeaderboardArgs) -> Result<ExitCode> {
    let rows = leaderboard::read(&args.file)?;
    print!("{}", leaderboard::ranked(&rows, args.format.into()));
    Ok(ExitCode::SUCCESS)
}
