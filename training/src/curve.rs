//! The training curve: train and validation loss against step on a labelled log axis,
//! one [`LineChart`] written as PNG and SVG by bench-core's chart module.

use bench_core::viz::{Legend, LineChart, Series, VizError, chart};

use crate::history::HistoryRow;

/// The title `train --export` gives the curve of policy `name`.
pub fn title(name: &str) -> String {
    format!("{name}: training and validation loss")
}

/// The loss curve of `rows`, titled `title`.
pub fn chart(title: &str, rows: &[HistoryRow]) -> LineChart {
    let line = |name: &str, loss: fn(&HistoryRow) -> f64| Series {
        name: name.into(),
        points: rows.iter().map(|r| (r.step as f64, loss(r))).collect(),
        markers: rows.len() < 40,
        ..Series::default()
    };
    let series = vec![
        line("train loss (mean since the last evaluation)", |r| {
            r.train_loss
        }),
        line("validation loss", |r| r.val_loss),
    ];
    let last_step = rows.last().map_or(1.0, |r| r.step as f64).max(1.0);
    LineChart {
        title: title.into(),
        x_label: "optimiser step".into(),
        y_label: "loss (log scale)".into(),
        x_range: 0.0..last_step,
        y_range: LineChart::fit_y(&series, true),
        y_log: true,
        x_log: false,
        series,
        legend: Legend::UpperRight,
        size_px: None,
        note: "the paper's loss: Huber (delta 1) on throttle and brake plus squared error on steer, mean over windows".into(),
    }
}

/// The loss curve as SVG.
pub fn svg(title: &str, rows: &[HistoryRow]) -> Result<String, VizError> {
    chart::svg(&chart(title, rows))
}

/// The loss curve as PNG.
pub fn png(title: &str, rows: &[HistoryRow]) -> Result<Vec<u8>, VizError> {
    chart::png(&chart(title, rows))
}
