"""Small PettingZoo ParallelEnvs for the bridge's own tests (not installed anywhere)."""

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class Counter(ParallelEnv):
    """Two agents: `mover` (Box(-1, 1, (2, 2)) action, to test reshaping) and `picker`
    (Discrete(3, start=-1)). Observations are float64 (to test conversion). Reward: mover gets the
    sum of its action, picker its choice. `fail_at=k` raises at step k; `leave_at=k` removes
    `picker` at step k without terminating it; `stop_at=k` terminates `mover` at step k."""

    metadata = {"name": "counter_v0"}

    def __init__(self, fail_at=None, leave_at=None, stop_at=None, horizon=8):
        self.possible_agents = ["mover_0", "picker_0"]
        self.fail_at = fail_at
        self.leave_at = leave_at
        self.stop_at = stop_at
        self.horizon = horizon
        self._obs = {
            "mover_0": spaces.Box(-np.inf, np.inf, (3,), np.float64),
            "picker_0": spaces.Box(-10.0, 10.0, (2,), np.float64),
        }
        self._act = {
            "mover_0": spaces.Box(-1.0, 1.0, (2, 2), np.float32),
            "picker_0": spaces.Discrete(3, start=-1),
        }

    def observation_space(self, agent):
        return self._obs[agent]

    def action_space(self, agent):
        return self._act[agent]

    def _observe(self):
        return {
            "mover_0": np.array([self.t, self.total, self.noise], dtype=np.float64),
            "picker_0": np.array([self.t, self.last_pick], dtype=np.float64),
        }

    def reset(self, seed=None, options=None):
        self.rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self.t = 0
        self.total = 0.0
        self.last_pick = 0.0
        self.noise = float(self.rng.random())
        obs = self._observe()
        return {a: obs[a] for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        if self.fail_at is not None and self.t == self.fail_at:
            raise RuntimeError(f"boom at step {self.t}")
        rewards = {}
        if "mover_0" in actions:
            a = actions["mover_0"]
            assert a.shape == (2, 2) and a.dtype == np.float32, (a.shape, a.dtype)
            self.total += float(a.sum())
            rewards["mover_0"] = float(a.sum())
        if "picker_0" in actions:
            p = actions["picker_0"]
            assert isinstance(p, int) and -1 <= p <= 1, p
            self.last_pick = float(p)
            rewards["picker_0"] = float(p)
        self.t += 1
        self.noise = float(self.rng.random())
        terms = {a: False for a in self.agents}
        truncs = {a: self.t >= self.horizon for a in self.agents}
        if self.stop_at is not None and self.t >= self.stop_at and "mover_0" in self.agents:
            terms["mover_0"] = True
        obs = self._observe()
        out = {a: obs[a] for a in self.agents}
        infos = {a: {} for a in self.agents}
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        if self.leave_at is not None and self.t >= self.leave_at and "picker_0" in self.agents:
            self.agents.remove("picker_0")
        return out, rewards, terms, truncs, infos


def counter(**kwargs):
    return Counter(**kwargs)

