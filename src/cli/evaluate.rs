//! `roadtest evaluate`, `roadtest merge` and `roadtest leaderboard`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use anyhow::{Context as _, Result, bail};
use bench_core::eval::{self, Aggregate, EpisodeRecord, Protocol, Town};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use super::rundir::{self, Provenance, RunIdentity};
use super::towns::resolve_map;
use super::{BadInput, Context};

#[derive(Args)]
#[command(
    after_help = "Examples:\n  roadtest evaluate --protocol recovery\n  roadtest evaluate --protocol recovery --policy expert\n  roadtest evaluate --protocol in-distribution --policy my.onnx --jobs 2 --fail-under route_completion=0.9\n  roadtest evaluate --protocol unseen-town-maps --maps-dir ../shared/carla-maps --policy expert\n  roadtest evaluate --protocol recovery --shard 0/4 --out runs/rec-0   (then: roadtest merge --out runs/rec runs/rec-*)"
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
    /// Worker threads, one environment and one policy each (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only the i-th of N deterministic slices of the episode list (e.g. 0/4); `auto/N`
    /// takes i from JOB_COMPLETION_INDEX (Kubernetes) or SLURM_ARRAY_TASK_ID (Slurm).
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// Run directory (default: runs/PROTOCOL-POLICY-TIME).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue an interrupted run in --out: only missing episodes run.
    #[arg(long)]
    resume: bool,
    /// Exit 1 if an overall metric is below a value (repeatable), e.g. route_completion=0.9.
    #[arg(long, value_parser = parse_threshold)]
    fail_under: Vec<(String, f64)>,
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
}

fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (i, n) = s
        .split_once('/')
        .ok_or("expected i/N, e.g. 0/4 (or auto/N)")?;
    let n: usize = n.trim().parse().map_err(|_| "N is not a number")?;
    // `auto`: the index a job array gives each task (Kubernetes Indexed Job, Slurm).
    let i: usize = if i.trim() == "auto" {
        let (var, v) = ["JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID"]
            .iter()
            .find_map(|v| std::env::var(v).ok().map(|x| (*v, x)))
            .ok_or("--shard auto/N: neither JOB_COMPLETION_INDEX nor SLURM_ARRAY_TASK_ID is set")?;
        v.trim()
            .parse()
            .map_err(|_| format!("{var}={v:?} is not a shard index"))?
    } else {
        i.trim().parse().map_err(|_| "i is not a number")?
    };
    if n == 0 || i >= n {
        return Err(format!("shard {i}/{n}: need 0 <= i < N"));
    }
    Ok((i, n))
}

fn parse_threshold(s: &str) -> Result<(String, f64), String> {
    let (k, v) = s
        .split_once('=')
        .ok_or("expected metric=value, e.g. route_completion=0.9")?;
    let k = k.trim().to_string();
    if !eval::report::HEADLINE_METRICS.contains(&k.as_str()) {
        return Err(format!(
            "unknown metric {k:?}: expected one of {}",
            eval::report::HEADLINE_METRICS.join(", ")
        ));
    }
    let v: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("{v:?} is not a number"))?;
    Ok((k, v))
}

fn protocol_path(ctx: &Context, name: &str) -> PathBuf {
    let p = Path::new(name);
    if p.exists() || name.ends_with(".toml") {
        p.to_path_buf()
    } else {
        ctx.scenarios.join("protocols").join(format!("{name}.toml"))
    }
}

/// Load and validate a protocol; a missing file names the protocols that exist.
pub fn load_protocol(ctx: &Context, name: &str) -> Result<(Protocol, PathBuf, String)> {
    let path = protocol_path(ctx, name);
    let bytes = std::fs::read(&path).map_err(|e| {
        let dir = ctx.scenarios.join("protocols");
        let mut known: Vec<String> = std::fs::read_dir(&dir)
            .map(|d| {
                d.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                    .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
                    .collect()
            })
            .unwrap_or_default();
        known.sort();
        BadInput(format!(
            "{}: cannot read the protocol ({e}); built-in protocols: {}",
            path.display(),
            known.join(", ")
        ))
    })?;
    let text = String::from_utf8_lossy(&bytes);
    let protocol = Protocol::from_toml(&path.display().to_string(), &text)
        .map_err(|e| BadInput(e.to_string()))?;
    Ok((protocol, path, bench_core::fsutil::sha256_hex(&bytes)))
}

/// The protocol's towns as (name, map-name-or-path) pairs.
fn town_list(protocol: &Protocol, maps_dir: Option<&Path>) -> Result<Vec<(String, String)>> {
    let mut out: Vec<(String, String)> = protocol
        .protocol
        .towns
        .iter()
        .map(|t| {
            let name = Path::new(t)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| t.clone());
            (name, t.clone())
        })
        .collect();
    if protocol.protocol.towns_from_maps_dir {
        let Some(dir) = maps_dir else {
            bail!(BadInput(format!(
                "protocol {} takes its towns from --maps-dir; pass --maps-dir DIR",
                protocol.protocol.name
            )));
        };
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| BadInput(format!("{}: cannot read --maps-dir: {e}", dir.display())))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "xodr"))
            .collect();
        files.sort();
        if files.is_empty() {
            bail!(BadInput(format!(
                "{}: no .xodr files in --maps-dir",
                dir.display()
            )));
        }
        for f in files {
            let name = f
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            out.push((name, f.display().to_string()));
        }
    }
    Ok(out)
}

