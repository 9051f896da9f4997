#!/usr/bin/env bash
# Recurrent agents against BenchMARL 1.5.2's GRU models, one sitting, on MPE simple_spread
# (issue 26, item 5): MAPPO and QMIX, each as an MLP and as a GRU, EFT-Bench and BenchMARL, at
# the hyperparameters of results/speed/{mappo,qmix}_side_by_side.sh (EFT-Bench's defaults).
# EFT-Bench's `agent = "rnn"`: MAPPO fc 64 x 2 -> GRU 64 -> output (actor and critic), chunks of 10;
# QMIX EPyMARL's agent fc 64 -> GRU 64 -> fc, whole-episode sequences. BenchMARL's
# `--model gru` (scripts/benchmarl_compare.py): SequenceModelConfig of MlpConfig(64) and
# GruConfig(hidden 64) then a linear layer, actor and critic alike. CPU seconds from /usr/bin/time;
# BenchMARL's own loop time and CPU time are in its JSON (frames_per_s, frames_per_cpu_s).
#
#   cargo build --release --bin eftb && scripts/setup-benchmarl.sh
#   results/rnn/gru_side_by_side.sh                  # OUT=/tmp/gru_side_by_side, MAPPO 16k frames, QMIX 6k
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${OUT:-/tmp/gru_side_by_side}
VENV=${VENV:-/work/benchmarl-venv}
EFTB=${EFTB:-target/release/eftb}
MAPPO_FRAMES=${MAPPO_FRAMES:-16000}
QMIX_FRAMES=${QMIX_FRAMES:-6000}
mkdir -p "$OUT"
t() { /usr/bin/time -f "%e wall %U user %S sys" -o "$OUT/$1.time" "${@:2}"; }
for agent in mlp rnn; do
  t "rust_mappo_$agent" "$EFTB" train --algo mappo --env mpe/simple_spread --frames "$MAPPO_FRAMES" --seed 0 \
    --config agent=$agent --out "$OUT/rust_mappo_$agent" > "$OUT/rust_mappo_$agent.log"
  t "rust_qmix_$agent" "$EFTB" train --algo qmix --env mpe/simple_spread --frames "$QMIX_FRAMES" --seed 0 \
    --config agent=$agent --out "$OUT/rust_qmix_$agent" > "$OUT/rust_qmix_$agent.log"
done
for model in mlp gru; do
  t "benchmarl_mappo_$model" "$VENV/bin/python" scripts/benchmarl_compare.py --algo mappo --discrete \
    --frames "$MAPPO_FRAMES" --seed 0 --lr 7e-4 --adam-eps 1e-5 --clip-grad-val 10 --frames-per-batch 800 \
    --n-envs 32 --minibatch-iters 10 --minibatch-size 800 --entropy-coef 0.01 --lmbda 0.95 \
    --hidden 64,64 --activation ReLU --model $model --eval-episodes 10 \
    --out "$OUT/benchmarl_mappo_$model.json" > "$OUT/benchmarl_mappo_$model.log" 2>&1
  t "benchmarl_qmix_$model" "$VENV/bin/python" scripts/benchmarl_compare.py --algo qmix --discrete \
    --frames "$QMIX_FRAMES" --seed 0 --lr 5e-4 --hidden 64,64 --activation ReLU --batch-size 800 \
    --buffer-size 125000 --hard-target-update 200 --clip-grad-val 10 --frames-per-batch 400 --n-envs 16 \
    --optimizer-steps 16 --eps-init 1.0 --eps-end 0.05 --eps-anneal-frames 50000 --mixing-embed-dim 32 \
    --model $model --eval-episodes 10 --out "$OUT/benchmarl_qmix_$model.json" > "$OUT/benchmarl_qmix_$model.log" 2>&1
done
for f in "$OUT"/*.time; do echo "$(basename "$f" .time): $(cat "$f")"; done
for f in "$OUT"/benchmarl_*.json; do
  python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(sys.argv[1].split('/')[-1], 'frames', d['frames'], 'loop frames/s', d['frames_per_s'], 'per CPU-s', d['frames_per_cpu_s'])" "$f"
done
uptime
