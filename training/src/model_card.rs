//! What a training run reports: the paper's offline metrics over the validation split
//! and the model card.

use crate::batch::Dataset;
use crate::holdout::WindowRef;
use crate::offline::{self, Act};
use crate::train::TrainedRun;
use crate::windows::Direction;

/// The paper's offline metrics. Set-level ones (MAE, turn P/R/F1, per-direction MSE, R^2)
/// pool every validation window; sequence ones (onset delay, lagged error, smoothness) are
/// computed per recording on its validation windows in time order, then averaged.
pub struct OfflineReport {
    /// Validation windows measured.
    pub windows: usize,
    /// Mean absolute error of throttle, brake, steer.
    pub mae: [f64; 3],
    /// Turn detection (|steer| > 0.1): precision, recall, F1.
    pub turn: (f64, f64, f64),
    /// Mean frames between the expert's and the policy's turn onsets.
    pub onset_delay_frames: f64,
    /// Error against the expert's action 1, 2 and 3 frames later, per control.
    pub lagged: [[f64; 3]; 3],
    /// Mean absolute frame-to-frame change of the policy's actions, per control.
    pub smoothness: [f64; 3],
    /// The same of the expert's actions.
    pub expert_smoothness: [f64; 3],
    /// MSE over all controls by target direction: left, straight, right.
    pub per_direction_mse: [f64; 3],
    /// Dataset-level R^2 per control.
    pub r2: [f64; 3],
}

fn mean_of(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// The offline metrics of predictions `pred` on validation windows `val`.
pub fn offline_report(ds: &Dataset, val: &[WindowRef], pred: &[Act]) -> OfflineReport {
    let target: Vec<Act> = val.iter().map(|w| ds.target(w)).collect();
    let mut seqs: Vec<(Vec<Act>, Vec<Act>)> = Vec::new();
    for (i, w) in val.iter().enumerate() {
        if i == 0 || val[i - 1].recording != w.recording {
            seqs.push((vec![], vec![]));
        }
        let s = seqs.last_mut().expect("pushed");
        s.0.push(pred[i]);
        s.1.push(target[i]);
    }
    type PerChannel = [f64; 3];
    let per_seq = |f: &dyn Fn(&[Act], &[Act]) -> PerChannel| -> PerChannel {
        let v: Vec<[f64; 3]> = seqs.iter().map(|(p, t)| f(p, t)).collect();
        [0, 1, 2].map(|c| mean_of(v.iter().map(|x| x[c])))
    };
    OfflineReport {
        windows: val.len(),
        mae: offline::mae(pred, &target),
        turn: offline::turn_detection(pred, &target),
        onset_delay_frames: mean_of(
            seqs.iter()
                .filter_map(|(p, t)| offline::turn_onset_delay(p, t))
                .map(|d| d as f64),
        ),
        lagged: [1, 2, 3].map(|k| per_seq(&|p, t| offline::lagged_error(p, t, k))),
        smoothness: per_seq(&|p, _| offline::smoothness(p)),
        expert_smoothness: per_seq(&|_, t| offline::smoothness(t)),
        per_direction_mse: offline::per_direction_mse(pred, &target),
        r2: offline::r2(pred, &target),
    }
}

impl OfflineReport {
    /// Per-control rows: (metric, [throttle, brake, steer]).
    pub fn per_control(&self) -> Vec<(String, [f64; 3])> {
        let mut rows = vec![("mae".to_string(), self.mae)];
        for (k, l) in self.lagged.iter().enumerate() {
            rows.push((format!("lagged_error_k{}", k + 1), *l));
        }
        rows.push(("smoothness".into(), self.smoothness));
        rows.push(("expert_smoothness".into(), self.expert_smoothness));
        rows.push(("r2_dataset".into(), self.r2));
        rows
    }

    /// Every value as (metric, component, value).
    pub fn long(&self) -> Vec<(String, &'static str, f64)> {
        let mut out = Vec::new();
        for (name, v) in self.per_control() {
            for (c, x) in ["throttle", "brake", "steer"].into_iter().zip(v) {
                out.push((name.clone(), c, x));
            }
        }
        let (p, r, f1) = self.turn;
        out.push(("turn_detection".into(), "precision", p));
        out.push(("turn_detection".into(), "recall", r));
        out.push(("turn_detection".into(), "f1", f1));
        out.push((
            "turn_onset_delay_frames".into(),
            "mean",
            self.onset_delay_frames,
        ));
        for (d, x) in ["left", "straight", "right"]
            .into_iter()
            .zip(self.per_direction_mse)
        {
            out.push(("mse_by_direction".into(), d, x));
        }
        out
    }

    /// `metric,component,value`, one value a row (pandas: `pivot`).
    pub fn csv(&self) -> String {
        #[derive(serde::Serialize, Default)]
        struct Row<'a> {
            metric: &'a str,
            component: &'a str,
            #[serde(serialize_with = "crate::history::fixed6")]
            value: f64,
        }
        let long = self.long();
        let rows = long.iter().map(|(metric, component, value)| Row {
            metric,
            component,
            value: *value,
        });
        let text = bench_core::eval::run::record::csv_text(rows, Row::default());
        format!("# {} validation windows\n{text}", self.windows)
    }
}

