//! `roadtest policy check MODEL`: will this model work, and do roadtest's engines compute
//! what its own framework computes? It prints the contract the model declares and what it
//! will receive, runs it on real observations from a built-in town on every engine
//! available, times each, compares the engines with each other and, given reference
//! cases (`.npy` inputs and the expected action, e.g. from PyTorch), with those.
//! Exit 0: everything fits; 1: a reference case or the engine agreement fails; 2: the
//! model cannot be used (the message names the input) or an argument is wrong.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use bench_core::contract::{self, Input};
use bench_core::episode::expert::{Expert, ExpertConfig};
use bench_core::episode::policy::{Inputs, Observation, Policy};
use bench_core::world::sim::VehicleSpec;
use clap::{Args, Subcommand};
use policies::npy;
use policies::onnx::{self, EngineKind, Manifest, OnnxPolicy};

use super::{BadInput, Context};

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
    Split(super::policy_split::SplitArgs),
}

#[derive(Args)]
pub struct CheckArgs {
    /// An .onnx file, a policy.toml manifest, or bundled / bundled-v1.
    model: String,
    /// A reference input, NAME=FILE.npy: the model's input name (or the contract input
    /// it carries) and a float32 array [B, K, ...]; one per model input.
    #[arg(long = "case", value_name = "NAME=FILE.npy")]
    cases: Vec<String>,
    /// The expected action of the cases, action=FILE.npy, float32 [B, 3].
    #[arg(long, value_name = "action=FILE.npy")]
    expect: Option<String>,
    /// Largest |difference| allowed, between engines and against the expected action.
    #[arg(long, default_value_t = 1e-4)]
    atol: f64,
    /// The built-in town (or OpenDRIVE file) the real observations come from.
    #[arg(long, default_value = "town-a")]
    town: String,
    /// Real observations to run (the expert drives; one is kept every 10 steps).
    #[arg(long, default_value_t = 8)]
    observations: usize,
    /// Timed calls per engine, at batch 1.
    #[arg(long, default_value_t = 50)]
    calls: usize,
    /// Write the real observations as NAME.npy per model input (a batch of them), the
    /// inputs for making reference cases in the model's own framework.
    #[arg(long, value_name = "DIR")]
    save_inputs: Option<PathBuf>,
}

pub fn run(ctx: &Context, cmd: PolicyCommand) -> Result<ExitCode> {
    match cmd {
        PolicyCommand::Check(args) => check(ctx, &args),
        PolicyCommand::Split(args) => super::policy_split::split(ctx, &args),
    }
}

fn manifest_of(spec: &str) -> Result<Manifest> {
    let path = match spec {
        "bundled" | "bundled-v1" => {
            policies::bundled_manifest(spec).map_err(|e| BadInput(e.to_string()))?
        }
        _ => PathBuf::from(spec),
    };
    if !path.is_file() {
        return Err(BadInput(format!("{spec}: no such model or policy.toml")).into());
    }
    if path.extension().is_some_and(|x| x == "toml") {
        Ok(Manifest::from_file(&path).map_err(BadInput)?)
    } else {
        Ok(Manifest::for_model(&path))
    }
}

/// One engine's policy, or why it is not there.
struct Engine {
    kind: EngineKind,
    policy: OnnxPolicy,
}

fn engines(manifest: &Manifest) -> Result<(Vec<Engine>, Option<String>)> {
    let mut out = Vec::new();
    let tract = onnx::load_engine(manifest, EngineKind::Tract)
        .and_then(|e| OnnxPolicy::new(manifest, e))
        .map_err(BadInput)?;
    out.push(Engine {
        kind: EngineKind::Tract,
        policy: tract,
    });
    let missing = if onnx::onnxruntime_library().is_some() {
        let ort = onnx::load_engine(manifest, EngineKind::OnnxRuntime)
            .and_then(|e| OnnxPolicy::new(manifest, e))
            .map_err(|e| BadInput(format!("onnxruntime: {e}")))?;
        out.push(Engine {
            kind: EngineKind::OnnxRuntime,
            policy: ort,
        });
        None
    } else {
        Some(
            "onnxruntime: not available (set ORT_DYLIB_PATH to libonnxruntime.so; see the README)"
                .to_string(),
        )
    };
    Ok((out, missing))
}

