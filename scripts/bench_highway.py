"""Reference timing: highway-env multi-agent steps/s with random actions (run by hand).

    .venv/bin/python scripts/bench_highway.py [--env highway-fast-v0] [--vehicles 4] [--steps 300]

Compares with `cargo bench -p eftb-driving --bench throughput` (the native ring road).
"""
import argparse
import os
import time

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import gymnasium as gym  # noqa: E402
import highway_env  # noqa: E402,F401

p = argparse.ArgumentParser()
p.add_argument("--env", default="highway-fast-v0")
p.add_argument("--vehicles", type=int, default=4)
p.add_argument("--steps", type=int, default=300)
p.add_argument("--seed", type=int, default=0)
a = p.parse_args()

config = {
    "controlled_vehicles": a.vehicles,
    "action": {"type": "MultiAgentAction", "action_config": {"type": "DiscreteMetaAction"}},
    "observation": {"type": "MultiAgentObservation", "observation_config": {"type": "Kinematics"}},
}
env = gym.make(a.env, config=config)
env.reset(seed=a.seed)
env.action_space.seed(a.seed)
done_steps = 0
t0 = time.perf_counter()
while done_steps < a.steps:
    _, _, term, trunc, _ = env.step(env.action_space.sample())
    done_steps += 1
    if term or trunc:
        env.reset()
dt = time.perf_counter() - t0
print(f"{a.env} controlled_vehicles={a.vehicles}: {done_steps / dt:.1f} env-steps/s "
      f"({done_steps} steps in {dt:.2f} s)")
