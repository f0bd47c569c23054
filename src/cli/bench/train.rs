//! `roadtest bench train`: training throughput (windows/s, forward + backward + Adam) of
//! the committed configurations on synthetic recordings, each against the same model fed
//! independent windows (run 1: every window encodes its five frames) in the same run;
//! with `--dataset`, also the real path on a collection (loading, batch building from its
//! recordings, the step), next to the synthetic figure.

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use training::bench::{synthetic, synthetic_windows, windows_per_s};
use training::burn::tensor::Device;
use training::config::TrainConfig;
use training::model::Model;
use training::train;

use crate::cli::BadInput;

/// The `--dataset` row: the same config on real recordings, against the synthetic run-N
/// throughput `shared`.
fn real_data_row(
    c: &TrainConfig,
    dir: &Path,
    batch_n: usize,
    steps: usize,
    shared: f64,
) -> Result<()> {
    let t = Instant::now();
    let prepared = train::prepare(c, dir)?;
    let load_s = t.elapsed().as_secs_f64();
    let (real, build_share) = windows_per_s(
        c,
        &prepared.dataset,
        &prepared.split.train,
        batch_n,
        c.train.run,
        steps,
    );
    println!(
        "{:<22} {:>10} {:>16} {:>14.1} {:>10.2}   real data: {} recordings loaded in {load_s:.1} s, batch building {:.0} % of a step",
        "  on --dataset",
        "",
        "",
        real,
        real / shared,
        prepared.recordings.len(),
        100.0 * build_share
    );
    Ok(())
}

pub fn bench_train(
    configs: &[String],
    batch_n: usize,
    steps: usize,
    run: Option<usize>,
    dataset: Option<&Path>,
) -> Result<ExitCode> {
    let ds = synthetic(4, 300);
    let windows = synthetic_windows(4, 300);
    println!(
        "training throughput, batch {batch_n}, median of {steps} steps, {} threads (synthetic recordings)",
        crate::cli::jobs_or_all_cores(None)
    );
    println!(
        "{:<22} {:>10} {:>16} {:>14} {:>10}",
        "config", "params", "run 1 windows/s", "run windows/s", "x run 1"
    );
    for path in configs {
        let mut c = TrainConfig::from_file(Path::new(path)).map_err(|e| BadInput(e.to_string()))?;
        if let Some(r) = run {
            c.train.run = r.max(1);
        }
        let params = {
            use training::burn::module::Module;
            Model::new(&c.model, &Device::flex()).num_params()
        };
        let (base, _) = windows_per_s(&c, &ds, &windows, batch_n, 1, steps);
        let (shared, _) = windows_per_s(&c, &ds, &windows, batch_n, c.train.run, steps);
        println!(
            "{:<22} {:>10} {:>16.1} {:>14.1} {:>10.2}",
            format!(
                "{} (run {})",
                Path::new(path)
                    .file_name()
                    .map_or(path.clone(), |f| f.to_string_lossy().into_owned()),
                c.train.run
            ),
            params,
            base,
            shared,
            shared / base
        );
        if let Some(dir) = dataset {
            real_data_row(&c, dir, batch_n, steps, shared)?;
        }
    }
    if dataset.is_some() {
        println!("(the --dataset row's ratio is against the synthetic run-N row above it)");
    }
    Ok(ExitCode::SUCCESS)
}