fn print_contract(m: &Manifest, feeds: &[Input]) {
    println!("model     {}", m.model.display());
    let how = if m.source.is_some() {
        "declared in policy.toml"
    } else {
        "a bare .onnx: the current contract, inputs matched by name"
    };
    println!(
        "contract  {} (history K = {}; {how})",
        m.contract, m.history_k
    );
    println!(
        "inputs    (all {}, batch B any, frames oldest first)",
        contract::DTYPE
    );
    for &f in feeds {
        let onnx_name = m.onnx_name(f);
        let dims: Vec<String> = f.dims(m.history_k).iter().map(|d| d.to_string()).collect();
        println!(
            "  {:<12} <- contract `{}` [B, {}]",
            format!("{onnx_name:?}"),
            f.name(),
            dims.join(", ")
        );
    }
    let unused: Vec<&str> = Input::ALL
        .iter()
        .filter(|i| !feeds.contains(i))
        .map(|i| i.name())
        .collect();
    if !unused.is_empty() {
        println!("  not taken: {}", unused.join(", "));
    }
    let knows_route = feeds.iter().any(|f| f.knows_route());
    println!(
        "output    {:?} {} [B, {}] (throttle, brake, steer){}",
        m.action_output.as_deref().unwrap_or(contract::ACTION),
        contract::DTYPE,
        contract::ACTION_WIDTH,
        if knows_route {
            ""
        } else {
            "; takes neither route nor command: route-blind"
        }
    );
}

/// Real observations: the expert drives a route of `town`, one kept every 10 steps.
fn observations(
    ctx: &Context,
    town: &str,
    inputs: Inputs,
    k: usize,
    n: usize,
) -> Result<Vec<Observation>> {
    let mut env = super::bench_eval::env_on_route(ctx, town, 400.0, 6.0, inputs, k)?;
    let mut expert = Expert::new(ExpertConfig::default(), &VehicleSpec::default());
    let mut kept = Vec::with_capacity(n);
    for step in 0..10 * n {
        let action = expert.act(&[env.observation()])?[0];
        env.step(&action);
        if step % 10 == 9 {
            kept.push(env.observation().clone());
        }
    }
    Ok(kept)
}

pub(super) fn max_abs_diff(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| (0..3).map(move |i| (x[i] as f64 - y[i] as f64).abs()))
        .fold(0.0, f64::max)
}

