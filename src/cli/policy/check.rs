//! `roadtest policy check MODEL`: prints the contract the model declares and what it will
//! receive, runs it on real observations from a built-in town on every engine available,
//! times each, compares the engines with each other and, given reference cases, with those
//! (the decisions are `policies::check`'s). Exit 0: everything fits; 1: a reference case
//! or the engine agreement fails; 2: the model cannot be used (the message names the
//! input) or an argument is wrong.

use std::path::Path;
use std::process::ExitCode;

use anyhow::Result;
use bench_core::contract::Input;
use bench_core::episode::expert::{Expert, ExpertConfig};
use bench_core::episode::policy::{Inputs, Observation, Policy};
use bench_core::world::sim::VehicleSpec;
use policies::check::{self as verdict, bind_cases, case_actions, latency_ms, max_abs_diff};
use policies::npy;
use policies::onnx::Manifest;

use super::CheckArgs;
use crate::cli::{BadInput, Context};

/// Real observations: the expert drives a route of `town`, one kept every 10 steps.
fn observations(
    ctx: &Context,
    town: &str,
    inputs: Inputs,
    k: usize,
    n: usize,
) -> Result<Vec<Observation>> {
    let mut env = crate::cli::bench::eval::env_on_route(ctx, town, 400.0, 6.0, inputs, k)?;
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

pub fn check(ctx: &Context, args: &CheckArgs) -> Result<ExitCode> {
    let manifest = verdict::manifest_of(&args.model)?;
    let (mut engines, missing) = verdict::engines(&manifest)?;
    let feeds = engines[0].policy.feeds().to_vec();
    let k = manifest.history_k;
    print!("{}", verdict::contract_text(&manifest, &feeds));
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
        usize::from(args.observations),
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
    let actions = run_engines(&mut engines, &obs, args.calls as usize, &mut fails);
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
        check_cases(&mut engines, cases, args.atol, &mut fails);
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

/// Every engine on every real observation, timed; prints a row per engine and returns
/// each engine's actions (a failure is recorded in `fails`).
fn run_engines(
    engines: &mut [verdict::Engine],
    obs: &[Observation],
    calls: usize,
    fails: &mut Vec<String>,
) -> Vec<Vec<[f32; 3]>> {
    let mut actions: Vec<Vec<[f32; 3]>> = Vec::new();
    println!(
        "{:<14} {:>12} {:>12}   action on observation 1 (throttle, brake, steer)",
        "engine", "median ms", "p90 ms"
    );
    for e in engines {
        let mut these = Vec::with_capacity(obs.len());
        for o in obs {
            match e.policy.act(&[o]) {
                Ok(a) => these.push([a[0].throttle, a[0].brake, a[0].steer]),
                Err(err) => {
                    fails.push(format!("{}: on a real observation: {err}", e.kind.as_str()));
                    break;
                }
            }
        }
        let ms = latency_ms(&mut e.policy, obs, calls);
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
    actions
}

/// Each engine on the reference cases against the expected action.
fn check_cases(
    engines: &mut [verdict::Engine],
    cases: &verdict::Cases,
    atol: f64,
    fails: &mut Vec<String>,
) {
    println!("\nreference cases: {} rows", cases.rows.len());
    for e in engines {
        let got = case_actions(&mut e.policy, cases);
        let name = e.kind.as_str();
        match got {
            Ok(got) => {
                let d = max_abs_diff(&got, &cases.expected);
                let ok = d <= atol;
                println!(
                    "  {name:<12} max |engine - expected| {d:.3e} (atol {atol:.0e}): {}",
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
