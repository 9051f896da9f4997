#!/usr/bin/env bash
# QMIX at BenchMARL 1.5.2's defaults as far as the Rust learner has the keys (see README.md),
# 6000 frames (BenchMARL's one iteration), seed 0, 100 deterministic eval episodes.
set -u
B=${1:-target/release/eftb}
d=results/qmix/benchmarl_matched_f6000_s0
[ -f $d/checkpoint.json ] && exit 0
mkdir -p $d
/usr/bin/time -v "$B" train --algo qmix --env mpe/simple_spread --frames 6000 --seed 0 --out $d \
  --config batch_unit=transitions --config batch_size=128 --config update_interval=6 \
  --config hidden=256,256 --config lr=5e-5 --config grad_norm_clip=5 --config agent_id=false \
  --config epsilon_start=0.8 --config epsilon_finish=0.01 --config epsilon_anneal_frames=2000 \
  --config standardise_rewards=false --config target_update_interval=200 \
  --config buffer_episodes=40000 --config buffer_transitions=1000000 > $d/train.log 2>&1
"$B" eval --checkpoint $d/checkpoint.json --env mpe/simple_spread --method policy --seeds 100 \
  --out $d/eval.csv > $d/eval.log 2>&1