pub fn run(ctx: &Context, args: EvaluateArgs) -> Result<ExitCode> {
    let (protocol, protocol_file, protocol_sha) = load_protocol(ctx, &args.protocol)?;
    let vehicle = super::load_vehicle(args.vehicle.as_deref())?;
    let policy =
        policies::load(&args.policy, &vehicle, args.engine).map_err(|e| BadInput(e.to_string()))?;
    // Build one instance now: a policy that cannot load fails before any episode.
    (policy.factory)().map_err(|e| BadInput(format!("{}: {e}", args.policy)))?;
    let towns_named = town_list(&protocol, args.maps_dir.as_deref())?;
    let names: Vec<String> = towns_named.iter().map(|(n, _)| n.clone()).collect();
    let all_specs = protocol.episodes(&names);
    let (shard_i, shard_n) = args.shard.unwrap_or((0, 1));
    let specs: Vec<_> = all_specs
        .iter()
        .filter(|s| s.index % shard_n == shard_i)
        .cloned()
        .collect();
    let id = RunIdentity {
        protocol_name: protocol.protocol.name.clone(),
        protocol_file: protocol_file.display().to_string(),
        protocol_sha256: protocol_sha,
        policy_name: policy.name.clone(),
        policy_sha256: policy.sha256.clone(),
        engine: policy.engine.clone(),
        episodes_total: all_specs.len(),
    };
    let out = args.out.clone().unwrap_or_else(|| {
        let stamp: String = rundir::utc_now()
            .chars()
            .filter(|c| c.is_ascii_digit())
            .collect();
        PathBuf::from("runs").join(format!(
            "{}-{}-{}",
            protocol.protocol.name,
            policy.name,
            &stamp[..14]
        ))
    });
    let has_run = out.join("run.toml").exists();
    if has_run && !args.resume {
        bail!(BadInput(format!(
            "{}: holds a run already; pass --resume to continue it, or choose another --out",
            out.display()
        )));
    }
    if args.resume {
        if !has_run {
            bail!(BadInput(format!(
                "--resume: {} holds no run (no run.toml)",
                out.display()
            )));
        }
        let (old, old_shard) = rundir::read_run_toml(&out)?;
        let shard = format!("{shard_i}/{shard_n}");
        let same = old.protocol_sha256 == id.protocol_sha256
            && old.policy_sha256 == id.policy_sha256
            && old_shard == shard;
        if !same {
            bail!(BadInput(format!(
                "--resume: {} was run with protocol {} ({}), policy {} ({}), shard {old_shard}; this command differs",
                out.display(),
                old.protocol_name,
                &old.protocol_sha256[..12.min(old.protocol_sha256.len())],
                old.policy_name,
                old.policy_sha256,
            )));
        }
    }
    std::fs::create_dir_all(out.join(rundir::EPISODES_DIR))
        .with_context(|| format!("{}: cannot create", out.display()))?;
    let jobs = super::jobs_or_all_cores(args.jobs).max(1);
    rundir::write_run_toml(
        &out,
        &Provenance {
            id: &id,
            shard: (shard_i, shard_n),
            episodes_in_shard: specs.len(),
            jobs,
            seeds: &protocol.protocol.seeds,
            towns: &names,
            policy_spec: &args.policy,
        },
    )?;
    let done: std::collections::BTreeSet<usize> = rundir::read_episodes(&out)?
        .iter()
        .map(|r| r.index)
        .collect();
    let pending: Vec<_> = specs
        .iter()
        .filter(|s| !done.contains(&s.index))
        .cloned()
        .collect();
    let needed: std::collections::BTreeSet<&str> =
        pending.iter().map(|s| s.town.as_str()).collect();
    eprintln!(
        "{}: {} episodes ({} in this shard, {} to run) on {} with {} ({}), {} jobs -> {}",
        protocol.protocol.name,
        all_specs.len(),
        specs.len(),
        pending.len(),
        names.join(", "),
        policy.name,
        policy.engine,
        jobs,
        out.display()
    );
    let mut towns = Vec::new();
    for (name, source) in &towns_named {
        if needed.contains(name.as_str()) {
            let map = resolve_map(ctx, source)?;
            towns.push(Town::new(name, map, &protocol).map_err(BadInput)?);
        }
    }
    let bar = ProgressBar::new(specs.len() as u64).with_position(done.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:32} {pos}/{len} episodes  {elapsed_precise}  ETA {eta}  {msg}",
        )
        .expect("valid template"),
    );
    let steps = AtomicU64::new(0);
    let started = Instant::now();
    let write_err: Mutex<Option<String>> = Mutex::new(None);
    let factory = |/* per worker */| (policy.factory)();
    let result = eval::run_all(
        &protocol,
        &towns,
        &pending,
        jobs,
        &factory,
        &vehicle,
        &|rec: EpisodeRecord| {
            let total = steps.fetch_add(rec.steps, Ordering::Relaxed) + rec.steps;
            rundir::write_episode(&out, &rec).map_err(|e| {
                let msg = format!("{}: cannot write episode {}: {e}", out.display(), rec.index);
                *write_err.lock().expect("lock") = Some(msg.clone());
                msg
            })?;
            bar.inc(1);
            bar.set_message(format!(
                "{:.0} steps/s",
                total as f64 / started.elapsed().as_secs_f64().max(1e-9)
            ));
            Ok(())
        },
    );
    bar.finish_and_clear();
    result.map_err(|e| anyhow::anyhow!(e))?;
    let records = rundir::read_episodes(&out)?;
    let wanted: std::collections::BTreeSet<usize> = specs.iter().map(|s| s.index).collect();
    let records: Vec<EpisodeRecord> = records
        .into_iter()
        .filter(|r| wanted.contains(&r.index))
        .collect();
    if records.len() != specs.len() {
        bail!(
            "{}: {} of {} episodes finished",
            out.display(),
            records.len(),
            specs.len()
        );
    }
    let overall = rundir::write_outputs(&out, &protocol, &records)?;
    let secs = started.elapsed().as_secs_f64();
    print_summary(&protocol, &records, &overall);
    println!(
        "{} episodes, {} steps in {:.1} s ({:.0} steps/s); results in {}",
        pending.len(),
        steps.load(Ordering::Relaxed),
        secs,
        steps.load(Ordering::Relaxed) as f64 / secs.max(1e-9),
        out.display()
    );
    if let Some(path) = &args.carla_json {
        bench_core::fsutil::write_atomic(path, eval::carla_json(&records).as_bytes())
            .with_context(|| format!("{}: cannot write", path.display()))?;
        println!("CARLA-style results JSON written to {}", path.display());
    }
    if let Some(board) = &args.leaderboard {
        super::leaderboard::append_leaderboard(board, &id, &overall, &out)?;
        println!("leaderboard row appended to {}", board.display());
    }
    Ok(check_thresholds(&overall, &args.fail_under))
}

