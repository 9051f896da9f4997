"""highway-env's adapter behind the bridge's protocol (see `eftb_bridge`'s docstring).

Embedded in the Rust crate and loaded as `eftb_highway` right after `eftb_bridge`, whose adapter
base class, space readers and action converters it uses. highway-env itself is imported only when
a `highway/<id>` environment is built.
"""

import importlib

import numpy as np

from eftb_bridge import UnknownKwarg, _Adapter, _act_space, _converter, _obs_space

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
