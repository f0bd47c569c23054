//! `roadtest study`: a study file's cells (axis values x training seed), each collected,
//! trained, exported and evaluated by this binary's own subcommands ([`mod@run`]), then
//! joined into a report by `bench_core::study` (the study file, its results and their
//! sinks, and the reuse of a model a finished cell trained).

mod run;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, Subcommand};

use super::{BadInput, Context};
use bench_core::study::{self, Study};

#[derive(Subcommand)]
pub enum StudyCommand {
    /// Run a study's cells (all, or one slice), resuming whatever a killed run left.
    #[command(
        after_help = "Examples:\n  roadtest study run coverage-quick                 # the whole pipeline on 2 cores, under an hour\n  roadtest study run coverage --cell 3/12           # one slice of a cluster run\n  roadtest study run coverage --cell auto/12        # the slice from SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX\n  roadtest study run scenarios/studies/ablations.toml --jobs 2"
    )]
    Run(RunArgs),
    /// Join a study's finished cells: CSVs, plots, power-law fits, report.md.
    #[command(
        after_help = "Examples:\n  roadtest study report coverage-quick\n  roadtest study report coverage-quick --to results/studies/coverage-quick"
    )]
    Report(ReportArgs),
    /// List a study's cells (or one slice's) and where each stands, without running anything.
    #[command(after_help = "Example:\n  roadtest study plan coverage --cell 0/4")]
    Plan(PlanArgs),
}

#[derive(Args)]
pub struct StudyArg {
    /// A study name (scenarios/studies/NAME.toml) or a study file.
    study: String,
    /// The study's folder (default: runs/studies/NAME).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    study: StudyArg,
    /// Run only the i-th of N slices of the cell list (e.g. 0/4); `auto/N` takes i from
    /// JOB_COMPLETION_INDEX (Kubernetes) or SLURM_ARRAY_TASK_ID (Slurm).
    #[arg(long, value_parser = super::resolve::parse_shard)]
    cell: Option<(usize, usize)>,
    /// Worker threads for collection and evaluation (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// ONNX engine for the evaluations (auto, tract, onnxruntime).
    #[arg(long, default_value = "auto", value_parser = super::resolve::engine_name)]
    engine: String,
    /// Stop the first training of this run once its checkpoint of this step is written
    /// (exit 1): an interruption at a known point, for testing resume.
    #[arg(long, hide = true)]
    stop_after_step: Option<usize>,
    /// Train every cell itself, even where a finished cell of this or a sibling study
    /// (runs/studies/*) trained the same config on the same dataset (by default its
    /// model is copied: training is reproducible, so it is the same model).
    #[arg(long)]
    no_reuse: bool,
}

#[derive(Args)]
pub struct ReportArgs {
    #[command(flatten)]
    study: StudyArg,
    /// Where the report goes (default: the study folder's report/).
    #[arg(long)]
    to: Option<PathBuf>,
}

#[derive(Args)]
pub struct PlanArgs {
    #[command(flatten)]
    study: StudyArg,
    /// Only the i-th of N slices.
    #[arg(long, value_parser = super::resolve::parse_shard)]
    cell: Option<(usize, usize)>,
}

fn load(ctx: &Context, arg: &StudyArg) -> Result<(Study, PathBuf)> {
    let given = Path::new(&arg.study);
    let path = if given.exists() || arg.study.ends_with(".toml") {
        given.to_path_buf()
    } else {
        ctx.scenarios()?
            .join("studies")
            .join(format!("{}.toml", arg.study))
    };
    let study = Study::from_file(&path).map_err(BadInput)?;
    let out = arg
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs/studies").join(&study.file.study.name));
    Ok((study, out))
}

pub fn run(ctx: &Context, cmd: StudyCommand) -> Result<ExitCode> {
    match cmd {
        StudyCommand::Plan(args) => {
            let (study, out) = load(ctx, &args.study)?;
            println!(
                "study {}: {} cells ({} evaluations each: {} protocols x {} perturbations) in {}",
                study.file.study.name,
                study.cells.len(),
                study.file.study.protocols.len() * study.perturbs.len(),
                study.file.study.protocols.len(),
                study.perturbs.len(),
                out.display()
            );
            let cells = study.slice(args.cell);
            let width = cells.iter().map(|c| c.name.len()).max().unwrap_or(0);
            let mut done = 0;
            for c in &cells {
                let state = study::progress(&study, &out.join("cells").join(&c.name));
                done += usize::from(state == "done");
                println!("{:>4}  {:<width$}  {state}", c.index, c.name);
            }
            println!("{done} of {} cells done", cells.len());
            Ok(ExitCode::SUCCESS)
        }
        StudyCommand::Run(args) => {
            let (study, out) = load(ctx, &args.study)?;
            let cells = study.slice(args.cell);
            let opts = run::RunOptions {
                out: out.clone(),
                jobs: args.jobs,
                engine: args.engine.clone(),
                stop_after_step: args.stop_after_step,
                reuse: !args.no_reuse,
            };
            std::fs::create_dir_all(&out)
                .map_err(|e| BadInput(format!("{}: cannot create: {e}", out.display())))?;
            bench_core::fsutil::write(
                &out.join("study.toml"),
                &bench_core::fsutil::read(&study.path)?,
            )?;
            let ran = run::run_cells(ctx, &study, &cells, &opts)?;
            println!(
                "{} of {} cells ran now; {} in {}",
                ran,
                cells.len(),
                if args.cell.is_some() {
                    "this slice's cells are done"
                } else {
                    "every cell is done"
                },
                out.display()
            );
            if args.cell.is_some() {
                println!(
                    "join the slices with: roadtest study report {} --out {}",
                    args.study.study,
                    out.display()
                );
                return Ok(ExitCode::SUCCESS);
            }
            print_report(&study, &out, &out.join("report"))
        }
        StudyCommand::Report(args) => {
            let (study, out) = load(ctx, &args.study)?;
            if !out.join("cells").is_dir() {
                return Err(BadInput(format!(
                    "{}: holds no cells of study {} (run it with `roadtest study run {}`, or pass --out where it ran)",
                    out.display(),
                    study.file.study.name,
                    args.study.study
                ))
                .into());
            }
            let to = args.to.clone().unwrap_or_else(|| out.join("report"));
            print_report(&study, &out, &to)
        }
    }
}

fn print_report(study: &Study, out: &Path, dir: &Path) -> Result<ExitCode> {
    let w = study::write_report(study, out, dir)?;
    println!(
        "report of {} of {} cells in {}:",
        w.cells_done,
        study.cells.len(),
        dir.display()
    );
    for f in &w.files {
        println!("  {f}");
    }
    if let Ok(md) = bench_core::fsutil::read_to_string(dir.join("report.md")) {
        println!("\n{md}");
    }
    Ok(ExitCode::SUCCESS)
}
