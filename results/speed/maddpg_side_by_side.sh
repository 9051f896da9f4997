#!/usr/bin/env bash
# MADDPG on MPE simple_spread (continuous actions: BenchMARL runs MADDPG on continuous spaces only), EFT-Bench and BenchMARL 1.5.2 in one sitting at the same
# hyperparameters (EFT-Bench's maddpg defaults: 128-128 ReLU actor and critic, lr 5e-4, batch 128,
# replay 50,000, Polyak 0.01, grad-norm 10, one update per 4 frames (BenchMARL: 400 frames per
# batch from 16 envs, then 100 optimiser steps), exploration noise 0.1). CPU seconds from /usr/bin/time.
# Needs scripts/setup-benchmarl.sh (/work/benchmarl-venv by default) and a release build.
set -euo pipefail
cd "$(dirname "$0")/../.."
FRAMES=${FRAMES:-8000}
OUT=${OUT:-/tmp/maddpg_side_by_side}
VENV=${VENV:-/work/benchmarl-venv}
EFTB=${EFTB:-target/release/eftb}
mkdir -p "$OUT"
/usr/bin/time -f "%e wall %U user %S sys" -o "$OUT/rust.time" \
  "$EFTB" train --algo maddpg --env mpe/simple_spread --param continuous_actions=true --frames "$FRAMES" --seed 0 --out "$OUT/rust" > "$OUT/rust.log"
/usr/bin/time -f "%e wall %U user %S sys" -o "$OUT/benchmarl.time" \
  "$VENV/bin/python" scripts/benchmarl_compare.py --algo maddpg --frames "$FRAMES" --seed 0 \
  --lr 5e-4 --hidden 128,128 --activation ReLU --batch-size 128 --buffer-size 50000 \
  --polyak-tau 0.01 --clip-grad-val 10 --frames-per-batch 400 --n-envs 16 --optimizer-steps 100 \
  --eps-init 0.1 --eps-end 0.1 --eval-episodes 10 --out "$OUT/benchmarl.json" > "$OUT/benchmarl.log" 2>&1
for s in rust benchmarl; do echo "$s: $(cat "$OUT/$s.time") for $FRAMES frames"; done
uptime
