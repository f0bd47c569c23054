//! Subcommands and their arguments.

mod bench;
mod builtin;
mod clobber;
mod collect;
mod collect_recovery;
mod compare;
mod evaluate;
mod film;
mod lane;
mod leaderboard;
mod policy;
mod rederive;
mod render;
mod replay;
mod report;
mod resolve;
mod study;
mod towns;
mod train;
mod verify;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "roadtest",
    version,
    about = "Closed-loop benchmark and evaluation suite for learned driving policies",
    after_help = "Examples:\n  roadtest evaluate --protocol recovery --policy expert\n  roadtest evaluate --protocol in-distribution --policy my.onnx --require 'route_completion>=0.9'\n  roadtest compare results/recovery-bundled-v1 results/recovery-bundled\n  roadtest towns list\n  roadtest towns check carla-maps/Town03.xodr\n  roadtest towns show town-a --png town-a.png\n  roadtest bench map\n  roadtest render --town town-a --spawn 3 --out render/\n  roadtest bench sim\n  roadtest collect --out data/demos\n  roadtest train --config training/configs/compact.toml --export policies/bundled\n  roadtest policy check my.onnx\n  roadtest study run coverage-quick"
)]
pub struct Cli {
    /// Folder holding protocols/, towns/ and vehicles/ (default: the built-in ones this
    /// binary carries; `roadtest scenarios export DIR` writes them out to edit).
    #[arg(long, global = true, env = "ROADTEST_SCENARIOS")]
    scenarios: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Built-in towns and any OpenDRIVE map: list, check, draw, regenerate.
    #[command(subcommand)]
    Towns(towns::TownsCommand),
    /// Benchmarks (speed is measured here, never in tests).
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Run a protocol closed-loop and write episodes, summary, recovery curve, provenance.
    Evaluate(evaluate::EvaluateArgs),
    /// Join shard run directories into the files a single run would have written.
    Merge(leaderboard::MergeArgs),
    /// Print a leaderboard CSV ranked per protocol version, with intervals.
    Leaderboard(leaderboard::LeaderboardArgs),
    /// Is policy B better than A? Paired differences of two runs of one protocol.
    Compare(compare::CompareArgs),
    /// The built-in protocols, towns and vehicle this binary carries: export them to edit.
    #[command(subcommand)]
    Scenarios(builtin::ScenariosCommand),
    /// The paper's route generator: verified expert demonstrations as a dataset.
    Collect(collect::CollectArgs),
    /// Drive the expert from a spawn point and write what a policy sees (PNG).
    Render(render::RenderArgs),
    /// Behavioural cloning from a collected dataset; exports a checked ONNX policy.
    Train(train::TrainArgs),
    /// Check an ONNX policy before evaluating it: contract, real inputs, engines, cases.
    #[command(subcommand)]
    Policy(policy::PolicyCommand),
    /// Cut a lane from a suite protocol: the episodes where a pool of policies disagree
    /// most with a baseline (the CI lane, scenarios/protocols/ci.toml).
    Lane(lane::LaneArgs),
    /// Write finished runs' outputs again from their own episodes.csv.
    Rederive(rederive::RederiveArgs),
    /// What an episode's replay record says; --check makes it again and compares, step by
    /// step; --video films it (MP4, WebP, GIF).
    Replay(replay::ReplayArgs),
    /// One self-contained HTML page of a run, or of two runs compared, with videos.
    Report(report::ReportArgs),
    /// Make a finished run again from its run.toml: byte-identical, or the first difference.
    Verify(verify::VerifyArgs),
    /// Scaling studies and ablations: collect, train and evaluate a grid of cells, then
    /// join them with intervals across training seeds.
    #[command(subcommand)]
    Study(study::StudyCommand),
}

/// A failure caused by what the user gave us (exit code 2, as every error but a failed
/// check is: [`is_failed_check`]).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// Whether `err` is a check that ran and failed (exit code 1): a training that diverged
/// or stopped where it was asked to. Every other error, bad input or a file that cannot
/// be read or written, is exit code 2; a failed gate returns its code without an error.
pub fn is_failed_check(err: &anyhow::Error) -> bool {
    use training::train::TrainError;
    err.chain().any(|e| {
        e.downcast_ref::<TrainError>()
            .is_some_and(|t| matches!(t, TrainError::Diverged { .. } | TrainError::Stopped { .. }))
    })
}

