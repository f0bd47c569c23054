//! What `roadtest bench train` measures, without printing: training throughput
//! (windows/s of forward + backward + Adam) on a dataset, and synthetic recordings to
//! measure it on anywhere.

use std::time::Instant;

use bench_core::contract::Command;

use crate::batch::{
    self, BEV_PX, Dataset, RGB_PX, Recording, Sampler, TELEMETRY_FEATURES, WAYPOINT_FEATURES,
};
use crate::config::TrainConfig;
use crate::holdout::WindowRef;
use crate::model::Model;
use crate::train;
use crate::windows::{Direction, Window};
use burn::optim::AdamConfig;
use burn::tensor::Device;

/// `recordings` recordings of `frames` frames of seeded noise in every tensor (the
/// trainer's cost does not depend on the values).
pub fn synthetic(recordings: usize, frames: usize) -> Dataset {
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
            telemetry: (0..frames * TELEMETRY_FEATURES)
                .map(|_| (next() % 100) as f32 / 100.0)
                .collect(),
            waypoints: (0..frames * WAYPOINT_FEATURES)
                .map(|_| (next() % 100) as f32 / 100.0)
                .collect(),
            route: (0..frames * WAYPOINT_FEATURES)
                .map(|_| (next() % 100) as f32 / 100.0)
                .collect(),
            command: (0..frames)
                .flat_map(|_| Command::ALL[(next() % 4) as usize].one_hot())
                .collect(),
            actions: (0..frames * bench_core::contract::ACTION_WIDTH)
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
pub fn windows_per_s(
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

/// Every window of `recordings` synthetic recordings of `frames` frames (the first four
/// frames of each only start windows' histories).
pub fn synthetic_windows(recordings: usize, frames: usize) -> Vec<WindowRef> {
    (0..recordings)
        .flat_map(|r| {
            (4..frames).map(move |end| WindowRef {
                recording: r,
                window: Window {
                    end,
                    direction: Direction::Straight,
                },
            })
        })
        .collect()
}
