//! `roadtest bench ...`: speed measured on this machine, reported as ratios against a
//! baseline measured in the same run (the machine is shared and noisy).

pub(super) mod eval;
mod protocol;
mod sim;
mod train;
mod video;

use std::process::ExitCode;

use anyhow::Result;
use bench_core::bench;
use clap::Subcommand;

use super::resolve::resolve_map;
use crate::cli::Context;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Per-step map queries against xodr's own nearest_lane (the baseline).
    #[command(after_help = "Example:\n  roadtest bench map --map carla-maps/Town03.xodr")]
    Map {
        /// A built-in town name or an OpenDRIVE file.
        #[arg(long, default_value = "town-a")]
        map: String,
        /// Rounds per query (the median round is reported).
        #[arg(long, default_value_t = 7)]
        rounds: usize,
    },
    /// The full closed loop against the policy's pure inference on the same inputs.
    #[command(
        after_help = "Examples:\n  roadtest bench eval\n  roadtest bench eval --policy policies/bundled/policy.toml --engine onnxruntime"
    )]
    Eval {
        /// `expert`, an .onnx file or a policy.toml manifest.
        #[arg(long, default_value = "policies/examples/tiny.onnx")]
        policy: String,
        #[arg(long, default_value = "auto")]
        engine: policies::onnx::EngineChoice,
        /// A built-in town name or an OpenDRIVE file.
        #[arg(long, default_value = "town-a")]
        map: String,
        #[arg(long, default_value_t = 200)]
        steps: usize,
    },
    /// Environment steps/s on one core: physics, each sensor, the full rig, the expert.
    #[command(
        after_help = "Examples:\n  roadtest bench sim\n  roadtest bench sim --map carla-maps/Town01.xodr --steps 400"
    )]
    Sim {
        /// A built-in town name or an OpenDRIVE file.
        #[arg(long, default_value = "town-a")]
        map: String,
        /// Steps per route (four routes).
        #[arg(long, default_value_t = 300)]
        steps: usize,
        /// Rounds per configuration (the median is reported).
        #[arg(long, default_value_t = 3)]
        rounds: usize,
    },
    /// The main job as users run it (evaluate in a child process) per --jobs: wall time,
    /// steps/s and peak memory, against the first --jobs value.
    #[command(
        after_help = "Examples:\n  roadtest bench protocol\n  roadtest bench protocol --jobs 1,2 --shard 0/4\n  roadtest bench protocol --jobs 2 --with-single-graph\n  roadtest bench protocol --jobs 2 --with-exact --shard 0/4\n  roadtest bench protocol --protocol in-distribution --policy bundled --engine onnxruntime"
    )]
    Protocol {
        #[arg(long, default_value = "recovery")]
        protocol: String,
        /// `expert`, `bundled`, an .onnx file or a policy.toml manifest.
        #[arg(long, default_value = "bundled")]
        policy: String,
        #[arg(long, default_value = "tract")]
        engine: String,
        /// Worker counts to measure, the first being the baseline.
        #[arg(long, value_delimiter = ',', default_value = "1,2")]
        jobs: Vec<usize>,
        /// Run one shard only (a quicker look), as evaluate's --shard i/N.
        #[arg(long)]
        shard: Option<String>,
        /// Measure the policy's single graph first (evaluate --single-graph), the baseline
        /// for its split form.
        #[arg(long)]
        with_single_graph: bool,
        /// Also measure the policy on tract's exact kernels (evaluate --kernels exact),
        /// against the native ones.
        #[arg(long)]
        with_exact: bool,
    },
    /// What filming an episode costs (replay --video): drawing and encoding against
    /// driving unfilmed, in seconds per minute of driving.
    #[command(
        after_help = "Examples:\n  roadtest bench video\n  taskset -c 0 roadtest bench video --steps 2400"
    )]
    Video {
        /// A built-in town name or an OpenDRIVE file.
        #[arg(long, default_value = "town-a")]
        map: String,
        /// Steps to drive (1200: a minute).
        #[arg(long, default_value_t = 1200)]
        steps: usize,
    },
    /// Training windows/s of the committed configurations (synthetic data, no dataset needed).
    #[command(
        after_help = "Examples:\n  roadtest bench train\n  roadtest bench train --config training/configs/paper.toml --batch 64 --steps 5\n  roadtest bench train --config training/configs/compact.toml --batch 409 --dataset data/demos"
    )]
    Train {
        /// Training configurations to measure (default: paper and compact).
        #[arg(long = "config")]
        configs: Vec<String>,
        #[arg(long, default_value_t = 128)]
        batch: usize,
        #[arg(long, default_value_t = 5)]
        steps: usize,
        /// Consecutive windows per run (default: each config's train.run).
        #[arg(long)]
        run: Option<usize>,
        /// Also measure the real path on this collection: loading it, building batches
        /// from its recordings, the step.
        #[arg(long)]
        dataset: Option<std::path::PathBuf>,
    },
}

pub fn run(ctx: &Context, cmd: BenchCommand) -> Result<ExitCode> {
    match cmd {
        BenchCommand::Map { map, rounds } => bench_map(ctx, &map, rounds),
        BenchCommand::Eval {
            policy,
            engine,
            map,
            steps,
        } => eval::bench_eval(ctx, &policy, engine, &map, steps),
        BenchCommand::Protocol {
            protocol,
            policy,
            engine,
            jobs,
            shard,
            with_single_graph,
            with_exact,
        } => protocol::bench_protocol(
            &protocol,
            &policy,
            &engine,
            &jobs,
            shard.as_deref(),
            protocol::Forms {
                single_graph: with_single_graph,
                exact: with_exact,
            },
        ),
        BenchCommand::Sim { map, steps, rounds } => sim::bench_sim(ctx, &map, steps, rounds),
        BenchCommand::Video { map, steps } => video::bench_video(ctx, &map, steps.max(2)),
        BenchCommand::Train {
            mut configs,
            batch,
            steps,
            run,
            dataset,
        } => {
            crate::keep_freed_pages();
            if configs.is_empty() {
                let root = super::builtin::root()?;
                configs = ["paper", "compact"]
                    .map(|n| {
                        root.join(format!("training/configs/{n}.toml"))
                            .display()
                            .to_string()
                    })
                    .to_vec();
            }
            let configs: Vec<String> = (configs.iter())
                .map(|c| {
                    let path = super::resolve::training_config(std::path::Path::new(c));
                    path.display().to_string()
                })
                .collect();
            train::bench_train(
                &configs,
                batch.max(1),
                steps.max(1),
                run,
                dataset.as_deref(),
            )
        }
    }
}

fn bench_map(ctx: &Context, name: &str, rounds: usize) -> Result<ExitCode> {
    let map = resolve_map(ctx, name)?;
    let (n, rows) = bench::map_queries(&map, rounds);
    anyhow::ensure!(n > 0, "{}: no routes to benchmark along", map.name);
    let baseline = rows[0].1;
    println!(
        "map {} ({} query poses, median of {} rounds)",
        map.name, n, rounds
    );
    println!("{:<38} {:>10} {:>14}", "query", "ns/call", "x baseline");
    for (label, ns) in rows {
        println!("{:<38} {:>10.0} {:>14.2}", label, ns, ns / baseline);
    }
    Ok(ExitCode::SUCCESS)
}
