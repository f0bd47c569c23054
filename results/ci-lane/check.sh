#!/bin/sh
# How often the CI lane flags a policy: run the lane (scenarios/protocols/ci.toml) with
# the bundled policy degraded by `evaluate --degrade SPEC,seed=K` for each seed K, and
# compare each run with the committed baseline (results/ci-bundled) as CI does. Writes
# one CSV row per run: the seed, B - A in recovery rate, the interval's bounds and
# whether `--max-regression recovery_rate=D` failed, for each D.
#
#   sh results/ci-lane/check.sh SPEC FIRST_SEED LAST_SEED OUT.csv
#   e.g. sh results/ci-lane/check.sh steer_noise_std=0.2 101 120 results/ci-lane/noise-0.2.csv
#
# SPEC "none" runs the policy unchanged (each "seed" is then a plain rerun).
set -eu
bin=${ROADTEST:-target/release/roadtest}
jobs=${JOBS:-2}
spec=$1; first=$2; last=$3; out=$4
tmp=${TMPDIR:-/tmp}/roadtest-lane-check-$$
mkdir -p "$tmp"
echo "spec,seed,diff,lo,hi,flagged_0.05,flagged_0.10,wall_s" > "$out.part"
k=$first
while [ "$k" -le "$last" ]; do
  rm -rf "$tmp/run"
  if [ "$spec" = none ]; then degrade=""; else degrade="--degrade $spec,seed=$k"; fi
  start=$(date +%s)
  # shellcheck disable=SC2086
  "$bin" evaluate --protocol ci --policy bundled --engine tract --kernels exact --jobs "$jobs" $degrade \
    --out "$tmp/run" > "$tmp/eval.log" 2>&1
  wall=$(( $(date +%s) - start ))
  row="$spec,$k"
  first_line=1
  for d in 0.05 0.10; do
    if "$bin" compare results/ci-bundled "$tmp/run" --max-regression "recovery_rate=$d" \
        > /dev/null 2> "$tmp/cmp.log"; then flag=0; else flag=1; fi
    if [ "$first_line" = 1 ]; then
      # "max-regression recovery_rate: B - A = -0.1234, interval bound -0.1800 must be ..."
      diff=$(sed -n 's/.*B - A = \([-+0-9.]*\),.*/\1/p' "$tmp/cmp.log")
      lo=$(sed -n 's/.*interval bound \([-+0-9.]*\) .*/\1/p' "$tmp/cmp.log")
      hi=$("$bin" compare results/ci-bundled "$tmp/run" 2>/dev/null \
        | awk '$1 == "recovery_rate" { gsub(/[\[\],]/, " "); print $6; exit }')
      row="$row,$diff,$lo,$hi"
      first_line=0
    fi
    row="$row,$flag"
  done
  echo "$row,$wall" >> "$out.part"
  k=$((k + 1))
done
mv "$out.part" "$out"
rm -rf "$tmp"
