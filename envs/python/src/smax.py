"""SMAX (JaxMARL's JAX re-implementation of SMAC) behind the bridge's adapter protocol.

Embedded in the Rust crate and loaded as `eftb_smax` the first time a `smax/<map>` environment is
built (the other bridge environments never import jax). The protocol is `eftb_bridge`'s (see its
docstring), with two extra results after `visible`: each agent's available-action mask (a flat list
of bools, agent after agent) and the episode metrics (`describe()["metrics"]` names them).

How SMAX maps onto the contract:

* The agents are the allies (`ally_0..`); the enemies are SMAX's heuristic AI
  (`HeuristicEnemySMAX`), as SMAC's built-in AI is in the paper's StarCraft experiments.
* JaxMARL's API is functional: a state pytree and a PRNG key. `reset(seed)` starts from
  `PRNGKey(seed)`; every step splits the key once. A fork copies the adapter with the same state
  and key (jax arrays are immutable, so sharing them is a copy).
* The reward SMAX gives every ally, `damage + won_battle_bonus * win`, is split into the
  components `damage` (the enemies' health lost this step, each unit's loss as a fraction of its
  maximum, summed and divided by the number of enemies) and `win` (1 on the step the battle is
  won: every enemy dead and some ally alive); the default character is `[1, won_battle_bonus]`.
* A dead unit stays in the episode, as in SMAC: its mask allows only `stop` (4), its null action,
  and it keeps earning the team's reward (SMAX: "agents still get reward when they are dead").
  The episode ends for everyone at once: terminated when one side is wiped out, truncated at
  `max_steps`.
* The reset and the step are one jitted function each per configuration, compiled once per
  process and shared by every environment and fork with that configuration.
"""

import contextlib
import os
import sys

import numpy as np

_F32 = np.float32

# Movement actions 0..3, stop 4, then one attack action per enemy (SMAX's discrete encoding).
STOP = 4

# SMAX (and HeuristicEnemySMAX) constructor keywords a `--param` may set, with SMAX's defaults.
# Unit-type tables, the scenario itself and SMACv2 generation come from the map.
DEFAULTS = {
    "max_steps": 100,
    "won_battle_bonus": 1.0,
    "see_enemy_actions": True,
    "walls_cause_death": True,
    "world_steps_per_env_step": 8,
    "time_per_step": 1.0 / 16,
    "map_width": 32,
    "map_height": 32,
    "observation_type": "unit_list",
    "enemy_shoots": True,
    "attack_mode": "closest",
}

METRICS = ["won", "allies_alive", "enemies_alive"]


class MissingJaxmarl(Exception):
    """jaxmarl (or jax) cannot be imported from the venv (Rust turns it into a clear error)."""


class UnknownMap(Exception):
    """A map name SMAX does not know (Rust maps it to UnknownEnv with the known maps)."""

    def __init__(self, name, known):
        super().__init__(name, known)
        self.name = name
        self.known = known


class BadValue(Exception):
    """A `--param` value outside what SMAX allows (Rust maps it to InvalidParameter)."""

    def __init__(self, name, value, allowed):
        super().__init__(name, value, allowed)
        self.name = name
        self.value = value
        self.allowed = allowed


try:  # the bridge's own class, so that Rust maps it to UnknownParameter as for the others
    from eftb_bridge import UnknownKwarg
except ImportError:  # loaded outside eftb (scripts/bench_smax.py)
    class UnknownKwarg(Exception):
        def __init__(self, name, allowed):
            super().__init__(name, allowed)
            self.name = name
            self.allowed = allowed


_JAX = {}


@contextlib.contextmanager
def _quiet_stdout():
    """jaxmarl prints on import (straight to file descriptor 1, past `sys.stdout`), which would
    land in the middle of eftb's own output: send descriptor 1 to /dev/null meanwhile."""
    sys.stdout.flush()
    saved = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


def _jax():
    """Import jax and jaxmarl once, on the CPU, with jaxmarl's import chatter silenced."""
    if _JAX:
        return _JAX
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    try:
        with _quiet_stdout():
            import jax
            import jax.numpy as jnp
            from jaxmarl.environments.smax import HeuristicEnemySMAX
            from jaxmarl.environments.smax.smax_env import MAP_NAME_TO_SCENARIO
    except ImportError as e:
        raise MissingJaxmarl(str(e)) from e
    _JAX.update(jax=jax, jnp=jnp, env_cls=HeuristicEnemySMAX, maps=MAP_NAME_TO_SCENARIO)
    return _JAX


