//! `roadtest policy split POLICY.toml`: write a roadtest-exported policy also as a
//! per-frame encoder and a temporal head (`encoder.onnx`, `head.onnx` beside the model),
//! check on a real drive that the split form acts as the single graph does, then declare
//! it in the manifest's `[split]`, which `evaluate` then runs (encoding one new frame per
//! step instead of K). Exit 0: written and equal; 1: the forms differ (nothing declared);
//! 2: the policy cannot be split.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use bench_core::episode::expert::{Expert, ExpertConfig};
use bench_core::episode::policy::{Observation, Policy};
use bench_core::world::sim::VehicleSpec;
use clap::Args;
use policies::onnx::{self, EngineKind, Manifest, OnnxPolicy, SplitFiles, SplitPolicy};

use crate::cli::{BadInput, Context};

#[derive(Args)]
pub struct SplitArgs {
    /// The policy.toml of a policy roadtest exported.
    manifest: PathBuf,
    /// Largest |single - split| allowed on the drive.
    #[arg(long, default_value_t = 1e-5)]
    atol: f64,
    /// The built-in town (or OpenDRIVE file) driven for the check.
    #[arg(long, default_value = "town-a")]
    town: String,
    /// Consecutive steps of the check drive (the safety driver intervenes halfway, so
    /// the kept encodings restart once).
    #[arg(long, default_value_t = 120)]
    steps: usize,
}

/// The consecutive observations of an expert drive, with one intervention halfway.
fn drive(ctx: &Context, town: &str, p: &dyn Policy, steps: usize) -> Result<Vec<Observation>> {
    let mut env =
        crate::cli::bench::eval::env_on_route(ctx, town, 400.0, 6.0, p.inputs(), p.history_k())?;
    let mut expert = Expert::new(ExpertConfig::default(), &VehicleSpec::default());
    let mut seen = vec![env.observation().clone()];
    for step in 0..steps {
        let action = expert.act(&[env.observation()])?[0];
        env.step(&action);
        if step == steps / 2 {
            env.intervene_on_route();
        }
        seen.push(env.observation().clone());
    }
    Ok(seen)
}

/// Actions over `obs` in order, and the seconds they took.
fn actions(p: &mut dyn Policy, obs: &[Observation]) -> Result<(Vec<[f32; 3]>, f64)> {
    let t = Instant::now();
    let mut out = Vec::with_capacity(obs.len());
    for o in obs {
        let a = p.act(&[o])?[0];
        out.push([a.throttle, a.brake, a.steer]);
    }
    Ok((out, t.elapsed().as_secs_f64()))
}

const SECTION: &str = "\n# Written by `roadtest policy split`: the same policy as a per-frame encoder and a\n# temporal head; evaluate runs this form (`--single-graph` runs policy.onnx).\n[split]\nencoder = \"encoder.onnx\"\nhead = \"head.onnx\"\n";

/// Cut the manifest's single graph and write `encoder.onnx` and `head.onnx` beside
/// `path`.
fn write_graphs(path: &Path, manifest: &Manifest) -> Result<SplitFiles> {
    let single_bytes = bench_core::fsutil::read(&manifest.model)
        .map_err(|e| BadInput(format!("{}: cannot read: {e}", manifest.model.display())))?;
    let graphs = training::graph_cut::cut(&single_bytes)
        .map_err(|e| BadInput(format!("{}: {e}", manifest.model.display())))?;
    if graphs.history_k != manifest.history_k {
        return Err(BadInput(format!(
            "{}: the graph takes K = {} frames but policy.history_k is {}",
            manifest.model.display(),
            graphs.history_k,
            manifest.history_k
        ))
        .into());
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let files = SplitFiles {
        encoder: dir.join("encoder.onnx"),
        head: dir.join("head.onnx"),
    };
    bench_core::fsutil::write(&files.encoder, &graphs.encoder)?;
    bench_core::fsutil::write(&files.head, &graphs.head)?;
    println!(
        "wrote {} ({} bytes) and {} ({} bytes): encodings of width {}, K = {}",
        files.encoder.display(),
        graphs.encoder.len(),
        files.head.display(),
        graphs.head.len(),
        graphs.width,
        graphs.history_k
    );
    Ok(files)
}

pub fn split(ctx: &Context, args: &SplitArgs) -> Result<ExitCode> {
    let path = &args.manifest;
    if path.extension().is_none_or(|x| x != "toml") {
        return Err(BadInput(format!(
            "{}: give the policy's policy.toml (the split graphs are declared in it)",
            path.display()
        ))
        .into());
    }
    let manifest = Manifest::from_file(path)?;
    let files = write_graphs(path, &manifest)?;

    let single_manifest = manifest.single_graph();
    let mut single = OnnxPolicy::new(
        &single_manifest,
        onnx::load_engine(&single_manifest, EngineKind::Tract)?,
    )?;
    let split_manifest = Manifest {
        split: Some(files),
        ..single_manifest
    };
    let mut split = SplitPolicy::load(&split_manifest, EngineKind::Tract)?;
    let obs = drive(ctx, &args.town, &single, args.steps.max(2))?;
    let (a, single_s) = actions(&mut single, &obs)?;
    let (b, split_s) = actions(&mut split, &obs)?;
    let d = policies::check::max_abs_diff(&a, &b);
    let n = obs.len() as f64;
    println!(
        "check drive: {} consecutive observations on {} (one intervention), tract",
        obs.len(),
        args.town
    );
    println!(
        "  single graph {:.3} ms/step, split {:.3} ms/step ({:.2}x)",
        1e3 * single_s / n,
        1e3 * split_s / n,
        single_s / split_s
    );
    let ok = d <= args.atol;
    println!(
        "  max |single - split| {d:.3e} (atol {:.0e}): {}",
        args.atol,
        if ok { "equal" } else { "DIFFER" }
    );
    if !ok {
        println!("the split form is not declared (exit 1)");
        return Ok(ExitCode::from(1));
    }
    let text = bench_core::fsutil::read_to_string(path)?;
    if text.contains("[split]") {
        println!("{}: [split] already declared", path.display());
    } else {
        bench_core::fsutil::write(path, format!("{}\n{SECTION}", text.trim_end()).as_bytes())?;
        println!("{}: [split] declared", path.display());
    }
    Ok(ExitCode::SUCCESS)
}
