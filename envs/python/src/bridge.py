"""Python half of the eftb-python bridge (embedded in the Rust crate, loaded as `eftb_bridge`).

Each adapter wraps one environment and presents the same small protocol to Rust:

* `describe()` -> dict: agents (name, team, spaces, default character), reward component names,
  fixed term name, max_steps, resolved parameters;
* `reset(seed)` and `step(actions)`, where `actions` is a list with one `(continuous, discrete)`
  pair per agent (`continuous` a float32 array or None, `discrete` an int or None);
* both return `(obs, comps, native, term, trunc, visible)`: `obs` a list with each agent's
  observation as the env gave it (None where the env gave none; Rust reads numpy float32
  arrays directly and converts anything else with `flat32`), `comps` a list of floats (per agent
  its K reward components, then its fixed term), `native` each agent's reward as the original
  environment defines it, `term`/`trunc` each agent's flags (once set they stay set), and
  `visible` a list of lists (agent i's visible agents) or None when unchanged.
  Plain Python lists are cheaper to fill and to read from Rust than small numpy arrays;
* `fork()` -> an independent deep copy (same state, same random stream).

Exceptions propagate to Rust, which turns them into `EnvError::Backend` with the traceback.

The adapters: `PzAdapter` (PettingZoo ParallelEnv) here; `HighwayAdapter` in `highway.py`, loaded as
`eftb_highway` right after this module; `SmaxAdapter` in `smax.py` (`eftb_smax`). SUMO has its own
Python half, `sumo.py` (`eftb_sumo`).
"""

import copy
import importlib
import inspect
import threading

import numpy as np

_F32 = np.float32

# Building an adapter imports its environment's packages the first time. Two Rust threads doing
# that at once (cargo's parallel tests, a suite's jobs) can break a package with circular imports:
# importlib's deadlock avoidance hands one thread the other's half-initialised module
# (pettingzoo 1.27: "cannot import name 'aec_to_parallel' from partially initialized module").
# Rust builds every adapter through `build`, one at a time per process. Waiting on the lock
# releases the GIL, so a thread holding it never waits on a thread waiting for it.
_BUILD_LOCK = threading.RLock()


def build(factory, *args):
    """`factory(*args)` under the process-wide build lock (see `_BUILD_LOCK`)."""
    with _BUILD_LOCK:
        return factory(*args)


# ---------------------------------------------------------------- deep copies that keep state

def _ezpickle_deepcopy(self, memo):
    """Deep-copy an EzPickle object's state.

    gymnasium's EzPickle pickles an environment as its constructor arguments, and `copy.deepcopy`
    goes through pickling's protocol, so a plain deepcopy of, say, an mpe2 env is a *fresh* env
    built from the same arguments: the episode is lost. For forking we need the state itself.
    """
    cls = type(self)
    new = cls.__new__(cls)
    memo[id(self)] = new
    for key, value in self.__dict__.items():
        new.__dict__[key] = copy.deepcopy(value, memo)
    return new


def _install_deepcopy():
    try:
        from gymnasium.utils import EzPickle
    except ImportError:  # pragma: no cover - gymnasium is pinned in requirements-python.txt
        return
    if getattr(EzPickle, "__deepcopy__", None) is not _ezpickle_deepcopy:
        EzPickle.__deepcopy__ = _ezpickle_deepcopy


_install_deepcopy()


def _render_memo(root):
    """Rendering resources (pygame surfaces, fonts) are shared by forks rather than copied: they
    hold no simulation state and pygame cannot copy fonts. Walks the wrapper chain of `root`."""
    memo = {}
    seen = set()
    todo = [root]
    while todo:
        obj = todo.pop()
        if id(obj) in seen or not hasattr(obj, "__dict__"):
            continue
        seen.add(id(obj))
        for key, value in vars(obj).items():
            module = type(value).__module__ or ""
            if module.startswith("pygame"):
                memo[id(value)] = value
            elif key in ("env", "aec_env", "_env", "unwrapped"):
                todo.append(value)
    return memo


# ---------------------------------------------------------------- spaces

def _box_bounds(space, what):
    low = np.asarray(space.low, dtype=np.float64).ravel()
    high = np.asarray(space.high, dtype=np.float64).ravel()
    return [float(v) for v in low], [float(v) for v in high]


