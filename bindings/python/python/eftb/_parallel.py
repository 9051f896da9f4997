"""EFT-Bench environments as PettingZoo ``ParallelEnv`` s."""

from __future__ import annotations

import secrets
import warnings
from typing import Any, Mapping

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from . import _eftb
from ._common import (
    action_space,
    box_space,
    characters_array,
    check_seed,
    mix64,
    params_of,
    spec_of,
)
from .errors import InvalidParameterError, UnknownAgentError


class EftbParallelEnv(ParallelEnv):
    """One EFT-Bench environment as a PettingZoo ``ParallelEnv``.

    Build it with :func:`eftb.parallel_env`. Beyond the PettingZoo API:

    * ``infos[agent]`` has ``"reward_components"`` (float32 ``[K]``, named by
      ``reward_component_names``) and ``"fixed_reward"`` (float); the reward is
      ``character . reward_components + fixed_reward``.
    * ``characters`` (``[n_agents, K]``) is each agent's character; set it with
      ``set_character``.
    * ``state()`` is the global state (``state_space``), ``render()`` an SVG string for backends
      that draw (``render_mode="svg"``; the driving scenarios and the MPE ones).
    * ``fork()`` an independent copy, ``state_json()`` / ``set_state_json()`` the exact backend
      state, ``visible_agents(agent)``, ``action_mask(agent)``, ``episode_metrics()``.
    """

    def __init__(
        self,
        env_id: str,
        *,
        render_mode: str | None = None,
        character: Any = None,
        _core: Any = None,
        **params: Any,
    ) -> None:
        self._core = _core if _core is not None else _eftb.Core(env_id, params_of(params))
        spec = spec_of(self._core)
        self.env_id: str = env_id
        self.spec_info: dict[str, Any] = spec
        self.possible_agents: list[str] = [a["name"] for a in spec["agents"]]
        self.agents: list[str] = []
        self.reward_component_names: list[str] = list(spec["reward_components"])
        self.fixed_reward_name: str | None = spec.get("fixed_reward")
        self.max_steps: int = int(spec["max_steps"])
        self.gamma: float = float(spec["gamma"])
        self.teams: dict[str, str] = {a["name"]: a["team"] for a in spec["agents"]}
        self._observation_spaces = {
            a["name"]: box_space(a["observation"]) for a in spec["agents"]
        }
        self._action_spaces = {a["name"]: action_space(a["action"]) for a in spec["agents"]}
        state_dim = spec.get("global_state_dim")
        if state_dim is None:
            state_dim = sum(len(a["observation"]["low"]) for a in spec["agents"])
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(int(state_dim),), dtype=np.float32)
        self._can_render = bool(self._core.can_render())
        self.metadata = {
            "name": env_id,
            "render_modes": ["svg"] if self._can_render else [],
            "is_parallelizable": True,
        }
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InvalidParameterError(
                f"render_mode '{render_mode}': {env_id} supports "
                f"{self.metadata['render_modes'] or 'no rendering'}"
            )
        self.render_mode = render_mode
        self._defaults = np.array(
            [a["default_character"] for a in spec["agents"]], dtype=np.float32
        ).reshape(len(self.possible_agents), len(self.reward_component_names))
        self.characters: np.ndarray = self._defaults.copy()
        if character is not None and _core is None:
            self.set_character(character)
        self._seed: int | None = None
        self._episode = 0

    # ---- spaces ----

    def observation_space(self, agent: str) -> spaces.Space:
        try:
            return self._observation_spaces[agent]
        except KeyError:
            raise UnknownAgentError(self._unknown(agent)) from None

    def action_space(self, agent: str) -> spaces.Space:
        try:
            return self._action_spaces[agent]
        except KeyError:
            raise UnknownAgentError(self._unknown(agent)) from None

    def _unknown(self, agent: Any) -> str:
        return f"unknown agent {agent!r}; agents: {', '.join(self.possible_agents)}"

    # ---- the PettingZoo API ----

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """Start an episode. ``seed`` makes it reproducible; without one the next seed is
        derived from the last one given (or drawn at random if none was ever given)."""
        if seed is not None:
            self._seed = check_seed(seed)
            self._episode = 0
            s = self._seed
        else:
            if self._seed is None:
                self._seed = secrets.randbits(64)
            self._episode += 1
            s = mix64(self._seed ^ mix64(self._episode))
        obs, infos = self._core.reset(s)
        self.agents = self._core.live_agents()
        return obs, infos

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """One step. ``actions`` has one entry per live agent (``self.agents``): a float32 array
        for a ``Box``, an int for a ``Discrete``, ``{"continuous": array, "discrete": int}``
        for a ``Dict``. Returns PettingZoo's five dicts, keyed by the agents that were live."""
        obs, rew, term, trunc, infos, live = self._core.step_parallel(actions)
        self.agents = live
        return obs, rew, term, trunc, infos

    def state(self) -> np.ndarray:
        """The global state (float32, ``state_space.shape``)."""
        return self._core.global_state()

    def render(self) -> str | None:
        """An SVG picture of the current state when ``render_mode="svg"``, else ``None``."""
        if self.render_mode is None:
            warnings.warn(
                "render() called without a render_mode; build with render_mode='svg'"
                + ("" if self._can_render else f" (which {self.env_id} does not support)"),
                stacklevel=2,
            )
            return None
        return self._core.render_svg()

    def close(self) -> None:
        """Nothing to release (the environment is freed with the object)."""

    # ---- EFT-Bench extras ----

    def set_character(self, character: Any) -> None:
        """Set the characters: one vector of ``K`` weights for every agent, a dict
        ``{agent: weights}`` (others keep their current character), or ``[n_agents, K]``."""
        base = self.characters if isinstance(character, Mapping) else self._defaults
        c = characters_array(
            character, self.possible_agents, self.reward_component_names, base
        )
        self._core.set_characters(c)
        self.characters = c

    def fork(self) -> EftbParallelEnv:
        """An independent copy: same state, random stream and characters."""
        twin = EftbParallelEnv(self.env_id, render_mode=self.render_mode, _core=self._core.fork())
        twin.characters = self.characters.copy()
        twin.agents = list(self.agents)
        twin._seed, twin._episode = self._seed, self._episode
        return twin

    def state_json(self) -> str:
        """The exact backend state as JSON (the harness's ``Env::state``)."""
        return self._core.state_json()

    def set_state_json(self, state: str) -> dict[str, np.ndarray]:
        """Restore a state from ``state_json``; returns every agent's observation."""
        self._core.set_state_json(state)
        self.agents = self._core.live_agents()
        return self._core.observations()

    def visible_agents(self, agent: str) -> list[str]:
        """The agents ``agent`` observes now."""
        return self._core.visible_agents(agent)

    def action_mask(self, agent: str) -> np.ndarray | None:
        """int8 mask over the discrete choices (1 = allowed), ``None`` without a discrete part."""
        return self._core.action_mask(agent)

    def episode_metrics(self) -> dict[str, float]:
        """The backend's named metrics of the episode so far."""
        return dict(self._core.episode_metrics())

    @property
    def step_count(self) -> int:
        return int(self._core.step_count())

    def __repr__(self) -> str:
        return f"eftb.parallel_env({self.env_id!r})"


def parallel_env(
    env_id: str, *, render_mode: str | None = None, character: Any = None, **params: Any
) -> EftbParallelEnv:
    """An EFT-Bench environment as a PettingZoo ``ParallelEnv``.

    ``env_id`` is one of :func:`eftb.list_envs` (``mpe/simple_spread``, ``driving/ring``,
    ``toy/line``, ...); keyword arguments are its parameters (``N=4``,
    ``continuous_actions=True``, ``v_star=[20, 30]``); unknown ones raise
    :class:`eftb.UnknownParameterError`. ``character`` sets each agent's reward weights (see
    :meth:`EftbParallelEnv.set_character`); the default reproduces the original reward.
    """
    return EftbParallelEnv(env_id, render_mode=render_mode, character=character, **params)


def env(env_id: str, **kwargs: Any):
    """The same environment as a PettingZoo ``AECEnv`` (``parallel_to_aec`` of
    :func:`parallel_env`)."""
    return parallel_to_aec(parallel_env(env_id, **kwargs))
