#!/usr/bin/env python3
"""A short CleanRL-style MAPPO through torchrl's PettingZooWrapper, on eftb's and PettingZoo's simple_spread.

Shows that `eftb.parallel_env` drops into the Python MARL ecosystem unchanged: the same torchrl
`PettingZooWrapper(env)` (parallel=True: the env is a ParallelEnv) and the same training loop run on

* `eftb`: `eftb.parallel_env("mpe/simple_spread")` (the Rust port, bit-for-bit mpe2's physics);
* `pettingzoo`: `pettingzoo.mpe.simple_spread_v3.parallel_env()` (the Python original; the
  torch venv has PettingZoo 1.24.3's MPE, the code mpe2 was split from).

Both: N=3, max_cycles=25, discrete actions, local_ratio 0.5. The learner is MAPPO (Yu et al.
2022) in the CleanRL single-file style: one actor shared by the agents (obs 18 -> 64 -> 64 ->
5 logits), a centralised critic on the concatenated observations (54 -> 64 -> 64 -> one value
per agent), GAE(gamma 0.99, lambda 0.95), clipped surrogate 0.2, value loss 0.5, entropy 0.01,
Adam 1e-3, `--epochs` (8) passes of `--minibatches` minibatches over each batch of
`--frames-per-batch` (500) env-steps. torch on the CPU, one intra-op thread (`--threads`).

Printed per run: frames per second (env-steps per second of the whole loop: stepping through
torchrl, acting and learning; and of the collection alone), and the mean episode return
(mean over agents of the summed reward, averaged over the episodes finished in an iteration)
of the first and last iterations, and the means of the first and last quarters of the
iterations (a single iteration holds a few dozen episodes, so it is noisy). The same seed,
budget and loop for both.

    /work/benchmarl-venv/bin/python scripts/torchrl_mappo.py [--frames 10000] [--envs eftb,pettingzoo]

Needs the torch venv (scripts/setup-benchmarl.sh, which also installs the eftb wheel). Run by
hand, not in CI. Prints one JSON object at the end.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch
from torch import nn
from torchrl.envs.libs.pettingzoo import PettingZooWrapper


def make_env(name: str, seed: int) -> PettingZooWrapper:
    if name == "eftb":
        import eftb

        base = eftb.parallel_env("mpe/simple_spread", N=3, max_cycles=25, local_ratio=0.5)
    elif name == "pettingzoo":
        from pettingzoo.mpe import simple_spread_v3

        base = simple_spread_v3.parallel_env(N=3, max_cycles=25, local_ratio=0.5)
    else:
        raise ValueError(f"--envs: unknown env {name!r} (allowed: eftb, pettingzoo)")
    # torchrl 0.11's wrapper takes `parallel` from the env's type (`PettingZooEnv`, the by-name
    # constructor, is the one with a `parallel=` argument): a ParallelEnv gives parallel=True.
    env = PettingZooWrapper(env=base, categorical_actions=True, seed=seed)
    assert env.parallel, f"{name}: torchrl did not take it as a ParallelEnv"
    return env


def mlp(inp: int, out: int, hidden: int = 64, gain: float = 1.0) -> nn.Sequential:
    layers = [nn.Linear(inp, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(),
              nn.Linear(hidden, out)]
    for layer in layers:
        if isinstance(layer, nn.Linear):
            nn.init.orthogonal_(layer.weight, np.sqrt(2))
            nn.init.zeros_(layer.bias)
    nn.init.orthogonal_(layers[-1].weight, gain)
    return nn.Sequential(*layers)


def train(name: str, args: argparse.Namespace) -> dict:
    torch.manual_seed(args.seed)
    env = make_env(name, args.seed)
    (group,) = env.group_map.keys()
    n_agents = len(env.group_map[group])
    obs_key, act_key = (group, "observation"), (group, "action")
    rew_key = ("next", group, "reward")
    obs_dim = env.observation_spec[obs_key].shape[-1]
    n_actions = env.full_action_spec[act_key].space.n

    actor = mlp(obs_dim, n_actions, gain=0.01)
    critic = mlp(n_agents * obs_dim, n_agents, gain=1.0)
    opt = torch.optim.Adam([*actor.parameters(), *critic.parameters()], lr=args.lr, eps=1e-5)

    T = args.frames_per_batch
    iterations = max(1, args.frames // T)
    obs_buf = torch.zeros(T, n_agents, obs_dim)
    act_buf = torch.zeros(T, n_agents, dtype=torch.long)
    logp_buf = torch.zeros(T, n_agents)
    val_buf = torch.zeros(T, n_agents)
    rew_buf = torch.zeros(T, n_agents)
    done_buf = torch.zeros(T)

    td = env.reset()
    ep_ret = torch.zeros(n_agents)
    history = []
    collect_s = 0.0
    start = time.perf_counter()
    for it in range(iterations):
        finished = []
        t0 = time.perf_counter()
        for t in range(T):
            obs = td[obs_key]
            with torch.no_grad():
                logits = actor(obs)
                dist = torch.distributions.Categorical(logits=logits)
                action = dist.sample()
                value = critic(obs.reshape(-1))
            td[act_key] = action
            td, td_next = env.step_and_maybe_reset(td)
            reward = td[rew_key].reshape(n_agents)
            done = bool(td["next", "done"].any())
            obs_buf[t], act_buf[t], logp_buf[t] = obs, action, dist.log_prob(action)
            val_buf[t], rew_buf[t], done_buf[t] = value, reward, float(done)
            ep_ret += reward
            if done:
                finished.append(float(ep_ret.mean()))
                ep_ret.zero_()
            td = td_next
        collect_s += time.perf_counter() - t0

        with torch.no_grad():
            next_value = critic(td[obs_key].reshape(-1))
            adv = torch.zeros(T, n_agents)
            last = torch.zeros(n_agents)
            for t in reversed(range(T)):
                nonterminal = 1.0 - done_buf[t]
                nv = next_value if t == T - 1 else val_buf[t + 1]
                delta = rew_buf[t] + args.gamma * nv * nonterminal - val_buf[t]
                last = delta + args.gamma * args.gae_lambda * nonterminal * last
                adv[t] = last
            ret = adv + val_buf

        mb = T // args.minibatches
        for _ in range(args.epochs):
            perm = torch.randperm(T)
            for k in range(args.minibatches):
                idx = perm[k * mb:(k + 1) * mb]
                logits = actor(obs_buf[idx])
                dist = torch.distributions.Categorical(logits=logits)
                logp = dist.log_prob(act_buf[idx])
                ratio = (logp - logp_buf[idx]).exp()
                a = adv[idx]
                a = (a - a.mean()) / (a.std() + 1e-8)
                pg = -torch.min(ratio * a, ratio.clamp(1 - args.clip, 1 + args.clip) * a).mean()
                v = critic(obs_buf[idx].reshape(len(idx), -1))
                v_loss = 0.5 * ((v - ret[idx]) ** 2).mean()
                loss = pg + args.vf_coef * v_loss - args.ent_coef * dist.entropy().mean()
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_([*actor.parameters(), *critic.parameters()], 0.5)
                opt.step()
        mean_ret = float(np.mean(finished)) if finished else float("nan")
        history.append(mean_ret)
        print(f"{name}: iteration {it + 1}/{iterations}: {(it + 1) * T} frames, "
              f"mean episode return {mean_ret:.2f} over {len(finished)} episodes", flush=True)
    elapsed = time.perf_counter() - start
    env.close()
    frames = iterations * T
    return {
        "frames": frames,
        "seconds": elapsed,
        "fps_training": frames / elapsed,
        "fps_collection": frames / collect_s,
        "first_iteration_mean_return": history[0],
        "last_iteration_mean_return": history[-1],
        "best_iteration_mean_return": max(history),
        # Single iterations are noisy (a few dozen episodes): the first and last quarters too.
        "first_quarter_mean_return": float(np.nanmean(history[:max(1, len(history) // 4)])),
        "last_quarter_mean_return": float(np.nanmean(history[-max(1, len(history) // 4):])),
        "returns": history,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--envs", default="eftb,pettingzoo")
    ap.add_argument("--frames", type=int, default=10_000, help="env-steps per run")
    ap.add_argument("--frames-per-batch", type=int, default=500)
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--minibatches", type=int, default=4)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--gae-lambda", type=float, default=0.95)
    ap.add_argument("--clip", type=float, default=0.2)
    ap.add_argument("--vf-coef", type=float, default=0.5)
    ap.add_argument("--ent-coef", type=float, default=0.01)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    args = ap.parse_args()
    if args.frames_per_batch % args.minibatches:
        ap.error("--frames-per-batch must be a multiple of --minibatches")
    torch.set_num_threads(args.threads)

    out = {"load_average_at_start": os.getloadavg(), "args": vars(args), "runs": {}}
    for name in args.envs.split(","):
        out["runs"][name] = train(name, args)
    runs = out["runs"]
    if "eftb" in runs and "pettingzoo" in runs:
        out["fps_training_ratio"] = runs["eftb"]["fps_training"] / runs["pettingzoo"]["fps_training"]
        out["fps_collection_ratio"] = (
            runs["eftb"]["fps_collection"] / runs["pettingzoo"]["fps_collection"])
    out["load_average_at_end"] = os.getloadavg()
    for name, r in runs.items():
        print(f"{name}: {r['fps_training']:.0f} frames/s training, "
              f"{r['fps_collection']:.0f} frames/s collecting; mean episode return "
              f"{r['first_iteration_mean_return']:.2f} (first iteration) -> "
              f"{r['last_iteration_mean_return']:.2f} (last); first quarter "
              f"{r['first_quarter_mean_return']:.2f} -> last quarter "
              f"{r['last_quarter_mean_return']:.2f}")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
