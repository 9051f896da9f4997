#!/usr/bin/env python3
"""Env-steps per second of the real mpe2 (1.1.1), for comparison with the Rust port.

    .venv/bin/python scripts/bench_mpe2.py [--steps 20000]

An env-step is one `parallel_env.step` (every agent acts; every agent's observation and reward
come back), with uniformly random actions drawn ahead of time; episodes reset when they end and
the resets are counted in, as in envs/mpe/benches/mpe_step.rs. One process, one thread.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
from mpe2 import simple_adversary_v3, simple_spread_v3, simple_tag_v3

CASES = [
    ("spread_n3_discrete", simple_spread_v3, {}),
    ("spread_n3_continuous", simple_spread_v3, {"continuous_actions": True}),
    ("adversary_n2_discrete", simple_adversary_v3, {}),
    ("tag_1v3_discrete", simple_tag_v3, {}),
    ("tag_1v3_continuous", simple_tag_v3, {"continuous_actions": True}),
]


def bench(module, kwargs: dict, steps: int, seed: int) -> float:
    env = module.parallel_env(**kwargs)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    names = list(env.possible_agents)
    continuous = kwargs.get("continuous_actions", False)
    table = [
        {
            a: (rng.random(5, dtype=np.float32) if continuous else int(rng.integers(5)))
            for a in names
        }
        for _ in range(1024)
    ]
    episode = seed
    start = time.perf_counter()
    for t in range(steps):
        if not env.agents:
            episode += 1
            env.reset(seed=episode)
        env.step(table[t % 1024])
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    out = {}
    for name, module, kwargs in CASES:
        rate = bench(module, kwargs, args.steps, seed=1)
        out[name] = rate
        print(f"{name:24s} {rate:10.0f} env-steps/s")
    print(json.dumps({"python": platform.python_version(), "env_steps_per_s": out}))


if __name__ == "__main__":
    main()
