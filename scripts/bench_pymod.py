#!/usr/bin/env python3
"""Steps per second of the eftb Python package (bindings/python), next to mpe2 in the same process.

    scripts/build-wheel.sh                       # once: builds and installs eftb into ./.venv
    .venv/bin/python scripts/bench_pymod.py [--steps 20000] [--vec-steps 200] [--copies 1,64,1024]

1. `parallel_env`: env-steps/s of PettingZoo's `ParallelEnv.step` on simple_spread (N=3,
   discrete and continuous actions), eftb next to mpe2 1.1.1, the same pre-drawn random actions,
   episodes reset when they end (resets counted in), one thread. An env-step is one joint step:
   every agent acts, every observation, reward and info comes back as Python objects.
2. `VecEnv`: env-steps/s (and agent-steps/s = x3) of `VecEnv.step` on simple_spread at each
   number of copies, from Python (NumPy actions drawn ahead of time; auto-reset counted in), on
   every core (`num_threads` default) and on one.

3. `--vmas`: VMAS's CPU simple_spread (`vmas.make_env("simple_spread", num_envs=copies,
   device="cpu", max_steps=25)`, 3 agents, the same discrete or continuous random actions drawn
   ahead of time as torch tensors) at the same numbers of copies, env-steps/s next to VecEnv's
   in the same process. Every copy starts together and ends after 25 steps, so one `reset()` of
   the batch every 25 steps is VMAS's auto-reset (counted in). torch uses its default intra-op
   threads (printed). Needs the torch venv: `/work/benchmarl-venv/bin/python
   scripts/bench_pymod.py --vmas` after installing the eftb wheel and `vmas` there
   (scripts/setup-benchmarl.sh does both).

The best of `--repeats` runs is reported (the machine is shared: load average printed). Prints a
JSON object; numbers are per second.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

import eftb


def bench_parallel(make, continuous: bool, steps: int, seed: int = 0) -> float:
    env = make()
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    names = list(env.possible_agents)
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


def bench_vec(copies: int, steps: int, num_threads: int | None, continuous: bool) -> float:
    v = eftb.VecEnv(
        "mpe/simple_spread", copies, seed=0, num_threads=num_threads,
        continuous_actions=continuous,
    )
    v.reset()
    rng = np.random.default_rng(0)
    k = 16
    if continuous:
        table = [rng.random((copies, 3, 5), dtype=np.float32) for _ in range(k)]
    else:
        table = [rng.integers(0, 5, size=(copies, 3)) for _ in range(k)]
    for t in range(min(steps, 5)):  # warm the pool
        v.step(table[t % k])
    start = time.perf_counter()
    for t in range(steps):
        v.step(table[t % k])
    elapsed = time.perf_counter() - start
    return copies * steps / elapsed


def bench_vmas(copies: int, steps: int, continuous: bool) -> float:
    import torch
    import vmas

    env = vmas.make_env(
        "simple_spread", num_envs=copies, device="cpu", continuous_actions=continuous,
        max_steps=25, seed=0, n_agents=3,
    )
    env.reset()
    g = torch.Generator().manual_seed(0)
    k = 16
    if continuous:
        # VMAS's continuous action is the 2-D force in [-u_range, u_range] (u_range 1).
        table = [[torch.rand((copies, 2), generator=g) * 2 - 1 for _ in range(3)] for _ in range(k)]
    else:
        table = [[torch.randint(0, 5, (copies,), generator=g) for _ in range(3)] for _ in range(k)]
    for t in range(min(steps, 5)):
        env.step(table[t % k])
    env.reset()
    start = time.perf_counter()
    for t in range(steps):
        if t % 25 == 24:
            env.reset()
        else:
            env.step(table[t % k])
    elapsed = time.perf_counter() - start
    return copies * steps / elapsed


def best(f, repeats: int) -> float:
    return max(f() for _ in range(repeats))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=20000, help="parallel_env steps per run")
    ap.add_argument("--vec-steps", type=int, default=0,
                    help="VecEnv steps per run (default: about 2e6 env-steps / copies, at least 20)")
    ap.add_argument("--copies", default="1,64,1024")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-mpe2", action="store_true")
    ap.add_argument("--no-parallel", action="store_true", help="skip the parallel_env part")
    ap.add_argument("--vmas", action="store_true",
                    help="also VMAS's CPU simple_spread at the same copies (needs torch, vmas)")
    ap.add_argument("--vmas-steps", type=int, default=0,
                    help="VMAS steps per run (default: about 5e3 env-steps / copies, 50 to 500)")
    args = ap.parse_args()

    out: dict = {
        "machine": {
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "load_average_at_start": os.getloadavg(),
        },
        "parallel_env_steps_per_s": {},
        "vecenv_env_steps_per_s": {},
    }
    if args.vmas:
        import torch
        import vmas

        out["machine"]["torch_threads"] = torch.get_num_threads()
        out["machine"]["vmas"] = vmas.__version__
        out["machine"]["torch"] = torch.__version__
    for continuous in () if args.no_parallel else (False, True):
        mode = "continuous" if continuous else "discrete"
        row = {}
        row["eftb"] = best(
            lambda: bench_parallel(
                lambda: eftb.parallel_env("mpe/simple_spread", continuous_actions=continuous),
                continuous, args.steps,
            ),
            args.repeats,
        )
        if not args.no_mpe2:
            from mpe2 import simple_spread_v3

            row["mpe2"] = best(
                lambda: bench_parallel(
                    lambda: simple_spread_v3.parallel_env(continuous_actions=continuous),
                    continuous, max(args.steps // 10, 1000),
                ),
                args.repeats,
            )
            row["speedup"] = row["eftb"] / row["mpe2"]
        out["parallel_env_steps_per_s"][f"simple_spread_n3_{mode}"] = row

    for continuous in (False, True):
        mode = "continuous" if continuous else "discrete"
        for copies in [int(c) for c in args.copies.split(",")]:
            steps = args.vec_steps or max(20, 2_000_000 // copies)
            row = {
                "all_cores": best(lambda: bench_vec(copies, steps, None, continuous), args.repeats),
                "one_thread": best(lambda: bench_vec(copies, steps, 1, continuous), args.repeats),
            }
            row["agent_steps_all_cores"] = 3 * row["all_cores"]
            if args.vmas:
                vsteps = args.vmas_steps or min(500, max(50, 5_000 // copies))
                row["vmas_cpu"] = best(lambda: bench_vmas(copies, vsteps, continuous), args.repeats)
                row["eftb_over_vmas"] = row["all_cores"] / row["vmas_cpu"]
            out["vecenv_env_steps_per_s"][f"simple_spread_n3_{mode}_e{copies}"] = row
    out["machine"]["load_average_at_end"] = os.getloadavg()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
