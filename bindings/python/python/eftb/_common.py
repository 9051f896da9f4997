"""Helpers shared by the PettingZoo environment and the VecEnv: parameters, spaces, seeds."""

from __future__ import annotations

import json
import math
from typing import Any, Mapping

import numpy as np
from gymnasium import spaces

from . import _eftb
from .errors import InvalidParameterError

_MASK64 = (1 << 64) - 1


def param_value(key: str, value: Any) -> str:
    """A keyword argument as the Rust parameter string (``true``, ``0.5``, ``20,30``, ``none``)."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if value is None:
        return "none"
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (list, tuple, np.ndarray)):
        return ",".join(param_value(key, v) for v in list(value))
    raise InvalidParameterError(
        f"parameter '{key}': expected a bool, number, string, None or a list of numbers, "
        f"got {type(value).__name__}"
    )


def params_of(params: Mapping[str, Any]) -> dict[str, str]:
    return {str(k): param_value(str(k), v) for k, v in params.items()}


def _bounds(values: list[Any], fill: float) -> np.ndarray:
    # The spec's JSON writes an infinite bound as "inf" / "-inf" (older versions: null).
    return np.array(
        [fill if v is None else (float(v) if isinstance(v, str) else v) for v in values],
        dtype=np.float32,
    )


def box_space(b: Mapping[str, Any]) -> spaces.Box:
    low = _bounds(b["low"], -math.inf)
    high = _bounds(b["high"], math.inf)
    return spaces.Box(low=low, high=high, dtype=np.float32)


def action_space(a: Mapping[str, Any]) -> spaces.Space:
    """The gymnasium space of a hybrid action space.

    * continuous only: ``Box(low, high, float32)``;
    * discrete only: ``Discrete(n, start=start)`` (the paper's ``{-W..W}`` is
      ``Discrete(2W + 1, start=-W)``);
    * both: ``Dict({"continuous": Box, "discrete": Discrete})``.
    """
    cont = a.get("continuous")
    disc = a.get("discrete")
    parts: dict[str, spaces.Space] = {}
    if cont is not None:
        parts["continuous"] = box_space(cont)
    if disc is not None:
        parts["discrete"] = spaces.Discrete(int(disc["n"]), start=int(disc["start"]))
    if len(parts) == 2:
        return spaces.Dict(parts)
    if len(parts) == 1:
        return next(iter(parts.values()))
    return spaces.Box(low=0.0, high=0.0, shape=(0,), dtype=np.float32)


def spec_of(core: Any) -> dict[str, Any]:
    return json.loads(core.spec_json())


def mix64(z: int) -> int:
    """splitmix64's finaliser (derives the next seed of `reset()` without a seed)."""
    z = (z + 0x9E3779B97F4A7C15) & _MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return z ^ (z >> 31)


def check_seed(seed: Any) -> int:
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise InvalidParameterError(f"seed: expected a non-negative integer, got {seed!r}")
    s = int(seed)
    if s < 0 or s > _MASK64:
        raise InvalidParameterError(f"seed: expected an integer in [0, 2**64), got {s}")
    return s


def characters_array(
    character: Any, agents: list[str], components: list[str], defaults: np.ndarray
) -> np.ndarray:
    """``[n_agents, K]`` characters from None, one vector for all, a dict per agent, or an array."""
    n, k = defaults.shape
    if character is None:
        return defaults.copy()
    out = defaults.copy()
    if isinstance(character, Mapping):
        for name, c in character.items():
            if name not in agents:
                raise InvalidParameterError(
                    f"character: unknown agent '{name}'; agents: {', '.join(agents)}"
                )
            v = np.asarray(c, dtype=np.float64)
            if v.shape != (k,):
                raise InvalidParameterError(
                    f"character of agent '{name}': expected {k} weights {components}, "
                    f"got shape {v.shape}"
                )
            out[agents.index(name)] = v
    else:
        try:
            v = np.asarray(character, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise InvalidParameterError(f"character: not numbers ({e})") from None
        if v.shape == (k,):
            out[:] = v
        elif v.shape == (n, k):
            out[:] = v
        else:
            raise InvalidParameterError(
                f"character: expected {k} weights {components} or shape ({n}, {k}), "
                f"got shape {v.shape}"
            )
    if not np.all(np.isfinite(out)):
        raise InvalidParameterError("character: every weight must be finite")
    return np.ascontiguousarray(out, dtype=np.float32)


def list_envs() -> list[str]:
    """Every environment id ``parallel_env`` and ``VecEnv`` accept."""
    return [e["id"] for e in _eftb.list_envs()]


def describe_envs() -> list[dict[str, Any]]:
    """Every environment with its description and parameters (name, default, allowed, meaning)."""
    return list(_eftb.list_envs())
