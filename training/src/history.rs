//! The training history, `metrics.csv`: one row per evaluation, written with every
//! checkpoint and read back to resume a run or redraw its curve.

/// One row of `metrics.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct HistoryRow {
    /// Step.
    pub step: usize,
    /// Epoch.
    pub epoch: u64,
    /// Mean training loss since the last row.
    pub train_loss: f64,
    /// Validation loss.
    pub val_loss: f64,
    /// Validation MAE of throttle, brake, steer.
    pub val_mae: [f64; 3],
    /// Seconds since the start.
    pub elapsed_s: f64,
    /// Training throughput.
    pub windows_per_s: f64,
}

/// The columns of `metrics.csv`.
pub const HISTORY_COLUMNS: &str = "step,epoch,train_loss,val_loss,val_mae_throttle,val_mae_brake,val_mae_steer,elapsed_s,windows_per_s";

/// A `metrics.csv` row, as written.
#[derive(serde::Serialize, serde::Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct MetricsRow {
    step: usize,
    epoch: u64,
    #[serde(serialize_with = "fixed6")]
    train_loss: f64,
    #[serde(serialize_with = "fixed6")]
    val_loss: f64,
    #[serde(serialize_with = "fixed6")]
    val_mae_throttle: f64,
    #[serde(serialize_with = "fixed6")]
    val_mae_brake: f64,
    #[serde(serialize_with = "fixed6")]
    val_mae_steer: f64,
    #[serde(serialize_with = "fixed1")]
    elapsed_s: f64,
    #[serde(serialize_with = "fixed1")]
    windows_per_s: f64,
}

/// `metrics.csv`.
pub fn history_csv(rows: &[HistoryRow]) -> String {
    let rows = rows.iter().map(|r| MetricsRow {
        step: r.step,
        epoch: r.epoch,
        train_loss: r.train_loss,
        val_loss: r.val_loss,
        val_mae_throttle: r.val_mae[0],
        val_mae_brake: r.val_mae[1],
        val_mae_steer: r.val_mae[2],
        elapsed_s: r.elapsed_s,
        windows_per_s: r.windows_per_s,
    });
    bench_core::eval::run::record::csv_text(rows, MetricsRow::default())
}

/// The rows of a `metrics.csv` (`origin` names it in errors): what redraws a policy
/// folder's curve without training again.
pub fn parse_history_csv(
    text: &str,
    origin: &str,
) -> Result<Vec<HistoryRow>, crate::error::DataError> {
    use crate::error::DataError;
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    reader
        .deserialize::<MetricsRow>()
        .enumerate()
        .map(|(k, row)| {
            let r = row.map_err(|e| {
                let column = match e.kind() {
                    csv::ErrorKind::Deserialize { err, .. } => err.field(),
                    _ => None,
                }
                .and_then(|i| HISTORY_COLUMNS.split(',').nth(i as usize));
                match column {
                    Some(c) => DataError::format(
                        origin,
                        format!("row {}: column `{c}`: expected a number", k + 1),
                    ),
                    None => DataError::format(origin, format!("row {}: {e}", k + 1)),
                }
            })?;
            Ok(HistoryRow {
                step: r.step,
                epoch: r.epoch,
                train_loss: r.train_loss,
                val_loss: r.val_loss,
                val_mae: [r.val_mae_throttle, r.val_mae_brake, r.val_mae_steer],
                elapsed_s: r.elapsed_s,
                windows_per_s: r.windows_per_s,
            })
        })
        .collect()
}

/// `{:.6}`, as `metrics.csv` has always written it (NaN stays `NaN`).
pub(crate) fn fixed6<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&format!("{v:.6}"))
}

fn fixed1<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&format!("{v:.1}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_csv_reads_back_what_it_wrote_and_names_a_bad_row() {
        let rows = vec![HistoryRow {
            step: 50,
            epoch: 0,
            train_loss: 0.107010,
            val_loss: 0.074947,
            val_mae: [0.189809, 0.038845, 0.142893],
            elapsed_s: 172.6,
            windows_per_s: 118.5,
        }];
        let text = history_csv(&rows);
        let back = parse_history_csv(&text, "m.csv").unwrap();
        assert_eq!(history_csv(&back), text);
        let bad = text.replace("0.074947", "lots");
        let e = parse_history_csv(&bad, "m.csv").unwrap_err().to_string();
        assert!(e.contains("m.csv: row 1") && e.contains("val_loss"), "{e}");
    }
}
