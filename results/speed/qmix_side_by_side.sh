#!/usr/bin/env bash
# QMIX on MPE simple_spread (discrete), EFT-Bench and BenchMARL 1.5.2 in one sitting at the same
# hyperparameters as far as BenchMARL has the keys (EFT-Bench's qmix defaults: Q net 64-64 ReLU, lr
# 5e-4, epsilon 1.0 -> 0.05 over 50,000 frames, hard target update every 200 updates, grad-norm 10,
# mixer embed 32, one update per 25-frame episode; BenchMARL: 400 frames per batch from 16 envs,
# then 16 optimiser steps of 800 transitions (EFT-Bench: 32 whole episodes = 800 transitions)).
# Not matchable: EFT-Bench standardises rewards and samples whole episodes; BenchMARL's Adam eps.
# CPU seconds from /usr/bin/time. Needs scripts/setup-benchmarl.sh and a release build.
set -euo pipefail
cd "$(dirname "$0")/../.."
FRAMES=${FRAMES:-6000}
OUT=${OUT:-/tmp/qmix_side_by_side}
VENV=${VENV:-/work/benchmarl-venv}
EFTB=${EFTB:-target/release/eftb}
mkdir -p "$OUT"
/usr/bin/time -f "%e wall %U user %S sys" -o "$OUT/rust.time" \
  "$EFTB" train --algo qmix --env mpe/simple_spread --frames "$FRAMES" --seed 0 --out "$OUT/rust" > "$OUT/rust.log"
/usr/bin/time -f "%e wall %U user %S sys" -o "$OUT/benchmarl.time" \
  "$VENV/bin/python" scripts/benchmarl_compare.py --algo qmix --discrete --frames "$FRAMES" --seed 0 \
  --lr 5e-4 --hidden 64,64 --activation ReLU --batch-size 800 --buffer-size 125000 \
  --hard-target-update 200 --clip-grad-val 10 --frames-per-batch 400 --n-envs 16 --optimizer-steps 16 \
  --eps-init 1.0 --eps-end 0.05 --eps-anneal-frames 50000 --mixing-embed-dim 32 \
  --eval-episodes 10 --out "$OUT/benchmarl.json" > "$OUT/benchmarl.log" 2>&1
for s in rust benchmarl; do echo "$s: $(cat "$OUT/$s.time") for $FRAMES frames"; done
uptime
