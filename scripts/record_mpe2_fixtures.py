#!/usr/bin/env python3
"""Record mpe2 episodes as parity fixtures for the Rust MPE port (envs/mpe).

    python3 -m venv .venv && .venv/bin/pip install -r scripts/requirements-mpe2.txt
    .venv/bin/python scripts/record_mpe2_fixtures.py [--out envs/mpe/tests/fixtures]

For every scenario, action mode and seed below it resets mpe2's parallel env with the seed,
(for the "crowded" episodes) moves the entities into contact, writes the initial world state in
the port's set_state layout, then plays seeded uniformly random actions for max_cycles steps and
writes every observation and reward. File formats: see envs/mpe/src/fixtures.rs.

It also writes random_policy_spread.json: the mean per-agent episode return of a uniformly random
(discrete) policy on simple_spread_v3 with the default parameters, over many episodes, with its
standard error and 95% interval.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from mpe2 import simple_adversary_v3, simple_spread_v3, simple_tag_v3

MODULES = {
    "mpe/simple_spread": simple_spread_v3,
    "mpe/simple_adversary": simple_adversary_v3,
    "mpe/simple_tag": simple_tag_v3,
}

# (fixture name, scenario id, mpe2 kwargs, seed, crowded)
EPISODES: list[tuple[str, str, dict, int, bool]] = []
for scenario, short in [
    ("mpe/simple_spread", "spread"),
    ("mpe/simple_adversary", "adversary"),
    ("mpe/simple_tag", "tag"),
]:
    for continuous in (False, True):
        mode = "cont" if continuous else "disc"
        for seed in (0, 1, 2):
            EPISODES.append(
                (f"{short}_{mode}_s{seed}", scenario, {"continuous_actions": continuous}, seed, False)
            )
        EPISODES.append(
            (f"{short}_{mode}_crowded", scenario, {"continuous_actions": continuous}, 7, True)
        )
EPISODES += [
    ("spread_disc_n4_lr025", "mpe/simple_spread", {"N": 4, "local_ratio": 0.25}, 3, False),
    (
        "spread_cont_n4_lr025_crowded",
        "mpe/simple_spread",
        {"N": 4, "local_ratio": 0.25, "continuous_actions": True},
        4,
        True,
    ),
    ("adversary_disc_n3", "mpe/simple_adversary", {"N": 3}, 5, False),
    ("adversary_cont_n1", "mpe/simple_adversary", {"N": 1, "continuous_actions": True}, 6, False),
    (
        "tag_disc_g2a2o3_crowded",
        "mpe/simple_tag",
        {"num_good": 2, "num_adversaries": 2, "num_obstacles": 3},
        8,
        True,
    ),
    (
        "tag_cont_g2a4o0",
        "mpe/simple_tag",
        {"num_good": 2, "num_adversaries": 4, "num_obstacles": 0, "continuous_actions": True},
        9,
        False,
    ),
]


def param_str(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def world_state(scenario: str, env) -> dict:
    raw = env.unwrapped
    world = raw.world
    state = {
        "scenario": scenario,
        "step": int(raw.steps),
        "agents": [
            {
                "name": a.name,
                "pos": [float(x) for x in a.state.p_pos],
                "vel": [float(x) for x in a.state.p_vel],
            }
            for a in world.agents
        ],
        "landmarks": [{"pos": [float(x) for x in lm.state.p_pos]} for lm in world.landmarks],
    }
    if scenario == "mpe/simple_adversary":
        state["goal"] = world.landmarks.index(world.agents[0].goal_a)
    return state


def crowd(scenario: str, env, rng: np.random.Generator) -> None:
    """Move entities into contact (and good agents past the boundary in tag), with velocities."""
    world = env.unwrapped.world
    agents = world.agents
    if scenario == "mpe/simple_tag":
        goods = [a for a in agents if not a.adversary]
        advs = [a for a in agents if a.adversary]
        for k, g in enumerate(goods):
            # Near or past the boundary (bound() is nonzero above 0.9 and exponential above 1).
            g.state.p_pos = np.array([0.92 + 0.06 * k, -1.02 - 0.05 * k])
            g.state.p_vel = rng.uniform(-0.5, 0.5, 2)
        for k, a in enumerate(advs):
            target = goods[k % len(goods)].state.p_pos
            a.state.p_pos = target + rng.uniform(-0.09, 0.09, 2)
            a.state.p_vel = rng.uniform(-0.5, 0.5, 2)
        if world.landmarks:
            world.landmarks[0].state.p_pos = np.array([0.75, -0.85])
    else:
        for a in agents:
            a.state.p_pos = rng.uniform(-0.2, 0.2, 2)
            a.state.p_vel = rng.uniform(-0.5, 0.5, 2)


def fmt32(x) -> str:
    """Shortest text that reads back to the same float32."""
    return str(np.float32(x))


def record(out: Path, name: str, scenario: str, kwargs: dict, seed: int, crowded: bool, steps: int):
    module = MODULES[scenario]
    env = module.parallel_env(max_cycles=steps, **kwargs)
    env.reset(seed=seed)
    raw = env.unwrapped
    if crowded:
        crowd(scenario, env, np.random.default_rng(10_000 + seed))
    names = list(env.possible_agents)
    state = world_state(scenario, env)
    continuous = bool(kwargs.get("continuous_actions", False))
    rng = np.random.default_rng(1_000 + seed)

    dim = max(len(raw.observe(a)) for a in names)
    expected = [(0, a, 0.0, raw.observe(a)) for a in names]
    actions = []
    for t in range(steps):
        joint = {}
        for a in names:
            if continuous:
                joint[a] = rng.random(5, dtype=np.float32)
            else:
                joint[a] = int(rng.integers(5))
            actions.append((t, a, joint[a]))
        obs, rew, term, trunc, _ = env.step(joint)
        for a in names:
            # After the last step the parallel env still reports every agent's observation.
            expected.append((t + 1, a, float(rew[a]), obs[a]))
    env.close()

    meta = {
        "scenario": scenario,
        "params": {k: param_str(v) for k, v in {"max_cycles": steps, **kwargs}.items()},
        "seed": seed,
        "state_from_seed": not crowded,
        "steps": steps,
        "source": "mpe2 1.1.1 parallel_env, scripts/record_mpe2_fixtures.py",
    }
    (out / f"{name}.meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    (out / f"{name}.state.json").write_text(json.dumps(state, indent=1) + "\n")
    with open(out / f"{name}.actions.csv", "w") as f:
        f.write("step,agent,discrete," + ",".join(f"a{k}" for k in range(5)) + "\n")
        for t, a, act in actions:
            if continuous:
                f.write(f"{t},{a},," + ",".join(fmt32(v) for v in act) + "\n")
            else:
                f.write(f"{t},{a},{act}" + "," * 5 + "\n")
    with open(out / f"{name}.expected.csv", "w") as f:
        f.write("step,agent,reward," + ",".join(f"o{k}" for k in range(dim)) + "\n")
        for t, a, r, o in expected:
            cells = [fmt32(v) for v in o] + [""] * (dim - len(o))
            f.write(f"{t},{a},{r!r}," + ",".join(cells) + "\n")


def random_policy_spread(out: Path, episodes: int, seed: int) -> None:
    env = simple_spread_v3.parallel_env()
    rng = np.random.default_rng(seed)
    per_episode = []
    per_agent = None
    for ep in range(episodes):
        env.reset(seed=seed + ep)
        names = list(env.possible_agents)
        ret = {a: 0.0 for a in names}
        while env.agents:
            _, rew, _, _, _ = env.step({a: int(rng.integers(5)) for a in env.agents})
            for a, r in rew.items():
                ret[a] += r
        vals = np.array([ret[a] for a in names])
        per_agent = vals if per_agent is None else per_agent + vals
        per_episode.append(vals.mean())
    env.close()
    x = np.array(per_episode)
    mean = float(x.mean())
    std = float(x.std(ddof=1))
    se = std / math.sqrt(len(x))
    doc = {
        "scenario": "mpe/simple_spread",
        "params": {},
        "policy": "uniformly random discrete actions (Discrete(5)), every agent, every step",
        "episodes": episodes,
        "unit": "per-episode mean over agents of the episode return (default reward)",
        "mean": mean,
        "std": std,
        "se": se,
        "ci95": [mean - 1.96 * se, mean + 1.96 * se],
        "per_agent_mean": [float(v) for v in per_agent / episodes],
        "source": "mpe2 1.1.1 parallel_env, scripts/record_mpe2_fixtures.py",
    }
    (out / "random_policy_spread.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(f"random policy on simple_spread: {mean:.4f} +- {1.96 * se:.4f} over {episodes} episodes")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="envs/mpe/tests/fixtures")
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--random-episodes", type=int, default=10000)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name, scenario, kwargs, seed, crowded in EPISODES:
        record(out, name, scenario, kwargs, seed, crowded, args.steps)
    print(f"wrote {len(EPISODES)} episodes to {out}")
    random_policy_spread(out, args.random_episodes, seed=20_000)


if __name__ == "__main__":
    main()