def _obs_space(space, agent):
    """Map an observation space onto a box: Box as is (flattened), Discrete to one value,
    MultiDiscrete and MultiBinary to one value per entry."""
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        return _box_bounds(space, "observation")
    if isinstance(space, spaces.Discrete):
        return [float(space.start)], [float(space.start + space.n - 1)]
    if isinstance(space, spaces.MultiDiscrete):
        nvec = np.asarray(space.nvec).ravel()
        start = np.asarray(getattr(space, "start", np.zeros_like(nvec))).ravel()
        return [float(s) for s in start], [float(s + n - 1) for s, n in zip(start, nvec)]
    if isinstance(space, spaces.MultiBinary):
        n = int(np.prod(space.shape))
        return [0.0] * n, [1.0] * n
    raise TypeError(
        f"agent {agent!r}: observation space {space!r} is not supported "
        "(supported: Box, Discrete, MultiDiscrete, MultiBinary)"
    )


def _act_space(space, agent):
    """Map an action space onto the contract's hybrid space: Box -> continuous part, Discrete ->
    discrete part. The null action is 0 clipped into the box, or the first discrete choice
    (PettingZoo's convention for "no action", as in MPE)."""
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        low, high = _box_bounds(space, "action")
        if not all(np.isfinite(low)) or not all(np.isfinite(high)):
            raise TypeError(f"agent {agent!r}: action box {space!r} is unbounded")
        null = [float(min(max(0.0, lo), hi)) for lo, hi in zip(low, high)]
        return {
            "low": low,
            "high": high,
            "disc_n": None,
            "disc_start": None,
            "null_cont": null,
            "null_disc": None,
        }
    if isinstance(space, spaces.Discrete):
        return {
            "low": None,
            "high": None,
            "disc_n": int(space.n),
            "disc_start": int(space.start),
            "null_cont": [],
            "null_disc": int(space.start),
        }
    raise TypeError(
        f"agent {agent!r}: action space {space!r} is not supported (supported: Box, Discrete)"
    )


def _team(name):
    head, _, tail = name.rpartition("_")
    return head if head and tail.isdigit() else name


def _converter(space):
    """A function (continuous, discrete) -> the environment's own action value for one agent,
    made once per agent. Rust hands over a 1-D float32 array of the box's length (already
    checked against the bounds) or an int."""
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        shape, dtype = tuple(space.shape), np.dtype(space.dtype)
        if len(shape) == 1 and dtype == _F32:
            return lambda continuous, discrete: continuous
        return lambda continuous, discrete: np.asarray(continuous, dtype=dtype).reshape(shape)
    return lambda continuous, discrete: discrete


# ---------------------------------------------------------------- common buffers

def flat32(value):
    """An observation as a contiguous 1-D float32 array."""
    return np.ascontiguousarray(value, dtype=_F32).ravel()


class _Adapter:
    def _alloc(self, n, n_components):
        self.n = n
        self.k = n_components
        self.term = [False] * n
        self.trunc = [False] * n
        self.t = 0

    def _done(self, i):
        return self.term[i] or self.trunc[i]

    def _clear(self):
        self.term = [False] * self.n
        self.trunc = [False] * self.n
        self.t = 0

    # Adapter attributes that never change after construction: forks share them.
    _STATIC = ("_agents", "names", "index", "params", "convert", "cfg_params", "reward_names",
               "components")

    def fork(self):
        memo = _render_memo(self.env)
        for key in self._STATIC:
            value = self.__dict__.get(key)
            if value is not None:
                memo[id(value)] = value
        return copy.deepcopy(self, memo)


# ---------------------------------------------------------------- PettingZoo ParallelEnv

def _signature_params(fn):
    """Named keyword parameters a constructor accepts, or None when it takes **kwargs only."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return None
    names = [
        p.name
        for p in sig.parameters.values()
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name != "self"
    ]
    if not names and any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
        return None
    defaults = {
        p.name: p.default
        for p in sig.parameters.values()
        if p.name in names and p.default is not inspect.Parameter.empty
    }
    return names, defaults


def _state_dim(env):
    """The size of a ParallelEnv's `state()`, or None when it has none (no `state_space`, or not
    a Box): then the bridge's global state is the concatenated observations."""
    space = getattr(env, "state_space", None)
    if space is None or not callable(getattr(env, "state", None)):
        return None
    shape = getattr(space, "shape", None)
    if not shape:
        return None
    return int(np.prod(shape))


