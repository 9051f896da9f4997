"""Exceptions raised by eftb.

Every error an EFT-Bench environment reports is an :class:`EnvError`. The subclasses also derive
from the builtin exception Python code usually catches for that kind of mistake, so
``except ValueError`` and ``except KeyError`` work as expected:

========================= ============================== =======================================
class                     also a                         raised for
========================= ============================== =======================================
``ActionError``           ``ValueError``                 a wrong action shape, dtype, length, a
                                                         NaN, a value out of range, a missing
                                                         agent
``UnknownAgentError``     ``ActionError``, ``KeyError``  an agent name the environment lacks
``UnknownEnvError``       ``KeyError``                   an environment id that does not exist
``UnknownParameterError`` ``KeyError``                   a parameter the environment does not take
``InvalidParameterError`` ``ValueError``                 a parameter value out of range/malformed
``EpisodeFinishedError``  ``RuntimeError``               stepping after every agent is done
``NotResetError``         ``RuntimeError``               stepping before ``reset``
``StateError``            ``ValueError``                 a malformed state for ``set_state``
========================= ============================== =======================================

Messages name the agent and the action field (``continuous`` / ``discrete``) where one is at
fault, e.g. ``agent 'agent_1', field 'continuous': agent 1: continuous action[0] is NaN, which
is not finite``.
"""

from __future__ import annotations

__all__ = [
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


class EnvError(Exception):
    """Base class of every error an EFT-Bench environment reports."""

    def __str__(self) -> str:  # KeyError would quote the message; keep it plain.
        return str(self.args[0]) if self.args else ""


class ActionError(EnvError, ValueError):
    """A malformed action: shape, dtype, length, NaN, out of range, or missing."""


class UnknownAgentError(ActionError, KeyError):
    """An agent name the environment does not have."""


class UnknownEnvError(EnvError, KeyError):
    """An environment id that is not registered (see ``eftb.list_envs()``)."""


class UnknownParameterError(EnvError, KeyError):
    """A parameter the environment does not take; the message lists the allowed ones."""


class InvalidParameterError(EnvError, ValueError):
    """A parameter value that is out of range or malformed; the message says what is allowed."""


class EpisodeFinishedError(EnvError, RuntimeError):
    """``step`` after every agent terminated or truncated; call ``reset`` first."""


class NotResetError(EnvError, RuntimeError):
    """``step`` (or an observation) before the first ``reset``."""


class StateError(EnvError, ValueError):
    """A state given to ``set_state`` that the backend cannot restore."""
