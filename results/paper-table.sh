#!/bin/sh
# The paper's Table "Offline validation metrics" beside a roadtest training run's
# validation evaluations, as a markdown table: `sh results/paper-table.sh HISTORY`, where
# HISTORY is a run's metrics.csv or a checkpoint's step_NNNNNN.history.csv (columns step,
# epoch, train_loss, val_loss, val_mae_throttle, val_mae_brake, val_mae_steer, ...);
# `sh results/paper-table.sh HISTORY BATCHES` names the config's eval_batches (default 4,
# training/configs/paper-scale.toml's).
# Like the paper's Table, the epoch-1 row is the epoch's last evaluation and every later
# row the mean of the evaluations within the epoch; `epoch` in the file counts from 0.
# The paper's rows are the paper's numbers (its Table "Offline validation metrics", 50
# validation batches an evaluation); turn F1 and the per-direction MSE come from the
# finished run's offline.csv.
set -eu
if [ $# -lt 1 ] || [ $# -gt 2 ] || [ ! -f "$1" ]; then
  echo "usage: sh results/paper-table.sh RUN/metrics.csv [EVAL_BATCHES] (or a checkpoint's .history.csv)" >&2
  exit 2
fi
h=$1
batches=${2:-4}
head -1 "$h" | grep -q '^step,epoch,train_loss,val_loss,val_mae_throttle,val_mae_brake,val_mae_steer' || {
  echo "$h: not a training history (expected the header step,epoch,train_loss,val_loss,val_mae_throttle,val_mae_brake,val_mae_steer,...)" >&2
  exit 2
}
echo "| | evaluations | val loss | MAE throttle | MAE brake | MAE steer |"
echo "|---|---|---|---|---|---|"
echo "| paper, epoch 1 (its last evaluation) | 50 batches | 1.26e-2 | 0.072 | 0.009 | 0.056 |"
awk -F, -v k="$batches" 'NR > 1 { e = $2 + 1; n[e]++; v[e] += $4; t[e] += $5; b[e] += $6; s[e] += $7;
                  if (!(e in lo)) lo[e] = $1; hi[e] = $1; if (e > m) m = e; if (e == 1) last = $0 }
  END { split(last, a, ",");
        printf "| roadtest, epoch 1 (its last evaluation, step %d) | %d batches | %.2e | %.3f | %.3f | %.3f |\n", a[1], k, a[4], a[5], a[6], a[7];
        for (e = 2; e <= m; e++)
          printf "| roadtest, epoch %d (mean, steps %d-%d) | %d x %d batches | %.2e | %.3f | %.3f | %.3f |\n", e, lo[e], hi[e], n[e], k, v[e] / n[e], t[e] / n[e], b[e] / n[e], s[e] / n[e] }' "$h"
echo "| **paper, epoch 10 (mean of its evaluations; the released policy)** | 50 batches each | **1.53e-3** | **0.017** | **0.017** | **0.013** |"