/// `err` and its causes in one line, each cause once: an error whose message already
/// quotes its source (`FILE: cannot read: REASON`) does not repeat it.
pub fn error_line(err: &anyhow::Error) -> String {
    let mut text = err.to_string();
    for cause in err.chain().skip(1) {
        let c = cause.to_string();
        if !text.contains(&c) {
            text.push_str(": ");
            text.push_str(&c);
        }
    }
    text
}

/// The source revision this binary was built from, `-dirty` if the working tree had
/// changes outside `results/` (outputs do not make the code dirty), `unknown` if it was
/// built without git; recorded by `build.rs`.
pub fn git_revision() -> String {
    env!("ROADTEST_GIT_REVISION").to_string()
}

/// The vehicle of `--vehicle FILE`, or the built-in sedan.
pub fn load_vehicle(
    path: Option<&std::path::Path>,
) -> anyhow::Result<bench_core::world::sim::VehicleSpec> {
    match path {
        Some(p) => Ok(bench_core::world::sim::VehicleSpec::from_file(p)
            .map_err(|e| BadInput(e.to_string()))?),
        None => Ok(bench_core::world::sim::VehicleSpec::default()),
    }
}

/// `--jobs`, or every core.
pub fn jobs_or_all_cores(jobs: Option<usize>) -> usize {
    jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    })
}

pub struct Context {
    /// `--scenarios`; None: the built-ins, written to the cache only once a command reads
    /// them (so `compare` or `leaderboard` never need a writable cache).
    given: Option<PathBuf>,
}

impl Context {
    /// The folder protocols, towns and vehicles are read from.
    pub fn scenarios(&self) -> anyhow::Result<PathBuf> {
        match &self.given {
            Some(dir) => Ok(dir.clone()),
            None => Ok(builtin::root()?.join("scenarios")),
        }
    }

    /// Whether that folder holds the built-ins (no --scenarios given).
    pub fn builtin(&self) -> bool {
        self.given.is_none()
    }

    pub fn towns_dir(&self) -> anyhow::Result<PathBuf> {
        Ok(self.scenarios()?.join("towns"))
    }
}

pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    let ctx = Context {
        given: cli.scenarios,
    };
    match cli.command {
        Command::Towns(cmd) => towns::run(&ctx, cmd),
        Command::Bench(cmd) => bench::run(&ctx, cmd),
        Command::Render(args) => render::run(&ctx, args),
        Command::Collect(args) => collect::run(&ctx, args),
        Command::Evaluate(args) => evaluate::run(&ctx, args),
        Command::Merge(args) => leaderboard::merge(&ctx, args),
        Command::Leaderboard(args) => leaderboard::leaderboard(args),
        Command::Compare(args) => compare::run(&ctx, args),
        Command::Scenarios(cmd) => builtin::run(cmd),
        Command::Train(args) => {
            crate::keep_freed_pages();
            train::run(args)
        }
        Command::Policy(cmd) => policy::run(&ctx, cmd),
        Command::Lane(args) => lane::run(&ctx, args),
        Command::Rederive(args) => rederive::run(&ctx, args),
        Command::Replay(args) => replay::run(&ctx, args),
        Command::Report(args) => report::run(&ctx, args),
        Command::Verify(args) => verify::run(&ctx, args),
        Command::Study(cmd) => study::run(&ctx, cmd),
    }
}

/// The one progress bar style: `UNIT` counted against the total, with elapsed time, ETA
/// and a message the command keeps current.
pub fn progress_bar(len: u64, unit: &str) -> indicatif::ProgressBar {
    let template =
        format!("{{bar:32}} {{pos}}/{{len}} {unit}  {{elapsed_precise}}  ETA {{eta}}  {{msg}}");
    let style = indicatif::ProgressStyle::with_template(&template).expect("a valid template");
    indicatif::ProgressBar::new(len).with_style(style)
}
