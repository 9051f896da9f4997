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


# ---------------------------------------------------------------- highway-env

# How each supported highway-env family forms its scalar reward from `_rewards()`, so that it can
# be written as `character . components`. Each has the shape
#     R = G * (sum_k w_k r_k - a) / (b - a)          (the lmap onto [0, 1], when it normalises)
# with w_k = config[name_k] and G = on_road, the vehicle's on-road flag (0 or 1). Components are
# G * r_k, and since G * on_road = on_road, the on_road component also carries the -a / (b - a)
# offset: R = sum_k (w_k / (b - a)) (G r_k) + (-a / (b - a)) G, exactly linear.
def _bounds_highway(cfg):
    if not cfg["normalize_reward"]:
        return None
    return cfg["collision_reward"], cfg["high_speed_reward"] + cfg["right_lane_reward"]


def _bounds_racetrack(cfg):
    return cfg["collision_reward"], 1.0


# Families with `controlled_vehicles` (multi-agent) whose reward has this shape. (roundabout and
# merge have it too, with a single ego vehicle; intersection and exit do not: they override or
# clip.)
_REWARD_FORMS = {
    "HighwayEnv": _bounds_highway,
    "RacetrackEnv": _bounds_racetrack,
}

_ACTION_SHORTHAND = {
    "discrete_meta": "DiscreteMetaAction",
    "continuous": "ContinuousAction",
    "discrete": "DiscreteAction",
}


def _set_dotted(cfg, dotted, value):
    keys = dotted.split(".")
    node = cfg
    for key in keys[:-1]:
        node = node.setdefault(key, {})
        if not isinstance(node, dict):
            raise UnknownKwarg(dotted, [])
    node[keys[-1]] = value


