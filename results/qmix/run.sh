#!/usr/bin/env bash
# Evidence runs for qmix (release binary; each run in its own folder, finished ones skipped).
# Usage: results/qmix/run.sh [path/to/eftb]
set -u
B=${1:-target/release/eftb}
R=results/qmix
run() { # dir, train args...
  local d=$1; shift
  [ -f "$d/checkpoint.json" ] && return 0
  mkdir -p "$d"
  "$B" train "$@" --out "$d" > "$d/train.log" 2>&1
}
# MPE simple_spread (N = 3, 25 steps, discrete), default config (EPyMARL qmix.yaml), 5 seeds.
for s in 0 1 2 3 4; do
  d=$R/spread_100k_s$s
  run $d --algo qmix --env mpe/simple_spread --frames 100000 --seed $s
  [ -f $d/eval.csv ] || "$B" eval --checkpoint $d/checkpoint.json --env mpe/simple_spread \
    --method policy --seeds 100 --out $d/eval.csv > $d/eval.log 2>&1
done
# driving/ring, n = 1 and n = 3 groups, 3 seeds, 10 episodes of 300 steps, grid 7 x 3.
RING="--config batch_unit=transitions --config batch_size=128 --config update_interval=25 --config levels=7"
for n in 1 3; do for s in 0 1 2; do
  d=$R/ring_n${n}_s$s
  run $d --algo qmix --env driving/ring --groups $n --episodes 10 --steps 300 --seed $s $RING
  [ -f $d/eval.csv ] || "$B" eval --checkpoint $d/checkpoint.json --env driving/ring \
    --method policy --seeds 10 --steps 300 --out $d/eval.csv > $d/eval.log 2>&1
done; done
