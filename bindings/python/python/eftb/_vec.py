"""Many copies of one EFT-Bench environment, stepped together with NumPy arrays."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from gymnasium import spaces

from . import _eftb
from ._common import (
    action_space,
    box_space,
    characters_array,
    check_seed,
    params_of,
    spec_of,
)
from .errors import ActionError, InvalidParameterError


def _floats(x: Any, shape: tuple[int, ...], field: str) -> np.ndarray:
    a = x if isinstance(x, np.ndarray) else np.asarray(x)
    if a.dtype.kind != "f":
        raise ActionError(
            f"field '{field}': expected a float array of shape {shape}, got dtype {a.dtype}"
        )
    if a.shape != shape:
        raise ActionError(f"field '{field}': expected shape {shape}, got {a.shape}")
    return np.ascontiguousarray(a, dtype=np.float32)


def _ints(x: Any, shape: tuple[int, ...], field: str) -> np.ndarray:
    a = x if isinstance(x, np.ndarray) else np.asarray(x)
    if a.dtype.kind not in "iu":
        raise ActionError(
            f"field '{field}': expected an integer array of shape {shape}, got dtype {a.dtype}"
        )
    if a.shape != shape:
        raise ActionError(f"field '{field}': expected shape {shape}, got {a.shape}")
    return np.ascontiguousarray(a, dtype=np.int64)


class VecEnv:
    """``num_envs`` copies of one EFT-Bench environment, stepped together on all cores.

    Shapes (``E = num_envs``, ``N = n_agents``, ``D = obs_dim``, ``A = action_dim``):

    * ``reset(seed)`` and ``step`` return observations ``[E, N, D]`` float32; an agent with a
      smaller observation (``obs_dims[i]``) is zero-padded.
    * ``step(actions)`` takes ``[E, N, A]`` floats when the action space is continuous, ``[E, N]``
      integers when it is discrete, and ``(continuous, discrete)`` or
      ``{"continuous": ..., "discrete": ...}`` when it is hybrid. An agent with a smaller box
      reads the first ``action_dims[i]`` entries; agents that are done are given their null
      action whatever is passed.
    * ``step`` returns ``(obs, rewards [E, N] float32, terminated [E, N] bool,
      truncated [E, N] bool, done [E] bool)``.

    Auto-reset: when every agent of copy ``e`` is done after a step, ``done[e]`` is True, the
    copy is reset at once and ``obs[e]`` is the new episode's first observation; the last one of
    the finished episode is in ``final_observations()``. Copy ``e``'s ``k``-th episode starts from
    a seed derived from ``(seed, e, k)`` only, so a run is the same on any number of threads.

    The step releases the GIL and runs on rayon threads (``num_threads``, default one per
    core). A wrong action raises :class:`eftb.ActionError` naming the copy, agent and field, and
    steps nothing.
    """

    def __init__(
        self,
        env_id: str,
        num_envs: int,
        *,
        seed: int = 0,
        num_threads: int | None = None,
        character: Any = None,
        **params: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise InvalidParameterError(f"num_envs: expected an integer >= 1, got {num_envs!r}")
        if num_threads is not None and (
            isinstance(num_threads, bool)
            or not isinstance(num_threads, (int, np.integer))
            or num_threads < 1
        ):
            raise InvalidParameterError(
                f"num_threads: expected an integer >= 1 or None, got {num_threads!r}"
            )
        self._seed = check_seed(seed)
        self._core = _eftb.VecEnvCore(
            env_id, int(num_envs), params_of(params), self._seed, num_threads
        )
        spec = spec_of(self._core)
        self.env_id = env_id
        self.spec_info: dict[str, Any] = spec
        e, n, d, a, k, s = self._core.dims()
        self.num_envs, self.n_agents, self.obs_dim, self.action_dim = e, n, d, a
        self.n_components, self.state_dim = k, s
        self.agents: list[str] = [x["name"] for x in spec["agents"]]
        self.reward_component_names: list[str] = list(spec["reward_components"])
        self.obs_dims = [len(x["observation"]["low"]) for x in spec["agents"]]
        self.action_dims = [
            len(x["action"]["continuous"]["low"]) if x["action"].get("continuous") else 0
            for x in spec["agents"]
        ]
        self.has_continuous = a > 0
        self.has_discrete = any(x["action"].get("discrete") for x in spec["agents"])
        self.observation_spaces = {x["name"]: box_space(x["observation"]) for x in spec["agents"]}
        self.action_spaces = {x["name"]: action_space(x["action"]) for x in spec["agents"]}
        self._defaults = np.array(
            [x["default_character"] for x in spec["agents"]], dtype=np.float32
        ).reshape(n, k)
        self.characters = np.broadcast_to(self._defaults, (e, n, k)).copy()
        if character is not None:
            self.set_character(character)

    @property
    def num_threads(self) -> int:
        return int(self._core.num_threads())

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Reset every copy (copy ``e`` from the seed derived from ``(seed, e, 0)``; without
        ``seed``, the one given last or at construction). Returns observations ``[E, N, D]``."""
        if seed is not None:
            self._seed = check_seed(seed)
        return self._core.reset(self._seed)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Step every copy; see the class docs for shapes and auto-reset."""
        e, n = self.num_envs, self.n_agents
        cont = disc = None
        if self.has_continuous and self.has_discrete:
            if isinstance(actions, Mapping):
                if "continuous" not in actions or "discrete" not in actions:
                    raise ActionError(
                        "hybrid actions are {'continuous': [E, N, A] floats, "
                        "'discrete': [E, N] ints}"
                    )
                c, dd = actions["continuous"], actions["discrete"]
            elif isinstance(actions, (tuple, list)) and len(actions) == 2:
                c, dd = actions
            else:
                raise ActionError(
                    "hybrid actions are (continuous [E, N, A] floats, discrete [E, N] ints)"
                )
            cont = _floats(c, (e, n, self.action_dim), "continuous")
            disc = _ints(dd, (e, n), "discrete")
        elif self.has_continuous:
            cont = _floats(actions, (e, n, self.action_dim), "continuous")
        else:
            disc = _ints(actions, (e, n), "discrete")
        return self._core.step(cont, disc)

    def final_observations(self) -> np.ndarray:
        """The last observation of each copy's finished episode ``[E, N, D]`` (meaningful where
        the last step's ``done`` was True)."""
        return self._core.final_observations()

    def reward_components(self) -> np.ndarray:
        """The last step's reward components ``[E, N, K]`` (``reward_component_names``)."""
        return self._core.reward_components()

    def fixed_rewards(self) -> np.ndarray:
        """The last step's fixed reward terms ``[E, N]``."""
        return self._core.fixed_rewards()

    def global_states(self) -> np.ndarray:
        """Every copy's global state ``[E, state_dim]``."""
        return self._core.global_states()

    def step_counts(self) -> np.ndarray:
        """Steps taken in each copy's current episode ``[E]``."""
        return np.asarray(self._core.step_counts(), dtype=np.int64)

    def set_character(self, character: Any) -> None:
        """Set the characters: one vector of ``K`` weights, a dict ``{agent: weights}``,
        ``[N, K]`` (every copy alike) or ``[E, N, K]``."""
        e, n, k = self.num_envs, self.n_agents, self.n_components
        arr = None
        if not isinstance(character, Mapping):
            v = np.asarray(character, dtype=np.float64) if character is not None else None
            if v is not None and v.shape == (e, n, k):
                if not np.all(np.isfinite(v)):
                    raise InvalidParameterError("character: every weight must be finite")
                arr = np.ascontiguousarray(v, dtype=np.float32)
        if arr is None:
            per = characters_array(character, self.agents, self.reward_component_names, self._defaults)
            arr = np.ascontiguousarray(np.broadcast_to(per, (e, n, k)), dtype=np.float32)
        self._core.set_characters(arr)
        self.characters = arr

    def __repr__(self) -> str:
        return f"eftb.VecEnv({self.env_id!r}, num_envs={self.num_envs})"
