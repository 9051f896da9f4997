"""EFT-Bench's Rust multi-agent environments for Python.

* :func:`parallel_env` -- any EFT-Bench environment as a PettingZoo ``ParallelEnv``
  (:func:`env` gives the ``AECEnv``);
* :class:`VecEnv` -- many copies at once, NumPy arrays in and out, stepped on all cores with the
  GIL released;
* :func:`list_envs` / :func:`describe_envs` -- the environment ids and their parameters.

Errors are :class:`EnvError` subclasses (see :mod:`eftb.errors`).

>>> import eftb
>>> env = eftb.parallel_env("mpe/simple_spread", N=3)
>>> obs, infos = env.reset(seed=0)
>>> sorted(obs)
['agent_0', 'agent_1', 'agent_2']
"""

from __future__ import annotations

from . import errors
from ._common import describe_envs, list_envs
from ._eftb import __version__, episode_seed
from ._parallel import EftbParallelEnv, env, parallel_env
from ._vec import VecEnv
from .errors import (
    ActionError,
    EnvError,
    EpisodeFinishedError,
    InvalidParameterError,
    NotResetError,
    StateError,
    UnknownAgentError,
    UnknownEnvError,
    UnknownParameterError,
)

__all__ = [
    "__version__",
    "parallel_env",
    "env",
    "EftbParallelEnv",
    "VecEnv",
    "list_envs",
    "episode_seed",
    "describe_envs",
    "errors",
    "EnvError",
    "ActionError",
    "UnknownAgentError",
    "UnknownEnvError",
    "UnknownParameterError",
    "InvalidParameterError",
    "EpisodeFinishedError",
    "NotResetError",
    "StateError",
]