fn f4(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.4}")
    } else {
        "-".into()
    }
}
/// Everything a model card says.
pub struct CardInputs<'a> {
    /// The run the card describes.
    pub run: &'a TrainedRun<'a>,
    /// Trainable parameters.
    pub params: usize,
    /// The offline metrics.
    pub report: &'a OfflineReport,
    /// SHA-256 of the exported `policy.onnx`.
    pub onnx_sha256: &'a str,
    /// Max |trainer - engine| of the export check.
    pub parity_max_abs: f64,
    /// Windows the export check ran.
    pub parity_windows: usize,
    /// When the card was written.
    pub created_utc: &'a str,
}

fn direction_mix(ws: &[WindowRef]) -> String {
    let n = ws.len().max(1) as f64;
    let share =
        |d: Direction| 100.0 * ws.iter().filter(|w| w.window.direction == d).count() as f64 / n;
    format!(
        "{} windows: left {:.1} %, straight {:.1} %, right {:.1} %",
        ws.len(),
        share(Direction::Left),
        share(Direction::Straight),
        share(Direction::Right)
    )
}

/// The model card (Markdown).
pub fn model_card(c: &CardInputs) -> String {
    let p = c.run.prepared;
    let rows: Vec<_> = p.recordings.iter().map(|&i| &p.dataset.rows[i]).collect();
    let mut towns: Vec<&str> = rows.iter().map(|r| r.town.as_str()).collect();
    towns.sort();
    towns.dedup();
    let frames: usize = rows.iter().map(|r| r.frames).sum();
    let maneuvers = |m: &str| rows.iter().filter(|r| r.verified.to_string() == m).count();
    let last = c.run.outcome.history.last();
    let mut s = format!(
        "# Model card: `{name}`\n\n\
         A behavioural-cloning driving policy for roadtest's observation contract\n\
         `{contract}`, trained by `roadtest train --config {cfg}`. Every number below\n\
         was written by that command (closed-loop results: by `roadtest evaluate`).\n\n\
         ## Provenance\n\n\
         | | |\n|---|---|\n\
         | git revision | `{rev}` |\n| created (UTC) | {created} |\n| config | `{cfg}` (seed {seed}) |\n\
         | parameters | {params} |\n| policy.onnx sha256 | `{sha}` |\n\n\
         ## Data\n\n\
         - Dataset `{dataset}`: {nrec} recordings from {towns}, {frames} frames ({minutes:.1} min at 20 Hz).\n\
         - Verified maneuvers of the recordings: left {l}, straight {st}, right {r}.\n\
         - Split `{split:?}`: train {train}; validation {val}.\n\n\
         ## Training\n\n\
         - {steps} steps of batch {batch} (runs of {run} consecutive windows), Adam lr {lr}, the paper's loss\n  \
         (Huber on throttle and brake, squared error on steer); {epochs:.2} epochs.\n\
         - Training time {secs:.0} s on this machine ({wps:.1} windows/s); final train loss {tl:.5},\n  \
         validation loss {vl:.5} (on {evalw} fixed validation windows). Curve: `curve.png`, history: `metrics.csv`.\n\n\
         ## Offline metrics (whole validation split, {vw} windows)\n\n\
         | metric | throttle | brake | steer |\n|---|---|---|---|\n",
        name = c.run.name,
        contract = bench_core::contract::NAME,
        cfg = c.run.config_path.display(),
        rev = c.run.revision,
        created = c.created_utc,
        seed = c.run.cfg.train.seed,
        params = c.params,
        sha = c.onnx_sha256,
        dataset = p.dataset.dir.display(),
        nrec = rows.len(),
        towns = towns.join(", "),
        frames = frames,
        minutes = frames as f64 * 0.05 / 60.0,
        l = maneuvers("Left"),
        st = maneuvers("Straight"),
        r = maneuvers("Right"),
        split = c.run.cfg.data.split,
        train = direction_mix(&p.split.train),
        val = direction_mix(&p.split.val),
        steps = c.run.cfg.train.steps,
        batch = c.run.cfg.train.batch,
        run = c.run.cfg.train.run,
        lr = c.run.cfg.train.learning_rate,
        // Passes over the training windows, not the history's `epoch` (epochs completed):
        // the seed config's 5,344 steps are 10 epochs less 24 windows, which that counts as 9.
        epochs = (c.run.cfg.train.steps * c.run.cfg.train.batch) as f64
            / p.split.train.len().max(1) as f64,
        secs = c.run.outcome.train_seconds,
        wps = c.run.outcome.windows_per_s,
        tl = last.map_or(f64::NAN, |r| r.train_loss),
        vl = last.map_or(f64::NAN, |r| r.val_loss),
        evalw = (c.run.cfg.train.eval_batches * c.run.cfg.train.batch).min(p.split.val.len()),
        vw = c.report.windows,
    );
    s.push_str(&offline_and_export(c));
    s
}
/// The card's sections after the offline metrics' header: the per-control table, turn
/// detection and per-direction error, the export and the config.
fn offline_and_export(c: &CardInputs) -> String {
    let mut out = String::new();
    for (name, v) in c.report.per_control() {
        out.push_str(&format!(
            "| {name} | {} | {} | {} |\n",
            f4(v[0]),
            f4(v[1]),
            f4(v[2])
        ));
    }
    let r = c.report;
    out.push_str(&format!(
        "\nTurn detection (|steer| > 0.1): precision {}, recall {}, F1 {}; mean turn-onset delay\n\
         {} frames. MSE over all controls by target direction: left {}, straight {}, right {}.\n\
         Lagged error, smoothness and onset delay are per recording (its validation windows in\n\
         time order), then averaged; the rest pool all windows. `expert_smoothness` is the same\n\
         measure on the expert's actions.\n\n",
        f4(r.turn.0),
        f4(r.turn.1),
        f4(r.turn.2),
        f4(r.onset_delay_frames),
        f4(r.per_direction_mse[0]),
        f4(r.per_direction_mse[1]),
        f4(r.per_direction_mse[2]),
    ));
    let m = &c.run.cfg.model;
    let inputs: Vec<String> = [
        ("rgb", m.rgb),
        ("lidar", m.lidar),
        ("telemetry", m.telemetry),
        ("waypoints", m.waypoints),
        ("route", m.route),
        ("command", m.command),
    ]
    .iter()
    .filter(|(_, on)| *on)
    .map(|(n, _)| format!("`{n}`"))
    .collect();
    out.push_str(&format!(
        "## Export\n\n\
         ONNX opset 17 written node by node by `training::export`, inputs {}\n\
         (channels-last, batch axis `batch`), output `action` [batch, 3]. Run in the\n\
         evaluation engine (tract) on {} real validation windows at batch 1: max |trainer - engine| =\n\
         {:.2e} (limit 1e-5).\n\n\
         ## Configuration\n\n```toml\n{}```\n",
        inputs.join(", "),
        c.parity_windows,
        c.parity_max_abs,
        c.run.config_text
    ));
    out
}
