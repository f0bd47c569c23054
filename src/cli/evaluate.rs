//! `roadtest evaluate`: arguments, the run directory's set-up, progress and the summary;
//! the run itself, its files and its report are bench-core's (`eval`).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use anyhow::{Result, bail};
use bench_core::episode::degrade::{Degrade, Degraded};
use bench_core::eval::outputs::leaderboard::{self, LeaderboardRow};
use bench_core::eval::run::rundir::{self, Provenance, RunIdentity};
use bench_core::eval::statistics::gate::{Gate, GateOn};
use bench_core::eval::{self, Aggregate, EpisodeRecord, EpisodeSpec, Protocol, Town};
use bench_core::world::map::RoadMap;
use clap::Args;

use super::resolve::load_protocol;
use super::{BadInput, Context};

#[derive(Args)]
#[command(
    after_help = "Examples:\n  roadtest evaluate --protocol recovery\n  roadtest evaluate --protocol recovery --policy expert\n  roadtest evaluate --protocol in-distribution --policy my.onnx --jobs 2 --require 'route_completion>=0.9' --require 'collisions_per_km<=0.5' --gate-on bound\n  roadtest evaluate --protocol unseen-town-maps --maps-dir carla-maps --policy expert\n  roadtest evaluate --protocol recovery --shard 0/4 --out runs/rec-0   (then: roadtest merge --out runs/rec runs/rec-*)"
)]
pub struct EvaluateArgs {
    /// A protocol name (scenarios/protocols/NAME.toml) or a protocol file.
    #[arg(long, default_value = "recovery")]
    protocol: String,
    /// `bundled` (the trained policy in policies/bundled/), `expert`, an .onnx file or a
    /// policy.toml manifest.
    #[arg(long, default_value = "bundled")]
    policy: String,
    /// ONNX engine: auto (ONNX Runtime when ORT_DYLIB_PATH names its library, else tract),
    /// tract or onnxruntime.
    #[arg(long, default_value = "auto")]
    engine: policies::onnx::EngineChoice,
    /// Run the policy's single graph even when its manifest declares a split form
    /// (`[split]`: a frame encoder and a temporal head, the default when present).
    #[arg(long)]
    single_graph: bool,
    /// Worker threads, one environment and one policy each (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only the i-th of N deterministic slices of the episode list (e.g. 0/4); `auto/N`
    /// takes i from JOB_COMPLETION_INDEX (Kubernetes) or SLURM_ARRAY_TASK_ID (Slurm).
    #[arg(long, value_parser = super::resolve::parse_shard)]
    shard: Option<(usize, usize)>,
    /// Run directory (default: runs/PROTOCOL-POLICY-TIME).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue an interrupted run in --out: only missing episodes run.
    #[arg(long)]
    resume: bool,
    /// Exit 1 unless an overall metric meets a bound (repeatable), e.g.
    /// 'collisions_per_km<=0.1' or 'route_completion>=0.9' (operators <=, <, >=, >).
    #[arg(long, value_parser = Gate::parse)]
    require: Vec<Gate>,
    /// What --require tests: the point estimate, or the interval's bound on the failing
    /// side (the whole 95 % interval must pass: a gate that does not flip with noise).
    #[arg(long, value_enum, default_value = "point")]
    gate_on: GateOnArg,
    /// The same as --require 'METRIC>=VALUE' (repeatable), e.g. route_completion=0.9.
    #[arg(long, value_parser = Gate::fail_under)]
    fail_under: Vec<Gate>,
    /// Append a row per protocol to this leaderboard CSV.
    #[arg(long)]
    leaderboard: Option<PathBuf>,
    /// Also write the results in the CARLA Leaderboard's results-JSON shape.
    #[arg(long)]
    carla_json: Option<PathBuf>,
    /// Folder of OpenDRIVE maps for protocols with towns_from_maps_dir.
    #[arg(long)]
    maps_dir: Option<PathBuf>,
    /// Vehicle spec (TOML `[vehicle]` table; default: scenarios/vehicles/sedan.toml).
    #[arg(long)]
    vehicle: Option<PathBuf>,
    /// tract's kernels: native (the fastest this CPU has) or exact (the baseline kernels
    /// every CPU of the architecture runs alike, so a network's bits do not depend on the
    /// machine; docs/evaluation.md). Recorded in run.toml; shards and resumes must agree.
    #[arg(long, value_enum, default_value = "native")]
    kernels: KernelsArg,
    /// Make the policy worse on purpose, to see whether a test notices:
    /// steer_noise_std=S (Gaussian noise on each steering command), lag_steps=N (each
    /// command acts N steps late), seed=K (another draw of the noise), comma-separated,
    /// e.g. steer_noise_std=0.2,seed=3. Recorded in run.toml with the policy.
    #[arg(long, value_parser = Degrade::parse)]
    degrade: Option<Degrade>,
    /// Which episodes keep a replay record (RUN/replays/NNNNNN.replay: poses, actions,
    /// other cars, events per step; `roadtest replay` reads them): failed (ended without
    /// success, or touched anything), all or none.
    #[arg(long, value_enum, default_value = "failed")]
    record: RecordArg,
    /// Also write RUN/report.html (as `roadtest report RUN`): tables, pictures, the ten
    /// worst episodes filmed (MP4 where ffmpeg runs, else GIF).
    #[arg(long)]
    report: bool,
}

