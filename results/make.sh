#!/bin/sh
# Re-make the reference runs under results/ (from the repository root, after
# `cargo build --release`): `sh results/make.sh [RUN...]`, where RUN is a directory name
# below (default: all). CARLA runs need the town maps in $CARLA_MAPS (default
# ../shared/carla-maps: a CARLA install's CarlaUE4/Content/Carla/Maps/OpenDrive/ or the
# carla-simulator/carla repository's maps). Each run replaces its directory and appends
# its row to results/leaderboard.csv. Networks run on tract's exact kernels, so the bytes
# do not depend on the CPU that makes them (docs/evaluation.md, "Across machines").
set -eu
bin=${ROADTEST:-target/release/roadtest}
maps=${CARLA_MAPS:-../shared/carla-maps}
jobs=${JOBS:-2}
all="recovery-expert in-distribution-expert unseen-town-expert unseen-town-carla-expert free-drive-expert
recovery-bundled in-distribution-bundled unseen-town-bundled unseen-town-carla-bundled free-drive-bundled
recovery-bundled-v1 in-distribution-bundled-v1 unseen-town-bundled-v1 unseen-town-carla-bundled-v1 free-drive-bundled-v1
nocrash-regular-expert nocrash-dense-expert nocrash-regular-unseen-expert nocrash-dense-unseen-expert
nocrash-regular-bundled nocrash-dense-bundled nocrash-regular-unseen-bundled nocrash-dense-unseen-bundled
nocrash-regular-bundled-v1 nocrash-dense-bundled-v1 nocrash-regular-unseen-bundled-v1 nocrash-dense-unseen-bundled-v1
recovery-paper in-distribution-paper unseen-town-paper unseen-town-carla-paper free-drive-paper
lane-pool/noise-0.1 lane-pool/noise-0.2 lane-pool/noise-0.3 lane-pool/lag-4 ci-bundled"
for run in ${*:-$all}; do
  degrade=""
  case $run in
    # The bundled policy degraded on purpose: the pool the CI lane is cut from
    # (scenarios/protocols/ci.toml, by `roadtest lane`).
    lane-pool/noise-*) policy=bundled; protocol=recovery; degrade="steer_noise_std=${run#lane-pool/noise-},seed=1" ;;
    lane-pool/lag-*) policy=bundled; protocol=recovery; degrade="lag_steps=${run#lane-pool/lag-}" ;;
    *-bundled-v1) policy=bundled-v1; protocol=${run%-bundled-v1} ;;
    *-bundled) policy=bundled; protocol=${run%-bundled} ;;
    *-expert) policy=expert; protocol=${run%-expert} ;;
    *-paper) policy=policies/paper/policy.toml; protocol=${run%-paper} ;;
    *-seed) echo "note: $run is now ${run%-seed}-paper (the old name works for this version)" >&2
            run=${run%-seed}-paper; policy=policies/paper/policy.toml; protocol=${run%-paper} ;;
    *) echo "unknown run $run" >&2; exit 2 ;;
  esac
  extra=""
  case $protocol in
    unseen-town-carla) protocol=unseen-town-maps; extra="--maps-dir $maps" ;;
  esac
  rm -rf "results/$run"
  if [ -n "$degrade" ]; then
    # Not a policy anyone ranks: no leaderboard row, no CARLA file.
    "$bin" evaluate --protocol "$protocol" --policy "$policy" --jobs "$jobs" --kernels exact \
      --degrade "$degrade" --out "results/$run"
    rm -f "results/$run"/*.png "results/$run"/*.svg
    continue
  fi
  # shellcheck disable=SC2086
  "$bin" evaluate --protocol "$protocol" --policy "$policy" --jobs "$jobs" --kernels exact $extra \
    --out "results/$run" --leaderboard results/leaderboard.csv \
    --carla-json "results/$run/carla.json"
done