def known_maps():
    return sorted(_jax()["maps"])


def seed_key(seed):
    """`jax.random.PRNGKey(seed)` for any u64 seed: threefry's key is the seed's two 32-bit
    halves (what PRNGKey builds for seeds below 2**63), made here without int64 overflow."""
    seed = int(seed)
    return np.array([(seed >> 32) & 0xFFFFFFFF, seed & 0xFFFFFFFF], dtype=np.uint32)


class Kernel:
    """One SMAX configuration: the JaxMARL env and its jitted reset and step (and their batched
    `vmap`s, built on first use). Shared by all adapters with the same configuration."""

    def __init__(self, map_name, kwargs):
        J = _jax()
        jax, jnp = J["jax"], J["jnp"]
        scenario = J["maps"][map_name]
        env = J["env_cls"](scenario=scenario, **kwargs)
        self.env = env
        na, ne = env.num_allies, env.num_enemies
        self.n, self.n_enemies = na, ne
        self.n_actions = int(env.num_ally_actions)
        self.obs_dim = int(env.obs_size)
        self.state_dim = int(env.state_size)
        self.agents = list(env.agents)
        sight = env.unit_type_sight_ranges
        max_health = env.unit_type_health
        eye = jnp.eye(na, dtype=bool)

        def views(state, obs):
            inner = state.state
            avail = env.get_avail_actions(state)
            masks = jnp.stack([avail[a] for a in self.agents]).astype(bool)
            o = jnp.stack([obs[a] for a in self.agents]).astype(jnp.float32)
            pos = inner.unit_positions[:na]
            alive = inner.unit_alive
            dist = jnp.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
            seen = dist < sight[inner.unit_types[:na]][:, None]
            vis = seen & alive[:na, None] & alive[None, :na] & ~eye
            return o, obs["world_state"].astype(jnp.float32), masks, vis, alive

        def pack(o, ws, masks, vis, alive, damage, win, native, done):
            # One float32 vector, so that a step costs one device-to-host transfer.
            parts = [o, ws, masks, vis, alive, damage, win, native, done]
            return jnp.concatenate([jnp.ravel(p).astype(jnp.float32) for p in parts])

        def reset(key):
            key, k = jax.random.split(key)
            obs, state = env.reset(k)
            o, ws, masks, vis, alive = views(state, obs)
            zero = jnp.float32(0.0)
            return key, state, pack(o, ws, masks, vis, alive, zero, zero, zero, zero)

        def step(key, state, actions):
            key, k = jax.random.split(key)
            joint = {a: actions[i] for i, a in enumerate(self.agents)}
            obs, new, rewards, dones, _infos = env.step_env(k, state, joint)
            before, after = state.state, new.state
            # SMAX's compute_reward, in parts: damage and the win indicator.
            lost = (after.unit_health - before.unit_health) / max_health[after.unit_types]
            damage = jnp.abs(jnp.sum(lost[na:])) / ne
            win = jnp.all(~after.unit_alive[na:]) & jnp.any(after.unit_alive[:na])
            o, ws, masks, vis, alive = views(new, obs)
            native = rewards[self.agents[0]].astype(jnp.float32)
            return key, new, pack(o, ws, masks, vis, alive, damage, win, native,
                                  dones["__all__"])

        sizes = [na * self.obs_dim, self.state_dim, na * self.n_actions, na * na, na + ne,
                 1, 1, 1, 1]
        self.cuts = np.cumsum(sizes)[:-1].tolist()
        self.reset = jax.jit(reset)
        self.step = jax.jit(step)
        self._reset_raw, self._step_raw = reset, step
        self._batched = None

    def batched(self):
        """`vmap`ped reset and step over a leading batch axis (for the batching benchmark)."""
        if self._batched is None:
            jax = _jax()["jax"]
            self._batched = (jax.jit(jax.vmap(self._reset_raw)),
                             jax.jit(jax.vmap(self._step_raw)))
        return self._batched


_KERNELS = {}


def kernel(map_name, kwargs):
    maps = _jax()["maps"]
    if map_name not in maps:
        raise UnknownMap(map_name, sorted(maps))
    key = (map_name, tuple(sorted((k, repr(v)) for k, v in kwargs.items())))
    if key not in _KERNELS:
        _KERNELS[key] = Kernel(map_name, kwargs)
    return _KERNELS[key]