class HighwayAdapter(_Adapter):
    """A highway-env environment with `controlled_vehicles` agents (MultiAgentAction and
    MultiAgentObservation), per-vehicle reward components and per-vehicle crash termination."""

    def __init__(self, env_id, gym_id, params):
        import gymnasium as gym
        import highway_env  # noqa: F401  (registers the environments)

        spec = gym.spec(gym_id)
        module_name, _, class_name = spec.entry_point.partition(":")
        cls = getattr(importlib.import_module(module_name), class_name)
        form = None
        for klass in cls.__mro__:
            if klass.__name__ in _REWARD_FORMS:
                form = _REWARD_FORMS[klass.__name__]
                break
        if form is None:
            raise ValueError(
                f"{gym_id}: reward decomposition not supported for {cls.__name__}; supported "
                f"families: {', '.join(sorted(_REWARD_FORMS))}"
            )
        defaults = cls.default_config()
        for key, value in (spec.kwargs.get("config") or {}).items():
            defaults[key] = value
        agent_action = dict(defaults["action"])
        agent_obs = dict(defaults["observation"])
        if agent_action.get("type") == "MultiAgentAction":
            agent_action = dict(agent_action["action_config"])
        if agent_obs.get("type") == "MultiAgentObservation":
            agent_obs = dict(agent_obs["observation_config"])
        config = {}
        allowed = sorted(k for k in defaults if k not in ("action", "observation"))
        allowed_all = allowed + ["action", "action.<key>", "observation.<key>"]
        for key, value in params.items():
            if key == "action":
                if value not in _ACTION_SHORTHAND:
                    raise ValueError(
                        f"parameter 'action' = {value!r}: allowed "
                        f"{', '.join(sorted(_ACTION_SHORTHAND))}"
                    )
                agent_action = {"type": _ACTION_SHORTHAND[value]}
            elif key.startswith("action."):
                _set_dotted(agent_action, key[len("action."):], value)
            elif key.startswith("observation."):
                _set_dotted(agent_obs, key[len("observation."):], value)
            elif key in defaults and key not in ("action", "observation"):
                config[key] = value
            else:
                raise UnknownKwarg(key, allowed_all)
        kind = agent_action.get("type")
        if kind not in ("DiscreteMetaAction", "ContinuousAction", "DiscreteAction"):
            raise ValueError(
                f"action type {kind!r} is not supported (supported: DiscreteMetaAction, "
                "ContinuousAction, DiscreteAction)"
            )
        config["action"] = {"type": "MultiAgentAction", "action_config": agent_action}
        config["observation"] = {
            "type": "MultiAgentObservation",
            "observation_config": agent_obs,
        }
        self.env_id = env_id
        self.env = gym.make(gym_id, config=config).unwrapped
        cfg = self.env.config
        self.cfg_params = [
            (k, repr(cfg[k])) for k in sorted(params) if "." not in k and k in cfg
        ] + [(k, repr(v)) for k, v in sorted(params.items()) if k == "action" or "." in k]
        self.n_vehicles = len(self.env.controlled_vehicles)
        if self.n_vehicles < 1:
            raise ValueError(f"{gym_id}: no controlled vehicles")
        self.act_spaces = list(self.env.action_space.spaces)
        self.obs_spaces = list(self.env.observation_space.spaces)
        self.convert = [_converter(space) for space in self.act_spaces]
        self.action_kind = kind
        freq = cfg["policy_frequency"]
        self.max_steps = int(np.ceil(cfg["duration"] * freq - 1e-9))

        # Reward components: the family's `_rewards` names, in its order.
        first = self._with_first(0, lambda: self.env._rewards(self._null_native(0)))
        self.reward_names = list(first.keys())
        if "on_road_reward" not in self.reward_names:
            raise ValueError(f"{gym_id}: expected an on_road_reward term")
        self.on_road = self.reward_names.index("on_road_reward")
        bounds = form(cfg)
        if bounds is None:
            scale, offset = 1.0, 0.0
        else:
            a, b = bounds
            scale, offset = 1.0 / (b - a), -a / (b - a)
        character = [float(cfg.get(name, 0)) * scale for name in self.reward_names]
        character[self.on_road] += offset
        components = [n[: -len("_reward")] if n.endswith("_reward") else n for n in self.reward_names]
        self.components = components

        self._agents = []
        for i, (osp, asp) in enumerate(zip(self.obs_spaces, self.act_spaces)):
            low, high = _obs_space(osp, i)
            act = _act_space(asp, i)
            null = self._null_native(i)
            if act["disc_n"] is None:
                act["null_cont"] = [float(v) for v in null]
            else:
                act["null_disc"] = int(null)
            self._agents.append(
                {
                    "name": f"vehicle_{i}",
                    "team": "vehicle",
                    "obs_low": low,
                    "obs_high": high,
                    "default_character": character,
                    **act,
                }
            )
        self._alloc(len(self._agents), len(components))
        self.step_reward = 0.0

    def describe(self):
        return {
            "agents": self._agents,
            "components": self.components,
            "fixed": None,
            "max_steps": self.max_steps,
            "params": self.cfg_params,
            "state_dim": None,
        }

    def _null_native(self, i):
        space = self.act_spaces[i]
        if self.action_kind == "DiscreteMetaAction":
            return 1  # IDLE
        if self.action_kind == "DiscreteAction":
            return int(space.n // 2)  # the middle of the grid: zero throttle and steering
        return np.zeros(space.shape, dtype=space.dtype)

    def _with_first(self, i, fn):
        """Run fn with controlled vehicle i in first place, where the env's `_rewards`,
        `_reward` and `_is_terminated` look (they only consider `self.vehicle`)."""
        env = self.env
        original = env.controlled_vehicles
        if i == 0:
            return fn()
        env.controlled_vehicles = [original[i]] + [v for j, v in enumerate(original) if j != i]
        try:
            return fn()
        finally:
            env.controlled_vehicles = original

    def _visible(self):
        env = self.env
        vehicles = env.controlled_vehicles
        ids = {id(v): j for j, v in enumerate(vehicles)}
        types = getattr(env.observation_type, "agents_observation_types", [])
        visible = []
        for i, observer in enumerate(vehicles):
            ot = types[i] if i < len(types) else None
            count = getattr(ot, "vehicles_count", None)
            close = env.road.close_objects_to(
                observer,
                env.PERCEPTION_DISTANCE,
                count=(count - 1) if count else None,
                see_behind=getattr(ot, "see_behind", True),
                sort=getattr(ot, "order", "sorted") == "sorted",
                vehicles_only=not getattr(ot, "include_obstacles", True),
            )
            seen = sorted({ids[id(v)] for v in close if id(v) in ids} - {i})
            visible.append(seen)
        return visible

    def _score(self, natives, already_done):
        """Per-vehicle components, native rewards and flags, through the env's own functions."""
        env = self.env
        n, k = self.n, self.k
        w = k + 1
        comps = [0.0] * (n * w)
        native = [0.0] * n
        for i in range(n):
            if already_done[i]:
                continue
            act = natives[i]

            def evaluate():
                terms = env._rewards(act)
                return (
                    [float(terms[name]) for name in self.reward_names],
                    float(env._reward(act)),
                    bool(env._is_terminated()),
                    bool(env._is_truncated()),
                )

            values, reward, term, trunc = self._with_first(i, evaluate)
            gate = values[self.on_road]
            comps[i * w:i * w + k] = [v * gate for v in values]
            native[i] = reward
            if term:
                self.term[i] = True
            if trunc or self.t >= self.max_steps:
                self.trunc[i] = True
        return comps, native

    def reset(self, seed):
        obs, _info = self.env.reset(seed=int(seed))
        self._clear()
        self.step_reward = 0.0
        n = self.n
        return (
            list(obs),
            [0.0] * (n * (self.k + 1)),
            [0.0] * n,
            self.term,
            self.trunc,
            self._visible(),
        )

    def step(self, actions):
        already = [self._done(i) for i in range(self.n)]
        natives = []
        for i, (cont, disc) in enumerate(actions):
            if already[i]:
                natives.append(self._null_native(i))
            else:
                natives.append(self.convert[i](cont, disc))
        obs, reward, _term, _trunc, _info = self.env.step(tuple(natives))
        self.t += 1
        self.step_reward = float(reward)
        comps, native = self._score(natives, already)
        return list(obs), comps, native, self.term, self.trunc, self._visible()