fn fmt_est(e: &eval::metrics::Estimate, digits: usize) -> String {
    if !e.value.is_finite() {
        return "-".into();
    }
    if e.lo.is_finite() {
        format!("{:.d$} [{:.d$}, {:.d$}]", e.value, e.lo, e.hi, d = digits)
    } else {
        format!("{:.d$}", e.value, d = digits)
    }
}

pub fn print_summary(protocol: &Protocol, records: &[EpisodeRecord], overall: &Aggregate) {
    if protocol.recovery.is_some() {
        let cells = eval::recovery_cells(records);
        let (dys, dpsis) = eval::report::axes(&cells);
        println!("recovery rate (successes/trials) by offset; dy, dpsi positive to the right");
        print!("{:>12}", "dpsi \\ dy");
        for dy in &dys {
            print!("{:>12}", format!("{dy:+} m"));
        }
        println!();
        for dpsi in &dpsis {
            print!("{:>12}", format!("{dpsi:+} deg"));
            for dy in &dys {
                let c = cells
                    .iter()
                    .find(|c| c.dy_m == *dy && c.dpsi_deg == *dpsi)
                    .expect("grid");
                print!("{:>12}", format!("{}/{}", c.successes, c.trials));
            }
            println!();
        }
        println!(
            "overall recovery rate {} over {} trials; median time-to-recover {:.2} s; {} policy failures",
            fmt_est(&overall.recovery, 3),
            overall.recovery_trials,
            overall.time_to_recover_median_s,
            overall.policy_failures
        );
        return;
    }
    println!(
        "{:<14} {:>5} {:>7}  {:<24} {:<22} {:<22} {:<22} {:<24}",
        "condition",
        "eps",
        "km",
        "route completion",
        "collisions/km",
        "off-road/km",
        "interventions/km",
        "driving score"
    );
    for (condition, group) in eval::report::by_condition(records) {
        let a = Aggregate::of(&group);
        println!(
            "{:<14} {:>5} {:>7.2}  {:<24} {:<22} {:<22} {:<22} {:<24}",
            condition,
            a.episodes,
            a.km,
            fmt_est(&a.route_completion, 3),
            fmt_est(&a.collisions_per_km, 2),
            fmt_est(&a.off_road_per_km, 2),
            fmt_est(&a.interventions_per_km, 2),
            fmt_est(&a.driving_score, 3)
        );
    }
    if overall.policy_failures > 0 {
        println!(
            "{} episodes ended in a policy failure (see failure_reason in episodes.csv)",
            overall.policy_failures
        );
    }
}

fn check_thresholds(overall: &Aggregate, thresholds: &[(String, f64)]) -> ExitCode {
    let mut failed = false;
    for (metric, min) in thresholds {
        let v = overall.metric(metric).unwrap_or(f64::NAN);
        if v.is_nan() || v < *min {
            eprintln!("fail-under: {metric} = {v:.4} is below {min}");
            failed = true;
        } else {
            eprintln!("fail-under: {metric} = {v:.4} >= {min}: ok");
        }
    }
    if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}
