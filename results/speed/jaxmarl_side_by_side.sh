#!/usr/bin/env bash
# JaxMARL's own IPPO (baselines/IPPO/ippo_ff_mpe.py) and MAPPO (baselines/MAPPO/mappo_rnn_mpe.py,
# recurrent) against `eftb train --algo ippo` / `--algo mappo --config agent=rnn` with the same
# hyperparameters on simple_spread, one sitting, on this machine's CPU (issue 29, item 2).
# Run by hand, not in CI:
#
#   results/speed/jaxmarl_side_by_side.sh JAXMARL_CHECKOUT [FRAMES] [MAPPO_FRAMES]
#
# JAXMARL_CHECKOUT: a checkout (or `git archive`) of FLAIROx/JaxMARL holding baselines/IPPO.
# The venv (default /work/jaxmarl-venv, $JAXMARL_VENV) gets the PyPI packages the script needs.
set -euo pipefail
checkout="$1"
frames="${2:-1000000}"
mappo_frames="${3:-100000}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
venv="${JAXMARL_VENV:-/work/jaxmarl-venv}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet jaxmarl==0.2.0 jax==0.10.2 jaxlib==0.10.2 optax distrax wandb hydra-core omegaconf flax
fi
eftb="${EFTB:-$root/target/release/eftb}"
[ -x "$eftb" ] || (cd "$root" && cargo build --release --bin eftb)
echo "== JaxMARL IPPO (its ippo_ff_mpe.yaml; TOTAL_TIMESTEPS=$frames, NUM_SEEDS=1, CPU)"
/usr/bin/time -f "%e s wall %U s user" "$venv/bin/python" "$root/results/speed/jaxmarl_timing.py" "$checkout" ippo "$frames" 1
# The same hyperparameters: 16 x 128 = 2,048 frames per batch (here 82 whole 25-step episodes,
# 2,050 frames: the learner collects whole episodes), 4 epochs of 4 minibatches, Adam 2.5e-4 and
# eps 1e-5, gradient clip 0.5, value weight 0.5, clip 0.2 (policy and value), entropy 0.01,
# GAE 0.95, gamma 0.99, no agent id, no value normalisation, squared-error value loss,
# 64 x 64 networks. Not matched: JaxMARL's tanh (ours ReLU) and its linear learning-rate decay.
for threads in 2 1; do
    out="$(mktemp -d)"
    echo "== eftb train --algo ippo ($threads thread(s))"
    RAYON_NUM_THREADS=$threads /usr/bin/time -f "%e s wall %U s user" "$eftb" train --algo ippo \
        --env mpe/simple_spread --frames "$frames" --seed 30 --out "$out" \
        --config n_envs=82 --config epochs=4 --config minibatches=4 --config actor_lr=2.5e-4 \
        --config critic_lr=2.5e-4 --config max_grad_norm=0.5 --config value_coef=0.5 \
        --config agent_id=false --config value_norm=false --config huber_delta=none
    rm -rf "$out"
done
echo "== JaxMARL MAPPO, recurrent (its mappo_homogenous_rnn_mpe.yaml; TOTAL_TIMESTEPS=$mappo_frames, NUM_SEEDS=1, CPU)"
/usr/bin/time -f "%e s wall %U s user" "$venv/bin/python" "$root/results/speed/jaxmarl_timing.py" "$checkout" mappo "$mappo_frames" 1
# Matched: FC 128 -> GRU 128 actor and critic, Adam 2e-3, 2,050 frames per batch, 4 epochs of 4
# minibatches, clip 0.5, value weight 0.5, no value normalisation, squared error, whole episodes
# as the recurrent chunks (theirs: whole 128-step rollouts). Not matched: their extra 128-unit
# layer after each GRU, tanh, the learning-rate decay.
out="$(mktemp -d)"
echo "== eftb train --algo mappo --config agent=rnn (2 threads)"
/usr/bin/time -f "%e s wall %U s user" "$eftb" train --algo mappo --env mpe/simple_spread \
    --frames "$mappo_frames" --seed 1 --out "$out" --config agent=rnn --config hidden=128 \
    --config n_envs=82 --config epochs=4 --config minibatches=4 --config actor_lr=2e-3 \
    --config critic_lr=2e-3 --config max_grad_norm=0.5 --config value_coef=0.5 \
    --config value_norm=false --config huber_delta=none --config data_chunk_length=25
rm -rf "$out"