class UnknownKwarg(Exception):
    """A `--param` key the constructor does not take (Rust maps it to UnknownParameter)."""

    def __init__(self, name, allowed):
        super().__init__(name, allowed)
        self.name = name
        self.allowed = allowed


class PzAdapter(_Adapter):
    """Any PettingZoo ParallelEnv, built as `module.ctor(**kwargs)`."""

    def __init__(self, env_id, module, ctor, kwargs, max_steps):
        mod = importlib.import_module(module)
        if not hasattr(mod, ctor):
            raise AttributeError(f"module {module!r} has no constructor {ctor!r}")
        fn = getattr(mod, ctor)
        # PettingZoo's parallel_env(**kwargs) wrappers hide the real signature; mpe2-style
        # modules keep it on raw_env.
        sig = _signature_params(fn)
        if sig is None and hasattr(mod, "raw_env"):
            sig = _signature_params(mod.raw_env.__init__)
        resolved = {}
        if sig is not None:
            names, defaults = sig
            for key in kwargs:
                if key not in names:
                    raise UnknownKwarg(key, names)
            resolved.update({k: v for k, v in defaults.items()})
        resolved.update(kwargs)
        self.env_id = env_id
        self.env = fn(**kwargs)
        self.names = list(self.env.possible_agents)
        self.obs_spaces = [self.env.observation_space(a) for a in self.names]
        self.act_spaces = [self.env.action_space(a) for a in self.names]
        limit = max_steps
        if limit is None:
            limit = getattr(getattr(self.env, "unwrapped", self.env), "max_cycles", None)
        if limit is None:
            limit = getattr(self.env, "max_cycles", None)
        if limit is None:
            raise ValueError(
                f"{env_id}: the environment has no max_cycles; give the episode length with "
                "--param bridge.max_steps=N"
            )
        self.max_steps = int(limit)
        self.params = [(k, repr(v)) for k, v in sorted(resolved.items())]
        self._agents = []
        for name, osp, asp in zip(self.names, self.obs_spaces, self.act_spaces):
            low, high = _obs_space(osp, name)
            act = _act_space(asp, name)
            self._agents.append(
                {
                    "name": str(name),
                    "team": _team(str(name)),
                    "obs_low": low,
                    "obs_high": high,
                    "default_character": [1.0],
                    **act,
                }
            )
        self._alloc(len(self._agents), 1)
        self.index = {name: i for i, name in enumerate(self.names)}
        self.convert = [_converter(space) for space in self.act_spaces]
        self.state_dim = _state_dim(self.env)

    def describe(self):
        return {
            "agents": self._agents,
            "components": ["reward"],
            "fixed": None,
            "max_steps": self.max_steps,
            "params": self.params,
            "state_dim": self.state_dim,
        }

    def state(self):
        """The ParallelEnv's global state (only called when it has one)."""
        return flat32(self.env.state())

    def reset(self, seed):
        obs, _infos = self.env.reset(seed=int(seed))
        self._clear()
        zeros = [0.0] * self.n
        return (
            [obs.get(name) for name in self.names],
            [0.0] * (2 * self.n),
            zeros,
            self.term,
            self.trunc,
            None,
        )

    def step(self, actions):
        # The hot path: kept lean (the benchmark holds the bridge to a few percent of a step).
        env = self.env
        live = list(env.agents)
        index, convert = self.index, self.convert
        joint = {}
        for name in live:
            i = index[name]
            joint[name] = convert[i](*actions[i])
        obs, rewards, terms, truncs, _infos = env.step(joint)
        self.t += 1
        native = [rewards.get(name, 0.0) for name in self.names]
        comps = [0.0] * (2 * self.n)
        comps[0::2] = native
        term, trunc = self.term, self.trunc
        if any(terms.values()):
            for name, v in terms.items():
                if v:
                    term[index[name]] = True
        if any(truncs.values()):
            for name, v in truncs.items():
                if v:
                    trunc[index[name]] = True
        if self.t >= self.max_steps:
            for i in range(self.n):
                if not term[i]:
                    trunc[i] = True
        # An agent the env removed without saying why is done: count it as terminated.
        if len(env.agents) < len(live):
            remaining = set(env.agents)
            for name in live:
                i = index[name]
                if name not in remaining and not self._done(i):
                    term[i] = True
        return [obs.get(name) for name in self.names], comps, native, term, trunc, None
