#!/usr/bin/env bash
# MAPPO on MPE simple_spread, EFT-Bench and BenchMARL 1.5.2 in one sitting at the same
# hyperparameters (EFT-Bench's mappo defaults: 64-64 ReLU, lr 7e-4, Adam eps 1e-5, 800 frames
# per batch from 32 episodes, 10 epochs of one 800-frame minibatch, clip 0.2, entropy 0.01,
# GAE lambda 0.95, grad-norm 10, discrete actions). CPU seconds from /usr/bin/time.
# Needs scripts/setup-benchmarl.sh (/work/benchmarl-venv by default) and a release build.
set -euo pipefail
cd "$(dirname "$0")/../.."
FRAMES=${FRAMES:-16000}
OUT=${OUT:-/tmp/mappo_side_by_side}
VENV=${VENV:-/work/benchmarl-venv}
EFTB=${EFTB:-target/release/eftb}
mkdir -p "$OUT"
/usr/bin/time -f "%e wall %U user %S sys" -o "$OUT/rust.time" \
  "$EFTB" train --algo mappo --env mpe/simple_spread --frames "$FRAMES" --seed 0 --out "$OUT/rust" > "$OUT/rust.log"
/usr/bin/time -f "%e wall %U user %S sys" -o "$OUT/benchmarl.time" \
  "$VENV/bin/python" scripts/benchmarl_compare.py --algo mappo --discrete --frames "$FRAMES" --seed 0 \
  --lr 7e-4 --adam-eps 1e-5 --clip-grad-val 10 --frames-per-batch 800 --n-envs 32 \
  --minibatch-iters 10 --minibatch-size 800 --entropy-coef 0.01 --lmbda 0.95 \
  --hidden 64,64 --activation ReLU --eval-episodes 10 --out "$OUT/benchmarl.json" > "$OUT/benchmarl.log" 2>&1
for s in rust benchmarl; do echo "$s: $(cat "$OUT/$s.time") for $FRAMES frames"; done
uptime
