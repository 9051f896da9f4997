#!/usr/bin/env bash
# The SAC / ISAC / MASAC evidence runs of results/sac/README.md (release binary; one folder per
# run, a finished run is skipped). Usage: results/sac/run.sh [bar|short|all]
set -euo pipefail
cd "$(dirname "$0")/../.."
B=${EFTB:-target/release/eftb}
R=results/sac
what=${1:-all}

run() { # name, then the train arguments
  local name=$1; shift
  local d=$R/runs/$name
  [ -f "$d/eval.csv" ] && return 0
  mkdir -p "$d"
  "$B" train --out "$d" "$@" > "$d/train.log" 2>&1
  "$B" eval --checkpoint "$d/checkpoint.json" --env mpe/simple_spread --method policy \
    --seeds 100 --out "$d/eval.csv" > "$d/eval.log" 2>&1
}

if [ "$what" = bar ] || [ "$what" = all ]; then
  # The BASELINES.md bar: default configuration, 300,000 frames, 100 deterministic episodes.
  for algo in masac sac isac; do
    run bar_${algo}_s0 --algo $algo --env mpe/simple_spread --frames 300000 --seed 0
  done
fi
if [ "$what" = short ] || [ "$what" = all ]; then
  # 20,000 frames: the defaults, and the learning test's initial temperature.
  run masac_20k_s1 --algo masac --env mpe/simple_spread --frames 20000 --seed 1
  run masac_20k_alpha005_s0 --algo masac --env mpe/simple_spread --frames 20000 --seed 0 \
    --config alpha_init=0.05
fi