class SmaxAdapter:
    """`smax/<map>`: SMAX's allies against its heuristic enemy, discrete actions with masks."""

    def __init__(self, env_id, map_name, params):
        maps = _jax()["maps"]
        if map_name not in maps:
            raise UnknownMap(map_name, sorted(maps))
        kwargs = dict(DEFAULTS)
        for name, value in params.items():
            if name not in DEFAULTS:
                raise UnknownKwarg(name, sorted(DEFAULTS))
            kwargs[name] = value
        if kwargs["observation_type"] not in ("unit_list", "conic"):
            raise BadValue("observation_type", kwargs["observation_type"], "unit_list or conic")
        if kwargs["attack_mode"] not in ("closest", "random"):
            raise BadValue("attack_mode", kwargs["attack_mode"], "closest or random")
        # (The integer, boolean and positive parameters are checked in Rust, documented.rs.)
        v = kwargs["won_battle_bonus"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise BadValue("won_battle_bonus", v, "a finite number")
        kwargs["won_battle_bonus"] = float(v)
        kwargs["time_per_step"] = float(kwargs["time_per_step"])
        self.env_id = env_id
        self.map_name = map_name
        self.kernel = kernel(map_name, kwargs)
        self.bonus = kwargs["won_battle_bonus"]
        self.max_steps = kwargs["max_steps"]
        self.params = [(k, repr(v)) for k, v in sorted(kwargs.items())]
        self.n = self.kernel.n
        self.key = None
        self.jstate = None
        self.world_state = None
        self.t = 0
        self._set(None)

    def describe(self):
        k = self.kernel
        agents = []
        for i in range(k.n):
            agents.append({
                "name": k.agents[i],
                "team": "ally",
                "obs_low": [-1.0] * k.obs_dim,
                "obs_high": [1.0] * k.obs_dim,
                "default_character": [1.0, self.bonus],
                "low": None,
                "high": None,
                "disc_n": k.n_actions,
                "disc_start": 0,
                "null_cont": [],
                "null_disc": STOP,
            })
        return {
            "agents": agents,
            "components": ["damage", "win"],
            "fixed": None,
            "max_steps": self.max_steps,
            "params": self.params,
            "state_dim": k.state_dim,
            "metrics": METRICS,
            "masks": True,
        }

    def _set(self, out):
        """Turn one kernel output (numpy arrays) into the protocol's result tuple."""
        n = self.n
        if out is None:
            self.result = None
            self.term = [False] * n
            self.trunc = [False] * n
            return None
        k = self.kernel
        o, ws, masks, vis, alive, damage, win, native, done = np.split(out, k.cuts)
        o = o.reshape(n, k.obs_dim)
        vis = vis.reshape(n, n) > 0.5
        self.world_state = ws
        damage, win = float(damage[0]), float(win[0])
        comps = [damage, win, 0.0] * n
        allies = int(alive[:n].sum())
        enemies = int(alive[n:].sum())
        if done[0] > 0.5:
            over = allies == 0 or enemies == 0
            flags = [True] * n
            self.term = flags if over else [False] * n
            self.trunc = [False] * n if over else flags
        self.won = max(self.won, win)
        self.result = (
            list(o),
            comps,
            [float(native[0])] * n,
            self.term,
            self.trunc,
            [np.flatnonzero(row).tolist() for row in vis],
            (masks > 0.5).tolist(),
            [self.won, float(allies), float(enemies)],
        )
        return self.result

    def reset(self, seed):
        key, jstate, out = self.kernel.reset(seed_key(seed))
        self.key, self.jstate = key, jstate
        self.t = 0
        self.won = 0.0
        self._set(None)
        return self._set(np.asarray(out))

    def step(self, actions):
        a = np.fromiter((d for _c, d in actions), dtype=np.int32, count=self.n)
        key, jstate, out = self.kernel.step(self.key, self.jstate, a)
        self.key, self.jstate = key, jstate
        self.t += 1
        return self._set(np.asarray(out))

    def state(self):
        return self.world_state

    def fork(self):
        new = object.__new__(SmaxAdapter)
        new.__dict__.update(self.__dict__)
        new.term = list(self.term)
        new.trunc = list(self.trunc)
        return new