/// `--record`.
#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
pub enum RecordArg {
    /// Episodes that did not succeed or touched something.
    Failed,
    /// Every episode.
    All,
    /// None.
    None,
}

impl RecordArg {
    /// Whether `rec`'s replay is kept.
    fn keeps(self, rec: &EpisodeRecord) -> bool {
        match self {
            Self::All => true,
            Self::None => false,
            Self::Failed => !bench_core::eval::statistics::lane::success(rec) || rec.collisions > 0,
        }
    }
}

/// `--kernels`.
#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
pub enum KernelsArg {
    /// The CPU's own instruction sets.
    Native,
    /// The architecture's baseline only.
    Exact,
}

/// `--gate-on`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum GateOnArg {
    /// The point estimate.
    Point,
    /// The interval's bound on the failing side.
    Bound,
}

/// What a run is about to do: its protocol, policy, episodes and directory.
pub(super) struct Plan {
    pub(super) protocol: Protocol,
    pub(super) policy: policies::LoadedPolicy,
    pub(super) vehicle: bench_core::world::sim::VehicleSpec,
    pub(super) towns: Vec<(String, String)>,
    /// Each town's map file and its text, read once: the bytes hashed into the run's
    /// identity are the bytes the run loads.
    pub(super) map_texts: Vec<(PathBuf, String)>,
    pub(super) all_specs: Vec<EpisodeSpec>,
    pub(super) specs: Vec<EpisodeSpec>,
    pub(super) shard: (usize, usize),
    pub(super) id: RunIdentity,
    pub(super) out: PathBuf,
    pub(super) jobs: usize,
    /// Which episodes keep a replay record.
    pub(super) record: RecordArg,
    /// How the policy is degraded on purpose (`id.degrade` is its label).
    pub(super) degrade: Option<Degrade>,
}

impl Plan {
    /// One instance of the run's policy, degraded as the run says.
    pub(super) fn make_policy(
        &self,
    ) -> std::result::Result<Box<dyn bench_core::episode::policy::Policy>, String> {
        let p = (self.policy.factory)().map_err(|e| e.to_string())?;
        Ok(match self.degrade {
            Some(d) => Box::new(Degraded::new(p, d)),
            None => p,
        })
    }

    /// The town `name` of the run, built from the map text the run hashed.
    pub(super) fn town(&self, name: &str) -> Result<Town> {
        let (_, (file, text)) = (self.towns.iter().zip(&self.map_texts))
            .find(|((n, _), _)| n == name)
            .ok_or_else(|| BadInput(format!("the run has no town {name}")))?;
        let map = RoadMap::from_xml(name, &file.display().to_string(), text)?;
        Ok(Town::new(name, map, &self.protocol).map_err(BadInput)?)
    }
}