fn check(ctx: &Context, args: &CheckArgs) -> Result<ExitCode> {
    let manifest = manifest_of(&args.model)?;
    let (mut engines, missing) = engines(&manifest)?;
    let feeds = engines[0].policy.feeds().to_vec();
    let k = manifest.history_k;
    print_contract(&manifest, &feeds);
    // Bind the reference cases before any driving: a wrong file is exit 2 at once.
    let cases = match args.expect.as_deref() {
        Some(expect) => Some(bind_cases(&manifest, &feeds, &args.cases, expect)?),
        None if !args.cases.is_empty() => {
            return Err(BadInput("--case needs --expect action=FILE.npy".into()).into());
        }
        None => None,
    };
    let obs = observations(
        ctx,
        &args.town,
        Inputs::of(&feeds),
        k,
        args.observations.max(1),
    )?;
    println!(
        "\nreal observations: {} from {} (the expert drives, one every 10 steps)",
        obs.len(),
        args.town
    );
    if let Some(dir) = &args.save_inputs {
        save_inputs(dir, &manifest, &feeds, &obs)?;
    }
    let mut fails = Vec::new();
    let mut actions: Vec<Vec<[f32; 3]>> = Vec::new();
    println!(
        "{:<14} {:>12} {:>12}   action on observation 1 (throttle, brake, steer)",
        "engine", "median ms", "p90 ms"
    );
    for e in &mut engines {
        let mut these = Vec::with_capacity(obs.len());
        for o in &obs {
            match e.policy.act(&[o]) {
                Ok(a) => these.push([a[0].throttle, a[0].brake, a[0].steer]),
                Err(err) => {
                    fails.push(format!("{}: on a real observation: {err}", e.kind.as_str()));
                    break;
                }
            }
        }
        let ms = latency_ms(&mut e.policy, &obs, args.calls.max(1));
        let first = these.first().map_or("failed".into(), |a| {
            format!("{:.4}, {:.4}, {:+.4}", a[0], a[1], a[2])
        });
        println!(
            "{:<14} {:>12.3} {:>12.3}   {first}",
            e.kind.as_str(),
            ms.0,
            ms.1
        );
        actions.push(these);
    }
    match &missing {
        Some(why) => println!("{why}: engine agreement not checked"),
        None if actions.len() == 2 && actions[0].len() == actions[1].len() => {
            let d = max_abs_diff(&actions[0], &actions[1]);
            let ok = d <= args.atol;
            println!(
                "max |tract - onnxruntime| over {} observations: {d:.3e} (atol {:.0e}): {}",
                obs.len(),
                args.atol,
                if ok { "agree" } else { "DISAGREE" }
            );
            if !ok {
                fails.push(format!(
                    "the engines differ by {d:.3e} > atol {:.0e}",
                    args.atol
                ));
            }
        }
        None => {}
    }
    if let Some(cases) = &cases {
        println!("\nreference cases: {} rows", cases.rows.len());
        for e in &mut engines {
            let got: Result<Vec<[f32; 3]>, String> = cases
                .rows
                .iter()
                .map(|row| {
                    let values: Vec<&[f32]> = row.iter().map(Vec::as_slice).collect();
                    e.policy
                        .act_on(&values)
                        .map(|a| [a.throttle, a.brake, a.steer])
                        .map_err(|err| err.to_string())
                })
                .collect();
            let name = e.kind.as_str();
            match got {
                Ok(got) => {
                    let d = max_abs_diff(&got, &cases.expected);
                    let ok = d <= args.atol;
                    println!(
                        "  {name:<12} max |engine - expected| {d:.3e} (atol {:.0e}): {}",
                        args.atol,
                        if ok { "reproduced" } else { "DIFFERS" }
                    );
                    if !ok {
                        fails.push(format!(
                            "{name} differs from the expected action by {d:.3e}"
                        ));
                    }
                }
                Err(err) => {
                    println!("  {name:<12} failed: {err}");
                    fails.push(format!("{name} on the reference cases: {err}"));
                }
            }
        }
    }
    if fails.is_empty() {
        println!(
            "\nverdict: fits the contract{} (exit 0)",
            if cases.is_some() {
                " and reproduces the reference cases"
            } else {
                ""
            }
        );
        Ok(ExitCode::SUCCESS)
    } else {
        println!("\nverdict: FAILS (exit 1)");
        for f in &fails {
            println!("  {f}");
        }
        Ok(ExitCode::from(1))
    }
}

