#!/usr/bin/env bash
# The MADDPG evidence runs of results/maddpg/README.md (release binary; one folder per run, a
# finished run is skipped). Usage: results/maddpg/run.sh [bar|spread|ring|all]
set -euo pipefail
cd "$(dirname "$0")/../.."
B=target/release/eftb
R=results/maddpg
what=${1:-all}

run() { # name, then the train arguments
  local name=$1; shift
  local d=$R/runs/$name
  [ -f "$d/eval.csv" ] && return 0
  mkdir -p "$d"
  "$B" train --out "$d" "$@" > "$d/train.log" 2>&1
}

evaluate() { # name, env, seeds, extra eval arguments
  local name=$1 env=$2 seeds=$3; shift 3
  local d=$R/runs/$name
  [ -f "$d/eval.csv" ] && return 0
  "$B" eval --checkpoint "$d/checkpoint.json" --env "$env" --method policy --seeds "$seeds" \
    --out "$d/eval.csv" "$@" > "$d/eval.log" 2>&1
}

if [ "$what" = bar ] || [ "$what" = all ]; then
  # The BASELINES.md bar: default configuration, 300,000 frames, 100 deterministic episodes.
  run bar_spread_s0 --algo maddpg --env mpe/simple_spread --frames 300000 --seed 0
  evaluate bar_spread_s0 mpe/simple_spread 100
fi
if [ "$what" = spread ] || [ "$what" = all ]; then
  for s in 1 2 3 4 5; do
    run spread_20k_s$s --algo maddpg --env mpe/simple_spread --frames 20000 --seed $s
    evaluate spread_20k_s$s mpe/simple_spread 100
  done
fi
if [ "$what" = ring ] || [ "$what" = all ]; then
  for n in 1 3; do
    for s in 0 1 2; do
      run ring_n${n}_s$s --algo maddpg --env driving/ring --groups $n --steps 200 --episodes 5 \
        --config learning_starts=200 --seed $s
      evaluate ring_n${n}_s$s driving/ring 5 --steps 200
    done
  done
fi