pub(super) fn plan(ctx: &Context, args: &EvaluateArgs) -> Result<Plan> {
    let (protocol, protocol_file, protocol_sha) = load_protocol(ctx, &args.protocol)?;
    let vehicle = super::load_vehicle(args.vehicle.as_deref())?;
    // Before any model loads: tract fixes its kernels at its first.
    let tract_kernels = policies::onnx::select_kernels(args.kernels == KernelsArg::Exact)
        .map_err(|e| anyhow::anyhow!("--kernels: {e}"))?;
    let policy = policies::load_with(
        &args.policy,
        &vehicle,
        args.engine,
        graphs(args.single_graph),
    )?;
    // Build one instance now: a policy that cannot load fails before any episode.
    let probe = (policy.factory)().map_err(|e| BadInput(format!("{}: {e}", args.policy)))?;
    let knows_route = probe.knows_route();
    if args.kernels == KernelsArg::Exact && policy.engine.starts_with("onnxruntime") {
        return Err(BadInput(
            "--kernels exact: ONNX Runtime has no exact mode (its kernels follow the CPU); use --engine tract".into(),
        )
        .into());
    }
    let towns = protocol
        .towns_of(&protocol_file, args.maps_dir.as_deref())
        .map_err(|e| BadInput(e.to_string()))?;
    let names: Vec<String> = towns.iter().map(|(n, _)| n.clone()).collect();
    let all_specs = protocol.episodes(&names);
    let shard = args.shard.unwrap_or((0, 1));
    let specs: Vec<EpisodeSpec> = all_specs
        .iter()
        .filter(|s| s.index % shard.1 == shard.0)
        .cloned()
        .collect();
    let (maps, map_texts) = read_maps(ctx, &towns)?;
    let id = RunIdentity {
        suite_version: env!("CARGO_PKG_VERSION").to_string(),
        contract: bench_core::contract::NAME.to_string(),
        vehicle_sha256: bench_core::fsutil::sha256_hex(format!("{vehicle:?}").as_bytes()),
        maps,
        protocol_name: protocol.protocol.name.clone(),
        protocol_file: super::builtin::label(&protocol_file),
        protocol_sha256: protocol_sha,
        policy_name: match args.degrade {
            Some(d) => format!("{} ({})", policy.name, d.label()),
            None => policy.name.clone(),
        },
        policy_sha256: policy.sha256.clone(),
        engine: policy.engine.clone(),
        kernels: if policy.engine.starts_with("tract") {
            tract_kernels
        } else if policy.engine.starts_with("onnxruntime") {
            "onnxruntime".to_string()
        } else {
            "none".to_string()
        },
        degrade: args.degrade.map(|d| d.label()).unwrap_or_default(),
        episodes_total: all_specs.len(),
        knows_route,
    };
    let out = (args.out.clone())
        .unwrap_or_else(|| rundir::default_dir(&protocol.protocol.name, &policy.name));
    // More workers than episodes only start idle threads.
    let jobs = super::jobs_or_all_cores(args.jobs).clamp(1, specs.len().max(1));
    if args.jobs.is_some_and(|j| j > jobs) {
        eprintln!(
            "--jobs {}: capped at {jobs}, the episodes in this shard",
            args.jobs.unwrap_or(0)
        );
    }
    Ok(Plan {
        protocol,
        policy,
        vehicle,
        towns,
        map_texts,
        all_specs,
        specs,
        shard,
        id,
        out,
        jobs,
        record: args.record,
        degrade: args.degrade,
    })
}

/// Each town's map file and text, and its name with the text's SHA-256 (the run's
/// identity).
#[allow(clippy::type_complexity)]
fn read_maps(
    ctx: &Context,
    towns: &[(String, String)],
) -> Result<(Vec<(String, String)>, Vec<(PathBuf, String)>)> {
    let mut maps = Vec::new();
    let mut map_texts = Vec::new();
    for (name, source) in towns {
        let file = super::resolve::map_file(ctx, source)?;
        let text = bench_core::fsutil::read_to_string(&file)
            .map_err(|e| BadInput(format!("{}: cannot read the map file: {e}", file.display())))?;
        maps.push((
            name.clone(),
            bench_core::fsutil::sha256_hex(text.as_bytes()),
        ));
        map_texts.push((file, text));
    }
    Ok((maps, map_texts))
}