/// Median and 90th-percentile ms per call at batch 1, cycling through `obs` after a
/// warm-up (first calls allocate).
fn latency_ms(p: &mut OnnxPolicy, obs: &[Observation], calls: usize) -> (f64, f64) {
    let mut times = Vec::with_capacity(calls);
    for i in 0..calls + 3 {
        let o = &obs[i % obs.len()];
        let t = Instant::now();
        let _ = std::hint::black_box(p.act(&[o]));
        if i >= 3 {
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    times.sort_by(f64::total_cmp);
    (
        times[times.len() / 2],
        times[(times.len() * 9 / 10).min(times.len() - 1)],
    )
}

/// Reference cases split into rows: per row, one `[K, ...]` tensor per model input.
struct Cases {
    rows: Vec<Vec<Vec<f32>>>,
    expected: Vec<[f32; 3]>,
}

fn bind_cases(m: &Manifest, feeds: &[Input], given: &[String], expect: &str) -> Result<Cases> {
    let bad = |s: String| anyhow::Error::from(BadInput(s));
    let mut arrays: Vec<Option<(String, npy::Array)>> = vec![None; feeds.len()];
    for spec in given {
        let (name, file) = spec
            .split_once('=')
            .ok_or_else(|| bad(format!("--case {spec}: expected NAME=FILE.npy")))?;
        let ix = feeds
            .iter()
            .position(|&f| m.onnx_name(f) == name || f.name() == name)
            .ok_or_else(|| {
                let names: Vec<&str> = feeds.iter().map(|&f| m.onnx_name(f)).collect();
                bad(format!(
                    "--case {name}=...: the model has no input {name:?} (its inputs: {})",
                    names.join(", ")
                ))
            })?;
        if arrays[ix].is_some() {
            return Err(bad(format!("--case {name}: given twice")));
        }
        arrays[ix] = Some((file.to_string(), npy::read(Path::new(file)).map_err(&bad)?));
    }
    let mut batch = None;
    let mut per_input = Vec::new();
    for (f, a) in feeds.iter().zip(arrays) {
        let Some((file, a)) = a else {
            return Err(bad(format!(
                "no --case for model input {:?} (contract `{}`)",
                m.onnx_name(*f),
                f.name()
            )));
        };
        let dims = f.dims(m.history_k);
        if a.shape.len() != dims.len() + 1 || a.shape[1..] != dims[..] {
            return Err(bad(format!(
                "{file}: shape {:?}; input `{}` expects [B, {}]",
                a.shape,
                f.name(),
                dims.iter()
                    .map(|d| d.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        match batch {
            None => batch = Some(a.shape[0]),
            Some(b) if b != a.shape[0] => {
                return Err(bad(format!(
                    "{file}: batch {} differs from the other cases' {b}",
                    a.shape[0]
                )));
            }
            Some(_) => {}
        }
        per_input.push(a);
    }
    let b = batch.unwrap_or(0);
    let (key, file) = expect
        .split_once('=')
        .ok_or_else(|| bad(format!("--expect {expect}: expected action=FILE.npy")))?;
    if key != contract::ACTION {
        return Err(bad(format!(
            "--expect {key}=...: the contract has one output, `action`"
        )));
    }
    let e = npy::read(Path::new(file)).map_err(&bad)?;
    if e.shape != [b, contract::ACTION_WIDTH] {
        return Err(bad(format!(
            "{file}: shape {:?}; expected [{b}, 3] (one action per case row)",
            e.shape
        )));
    }
    let rows = (0..b)
        .map(|r| {
            per_input
                .iter()
                .map(|a| {
                    let n = a.data.len() / b;
                    a.data[r * n..(r + 1) * n].to_vec()
                })
                .collect()
        })
        .collect();
    let expected = e.data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    Ok(Cases { rows, expected })
}

fn save_inputs(dir: &Path, m: &Manifest, feeds: &[Input], obs: &[Observation]) -> Result<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| BadInput(format!("{}: cannot create: {e}", dir.display())))?;
    for &f in feeds {
        let mut shape = vec![obs.len()];
        shape.extend(f.dims(m.history_k));
        let data: Vec<f32> = obs
            .iter()
            .flat_map(|o| o.input(f).iter().copied())
            .collect();
        let name = m.onnx_name(f);
        let path = dir.join(format!("{name}.npy"));
        bench_core::fsutil::write(&path, &npy::to_bytes(&npy::Array { shape, data }))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
