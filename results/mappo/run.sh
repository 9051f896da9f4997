#!/bin/bash
# Evidence runs for MAPPO (see README.md). Skips finished runs. EFTB: the release binary.
EFTB=${EFTB:-target/release/eftb}
cd "$(dirname "$0")/../.."
export RAYON_NUM_THREADS=1
for s in 0 1 2 3 4; do
  d=results/mappo/spread_300k/seed$s
  if [ ! -f $d/eval.csv ]; then
    mkdir -p $d
    $EFTB train --algo mappo --env mpe/simple_spread --frames 300000 --seed $s --out $d > $d/train.log 2>&1
    $EFTB eval --checkpoint $d/checkpoint.json --env mpe/simple_spread --method policy --seeds 100 --out $d/eval.csv > $d/eval.log 2>&1
  fi
done
for n in 1 3; do
  for s in 0 1 2; do
    d=results/mappo/ring_n${n}/seed$s
    if [ ! -f $d/eval.csv ]; then
      mkdir -p $d
      $EFTB train --algo mappo --env driving/ring --groups $n --steps 300 --episodes 40 --config n_envs=8 --seed $s --out $d > $d/train.log 2>&1
      $EFTB eval --checkpoint $d/checkpoint.json --env driving/ring --method policy --steps 300 --seeds 10 --out $d/eval.csv > $d/eval.log 2>&1
    fi
  done
done