pub fn run(ctx: &Context, args: EvaluateArgs) -> Result<ExitCode> {
    let plan = plan(ctx, &args)?;
    if let Some(note) = rundir::route_note(&plan.protocol, plan.id.knows_route) {
        eprintln!("warning: {}: {note}", plan.policy.name);
    }
    guard_outputs(&args, &plan)?;
    rundir::create(&plan.out)?;
    // One writer per run directory: a second evaluation into the same --out is refused
    // while this one runs.
    let _lock = rundir::lock(&plan.out)?;
    rundir::check_resume(&plan.out, &plan.id, plan.shard, args.resume)?;
    let names: Vec<String> = plan.towns.iter().map(|(n, _)| n.clone()).collect();
    rundir::write_run_toml(
        &plan.out,
        &Provenance {
            id: &plan.id,
            shard: plan.shard,
            episodes_in_shard: plan.specs.len(),
            jobs: plan.jobs,
            seeds: &plan.protocol.protocol.seeds,
            towns: &names,
            policy_spec: &args.policy,
            git_revision: &super::git_revision(),
            note: rundir::route_note(&plan.protocol, plan.id.knows_route),
        },
    )?;
    let started = Instant::now();
    let steps = run_pending(&plan)?;
    let wanted: BTreeSet<usize> = plan.specs.iter().map(|s| s.index).collect();
    let records: Vec<EpisodeRecord> = rundir::read_episodes(&plan.out)?
        .into_iter()
        .filter(|r| wanted.contains(&r.index))
        .collect();
    if records.len() != plan.specs.len() {
        bail!(
            "{}: {} of {} episodes finished",
            plan.out.display(),
            records.len(),
            plan.specs.len()
        );
    }
    let report = rundir::write_outputs(&plan.out, &plan.protocol, &records, &plan.id.policy_name)?;
    let secs = started.elapsed().as_secs_f64();
    print!("{}", report.table());
    println!(
        "{} episodes, {} steps in {secs:.1} s ({:.0} steps/s); results in {}",
        steps.episodes,
        steps.steps,
        steps.steps as f64 / secs.max(1e-9),
        plan.out.display()
    );
    write_extras(&args, &plan, &report)?;
    if args.report {
        let page = plan.out.join("report.html");
        let remake =
            super::verify::Remake::for_run(args.jobs, args.maps_dir.clone(), args.vehicle.clone());
        super::report::write(
            ctx,
            std::slice::from_ref(&plan.out),
            &page,
            10,
            None,
            &remake,
        )?;
        println!("report: {}", page.display());
    }
    check_gates(report.overall(), &args)
}

/// What this invocation ran.
pub(super) struct Ran {
    episodes: usize,
    steps: u64,
}

/// Run the episodes of the plan that have no file yet, with a progress bar.
pub(super) fn run_pending(plan: &Plan) -> Result<Ran> {
    let done: BTreeSet<usize> = rundir::read_episodes(&plan.out)?
        .iter()
        .map(|r| r.index)
        .collect();
    let pending: Vec<EpisodeSpec> = plan
        .specs
        .iter()
        .filter(|s| !done.contains(&s.index))
        .cloned()
        .collect();
    let names: Vec<&str> = plan.towns.iter().map(|(n, _)| n.as_str()).collect();
    eprintln!(
        "{}: {} episodes ({} in this shard, {} to run) on {} with {} ({}), {} jobs -> {}",
        plan.protocol.protocol.name,
        plan.all_specs.len(),
        plan.specs.len(),
        pending.len(),
        names.join(", "),
        plan.id.policy_name,
        plan.policy.engine,
        plan.jobs,
        plan.out.display()
    );
    let needed: BTreeSet<&str> = pending.iter().map(|s| s.town.as_str()).collect();
    let mut towns = Vec::new();
    for (name, _) in &plan.towns {
        if needed.contains(name.as_str()) {
            towns.push(plan.town(name)?);
        }
    }
    let bar =
        super::progress_bar(plan.specs.len() as u64, "episodes").with_position(done.len() as u64);
    let steps = AtomicU64::new(0);
    let started = Instant::now();
    let factory = || plan.make_policy();
    let result = eval::run_all(
        &plan.protocol,
        &towns,
        &pending,
        plan.jobs,
        &factory,
        &plan.vehicle,
        &|rec: EpisodeRecord| {
            let total = steps.fetch_add(rec.steps, Ordering::Relaxed) + rec.steps;
            rundir::write_episode(&plan.out, &rec).map_err(|e| e.to_string())?;
            if plan.record.keeps(&rec) {
                bench_core::eval::run::replay::write(&plan.out, &rec).map_err(|e| e.to_string())?;
            }
            bar.inc(1);
            let rate = total as f64 / started.elapsed().as_secs_f64().max(1e-9);
            bar.set_message(format!("{rate:.0} steps/s"));
            Ok(())
        },
    );
    bar.finish_and_clear();
    let policy_time = result.map_err(|e| anyhow::anyhow!(e))?;
    // Slower than the simulated clock: said, with the limit that would stop it.
    let ms = policy_time.ms_per_step();
    if ms > 1e3 * bench_core::world::sim::STEP_S {
        eprintln!(
            "warning: {}: {ms:.0} ms per step on average, slower than the {:.0} ms a step simulates (limits: {} s a step, {} s an episode)",
            plan.id.policy_name,
            1e3 * bench_core::world::sim::STEP_S,
            plan.protocol.limits.step_s,
            plan.protocol.limits.episode_s
        );
    }
    Ok(Ran {
        episodes: pending.len(),
        steps: steps.load(Ordering::Relaxed),
    })
}

