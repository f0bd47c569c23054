//! `roadtest policy`: `check` (will this model work, and do roadtest's engines compute
//! what its own framework computes?) and `split` (a roadtest-exported policy as a frame
//! encoder and a temporal head).

mod check;
mod split;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, Subcommand};

use super::Context;

#[derive(Subcommand)]
pub enum PolicyCommand {
    /// Check a model against the contract, on real observations, on every engine.
    #[command(
        after_help = "Examples:\n  roadtest policy check policies/examples/tiny.onnx\n  roadtest policy check my.onnx --save-inputs cases/\n  roadtest policy check policies/examples/tiny.onnx \\\n      --case rgb=policies/examples/tiny_cases/rgb.npy --case lidar=policies/examples/tiny_cases/lidar.npy \\\n      --case telemetry=policies/examples/tiny_cases/telemetry.npy --case waypoints=policies/examples/tiny_cases/waypoints.npy \\\n      --expect action=policies/examples/tiny_cases/action.npy\n\nExit codes: 0 everything fits; 1 a reference case or the engine agreement fails; 2 the model cannot be used."
    )]
    Check(CheckArgs),
    /// Write a roadtest-exported policy also as a frame encoder and a temporal head.
    #[command(
        after_help = "Examples:\n  roadtest policy split runs/train/compact/policy.toml\n  roadtest evaluate --protocol recovery --policy runs/train/compact/policy.toml\n\nThe split form computes the same actions (checked on a drive, --atol) while encoding one\nnew frame per step instead of K. Exit codes: 0 written and equal; 1 the forms differ; 2 the policy cannot be split."
    )]
    Split(split::SplitArgs),
}

#[derive(Args)]
pub struct CheckArgs {
    /// An .onnx file, a policy.toml manifest, or bundled / bundled-v1.
    pub(super) model: String,
    /// A reference input, NAME=FILE.npy: the model's input name (or the contract input
    /// it carries) and a float32 array [B, K, ...]; one per model input.
    #[arg(long = "case", value_name = "NAME=FILE.npy")]
    pub(super) cases: Vec<String>,
    /// The expected action of the cases, action=FILE.npy, float32 [B, 3].
    #[arg(long, value_name = "action=FILE.npy")]
    pub(super) expect: Option<String>,
    /// Largest |difference| allowed, between engines and against the expected action.
    #[arg(long, default_value_t = 1e-4, value_parser = atol)]
    pub(super) atol: f64,
    /// The built-in town (or OpenDRIVE file) the real observations come from.
    #[arg(long, default_value = "town-a")]
    pub(super) town: String,
    /// Real observations to run (the expert drives; one is kept every 10 steps), 1..=1000.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u16).range(1..=1000))]
    pub(super) observations: u16,
    /// Timed calls per engine, at batch 1, 1..=100000.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub(super) calls: u32,
    /// Write the real observations as NAME.npy per model input (a batch of them), the
    /// inputs for making reference cases in the model's own framework.
    #[arg(long, value_name = "DIR")]
    pub(super) save_inputs: Option<PathBuf>,
}

/// `--atol`: a finite tolerance, at least 0.
fn atol(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && *v >= 0.0)
        .ok_or_else(|| format!("{s:?} is not a number >= 0"))
}

pub fn run(ctx: &Context, cmd: PolicyCommand) -> Result<ExitCode> {
    match cmd {
        PolicyCommand::Check(args) => check::check(ctx, &args),
        PolicyCommand::Split(args) => split::split(ctx, &args),
    }
}
