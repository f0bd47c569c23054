//! `roadtest bench train`: training throughput (windows/s, forward + backward + Adam) of
//! the committed configurations on synthetic recordings, each against the same model fed
//! independent windows (run 1: every window encodes its five frames) in the same run;
//! with `--dataset`, also the real path on a collection (loading, batch building from its
//! recordings, the step), next to the synthetic figure.

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use bench_core::contract::Command;
use training::batch::{self, Dataset, Recording, Sampler};
use training::batch::{BEV_PX, RGB_PX};
use training::burn::optim::AdamConfig;
use training::burn::tensor::Device;
use training::config::TrainConfig;
use training::holdout::WindowRef;
use training::model::Model;
use training::train;
use training::windows::{Direction, Window};

use crate::cli::BadInput;

fn synthetic(recordings: usize, frames: usize) -> Dataset {
    let mut state = 0x9E37_79B9u32;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        state
    };
    let recs = (0..recordings)
        .map(|_| Recording {
            frames,
            rgb: (0..frames * RGB_PX * RGB_PX * 3)
                .map(|_| next() as u8)
                .collect(),
            lidar: (0..frames * BEV_PX * BEV_PX)
                .map(|_| (next() % 100) as f32 / 100.0)
                .collect(),
            telemetry: (0..frames * 5)
                .map(|_| (next() % 100) as f32 / 100.0)
                .collect(),
            waypoints: (0..frames * 75)
                .map(|_| (next() % 100) as f32 / 100.0)
                .collect(),
            route: (0..frames * 75)
                .map(|_| (next() % 100) as f32 / 100.0)
                .collect(),
            command: (0..frames)
                .flat_map(|_| Command::ALL[(next() % 4) as usize].one_hot())
                .collect(),
            actions: (0..frames * 3)
                .map(|_| (next() % 100) as f32 / 100.0)
                .collect(),
            directions: vec![Direction::Straight; frames],
        })
        .collect();
    Dataset {
        dir: "synthetic".into(),
        rows: vec![],
        recordings: recs,
    }
}

/// Median windows/s over `steps` timed steps (after one warm-up step), and the median
/// share of a step spent building its batch.
fn windows_per_s(
    c: &TrainConfig,
    ds: &Dataset,
    windows: &[WindowRef],
    batch_n: usize,
    run: usize,
    steps: usize,
) -> (f64, f64) {
    let device = Device::default().autodiff();
    device.seed(1);
    let mut model = Model::new(&c.model, &device);
    let mut optim = AdamConfig::new().init();
    let mut sampler = Sampler::new(windows, run, 1);
    let (mut rates, mut build_shares) = (Vec::new(), Vec::new());
    for i in 0..=steps {
        let t = Instant::now();
        let ws = sampler.next_batch(batch_n);
        let b = batch::build(ds, &ws, c.images());
        let built_s = t.elapsed().as_secs_f64();
        (model, _) = train::step(model, &mut optim, &b, c.train.learning_rate, &device);
        if i > 0 {
            let total_s = t.elapsed().as_secs_f64();
            rates.push(batch_n as f64 / total_s);
            build_shares.push(built_s / total_s);
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    (median(rates), median(build_shares))
}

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
    let prepared = train::prepare(c, dir).map_err(BadInput)?;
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
    let windows: Vec<WindowRef> = (0..4)
        .flat_map(|r| {
            (4..300).map(move |end| WindowRef {
                recording: r,
                window: Window {
                    end,
                    direction: Direction::Straight,
                },
            })
        })
        .collect();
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