/// `--carla-json` and `--leaderboard` name neither an input (protocol, policy, vehicle,
/// maps) nor a file of the run, nor each other.
fn guard_outputs(args: &EvaluateArgs, plan: &Plan) -> Result<()> {
    let mut inputs: Vec<(String, PathBuf)> = Vec::new();
    let protocol = super::builtin::resolve(&plan.id.protocol_file)?;
    inputs.push(("the protocol file".into(), protocol));
    for f in super::clobber::policy_files(&args.policy) {
        inputs.push(("a file of the policy".into(), f));
    }
    if let Some(v) = &args.vehicle {
        inputs.push(("the vehicle file".into(), v.clone()));
    }
    for (map, _) in &plan.map_texts {
        inputs.push(("a map file".into(), map.clone()));
    }
    for f in rundir::own_files(&plan.out) {
        inputs.push((format!("a file of the run in {}", plan.out.display()), f));
    }
    let mut outputs: Vec<(&str, &Path)> = Vec::new();
    if let Some(p) = &args.carla_json {
        outputs.push(("--carla-json", p));
    }
    if let Some(p) = &args.leaderboard {
        outputs.push(("--leaderboard", p));
    }
    super::clobber::refuse(&outputs, &inputs)
}

/// The CARLA JSON and the leaderboard row, where asked for.
fn write_extras(args: &EvaluateArgs, plan: &Plan, report: &eval::RunReport) -> Result<()> {
    if let Some(path) = &args.carla_json {
        rundir::write_file(
            path,
            eval::carla_json(&plan.protocol, &report.records).as_bytes(),
        )?;
        println!(
            "CARLA Leaderboard results JSON written to {}",
            path.display()
        );
    }
    if let Some(board) = &args.leaderboard {
        let row = LeaderboardRow::new(
            &plan.id,
            plan.protocol.protocol.kind.as_str(),
            report.overall(),
            &super::git_revision(),
            &rundir::utc_now(),
            &plan.out,
        );
        leaderboard::append(board, &row)?;
        println!("leaderboard row appended to {}", board.display());
    }
    Ok(())
}

/// Exit 1 if a gate fails; a gate on a metric the protocol does not produce is bad input.
fn check_gates(overall: &Aggregate, args: &EvaluateArgs) -> Result<ExitCode> {
    let on = match args.gate_on {
        GateOnArg::Point => GateOn::Point,
        GateOnArg::Bound => GateOn::Bound,
    };
    let mut failed = false;
    for gate in args.fail_under.iter().chain(&args.require) {
        let verdict = gate.check(overall, on).map_err(BadInput)?;
        eprintln!("{}", verdict.line);
        failed |= !verdict.passed;
    }
    Ok(if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// `--single-graph` as the policy loader's choice.
pub fn graphs(single_graph: bool) -> policies::onnx::Graphs {
    if single_graph {
        policies::onnx::Graphs::Single
    } else {
        policies::onnx::Graphs::Auto
    }
}
