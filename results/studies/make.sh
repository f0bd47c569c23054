#!/usr/bin/env bash
# Copy a study's small files from its folder (default runs/studies/NAME) into
# results/studies/NAME — the study file, the perturbed protocols, and per finished cell
# its marker, training config, model card and every evaluation's episodes, summary and
# provenance (no collections, checkpoints or weights) — then write the report from those
# copies, so the committed report is re-derivable from committed files:
#
#   results/studies/make.sh coverage-quick
#   roadtest study report coverage-quick --out results/studies/coverage-quick
set -euo pipefail
name=$1
src=${2:-runs/studies/$name}
dst=results/studies/$name
bin=${ROADTEST:-target/release/roadtest}
mkdir -p "$dst"
cp "$src/study.toml" "$dst/study.toml"
if [ -d "$src/protocols" ]; then
    mkdir -p "$dst/protocols" && cp "$src"/protocols/*.toml "$dst/protocols/"
fi
for cell in "$src"/cells/*/; do
    [ -f "$cell/cell.toml" ] || continue
    out="$dst/cells/$(basename "$cell")"
    mkdir -p "$out"
    cp "$cell/cell.toml" "$cell/train.toml" "$out/"
    cp "$cell/policy/model_card.md" "$cell/policy/metrics.csv" "$out/" 2>/dev/null || true
    for run in "$cell"/eval/*/; do
        r="$out/eval/$(basename "$run")"
        mkdir -p "$r"
        cp "$run/episodes.csv" "$run/summary.csv" "$run/run.toml" "$r/"
    done
done
"$bin" study report "$dst/study.toml" --out "$dst"
