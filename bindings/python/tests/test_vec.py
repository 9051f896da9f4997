"""eftb.VecEnv: shapes, auto-reset, determinism across thread counts, agreement with
parallel_env."""

from __future__ import annotations

import numpy as np
import pytest

import eftb


def random_actions(v: eftb.VecEnv, rng: np.random.Generator):
    e, n = v.num_envs, v.n_agents
    cont = disc = None
    if v.has_continuous:
        lo = min(float(v.action_spaces[a]["continuous"].low.min()) if v.has_discrete else float(v.action_spaces[a].low.min()) for a in v.agents)
        hi = max(float(v.action_spaces[a]["continuous"].high.max()) if v.has_discrete else float(v.action_spaces[a].high.max()) for a in v.agents)
        cont = rng.uniform(lo, hi, size=(e, n, v.action_dim)).astype(np.float32)
    if v.has_discrete:
        sp = [v.action_spaces[a]["discrete"] if v.has_continuous else v.action_spaces[a] for a in v.agents]
        disc = np.stack([rng.integers(s.start, s.start + s.n, size=e) for s in sp], axis=1)
    if cont is not None and disc is not None:
        return {"continuous": cont, "discrete": disc}
    return cont if cont is not None else disc


def rollout(env_id, num_envs, steps, num_threads, seed=7, **params):
    v = eftb.VecEnv(env_id, num_envs, seed=seed, num_threads=num_threads, **params)
    assert v.num_threads == num_threads
    rng = np.random.default_rng(0)
    out = [v.reset()]
    for _ in range(steps):
        out.extend(v.step(random_actions(v, rng)))
        out.append(v.final_observations())
        out.append(v.reward_components())
    return out


@pytest.mark.parametrize(
    "env_id,params",
    [
        ("mpe/simple_spread", {"max_cycles": 7}),
        ("mpe/simple_tag", {"max_cycles": 5, "continuous_actions": True}),
        ("driving/ring", {"horizon": 6, "warmup_steps": 0}),
        ("toy/line", {}),
    ],
)
def test_one_and_two_threads_give_identical_results(env_id, params):
    # 1: the calling thread; 2: halves on the caller and the spinning partner; 3: rayon's pool.
    a = rollout(env_id, 33, 15, 1, **params)
    for threads in (2, 3):
        b = rollout(env_id, 33, 15, threads, **params)
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert x.dtype == y.dtype
            np.testing.assert_array_equal(x, y)


def test_shapes_dtypes_and_auto_reset():
    v = eftb.VecEnv("mpe/simple_spread", 5, seed=1, max_cycles=4)
    obs = v.reset()
    assert obs.shape == (5, 3, 18) and obs.dtype == np.float32
    for t in range(4):
        obs, rew, term, trunc, done = v.step(np.zeros((5, 3), np.int64))
        assert rew.shape == (5, 3) and rew.dtype == np.float32
        assert term.dtype == np.bool_ and trunc.shape == (5, 3) and done.shape == (5,)
    assert done.all() and trunc.all() and not term.any()
    assert (v.step_counts() == 0).all()
    # After the reset, the returned observation is the new episode's first one.
    fresh = eftb.parallel_env("mpe/simple_spread", max_cycles=4)
    o, _ = fresh.reset(seed=eftb.episode_seed(1, 2, 1))
    np.testing.assert_array_equal(obs[2], np.stack([o[a] for a in fresh.possible_agents]))
    assert not np.array_equal(v.final_observations()[2], obs[2])


def test_each_copy_replays_in_parallel_env():
    seed, e_n, steps = 11, 4, 30  # crosses an episode boundary (max_cycles 25)
    v = eftb.VecEnv("mpe/simple_spread", e_n, seed=seed, continuous_actions=True)
    envs = [eftb.parallel_env("mpe/simple_spread", continuous_actions=True) for _ in range(e_n)]
    episode = [0] * e_n
    obs = v.reset()
    for e, env in enumerate(envs):
        o, _ = env.reset(seed=eftb.episode_seed(seed, e, 0))
        np.testing.assert_array_equal(obs[e], np.stack([o[a] for a in env.possible_agents]))
    rng = np.random.default_rng(3)
    for _ in range(steps):
        act = rng.uniform(0, 1, size=(e_n, 3, 5)).astype(np.float32)
        obs, rew, _, trunc, done = v.step(act)
        for e, env in enumerate(envs):
            o, r, _, tr, _ = env.step({a: act[e, i] for i, a in enumerate(env.possible_agents)})
            names = env.possible_agents
            np.testing.assert_array_equal(rew[e], np.array([r[a] for a in names], np.float32))
            np.testing.assert_array_equal(trunc[e], [tr[a] for a in names])
            if done[e]:
                np.testing.assert_array_equal(
                    v.final_observations()[e], np.stack([o[a] for a in names])
                )
                episode[e] += 1
                o, _ = env.reset(seed=eftb.episode_seed(seed, e, episode[e]))
            np.testing.assert_array_equal(obs[e], np.stack([o[a] for a in names]))
    assert all(k == 1 for k in episode)


def test_heterogeneous_agents_are_padded():
    v = eftb.VecEnv("mpe/simple_adversary", 3)
    obs = v.reset(seed=2)
    assert v.obs_dims == [8, 10, 10] and obs.shape == (3, 3, 10)
    assert (obs[:, 0, 8:] == 0).all()
    env = eftb.parallel_env("mpe/simple_adversary")
    o, _ = env.reset(seed=eftb.episode_seed(2, 1, 0))
    np.testing.assert_array_equal(obs[1, 0, :8], o["adversary_0"])


def test_characters_and_components():
    v = eftb.VecEnv("mpe/simple_spread", 2, character=[1.0, 0.0])
    v.reset()
    _, rew, *_ = v.step(np.ones((2, 3), np.int64))
    np.testing.assert_allclose(rew, v.reward_components()[..., 0], rtol=1e-6)
    chars = np.zeros((2, 3, 2), np.float32)
    chars[1, :, 1] = 3.0
    v.set_character(chars)
    _, rew, *_ = v.step(np.ones((2, 3), np.int64))
    np.testing.assert_allclose(rew[0], 0.0)
    np.testing.assert_allclose(rew[1], 3.0 * v.reward_components()[1, :, 1], rtol=1e-6)
    np.testing.assert_array_equal(v.fixed_rewards(), 0.0)
    assert v.global_states().shape == (2, 54)


def test_hybrid_actions_pair_and_dict():
    # The two spellings of a hybrid action are one action: two copies from the same seed, one
    # stepped with the pair and one with the dict, give the same outputs, step after step.
    a_env = eftb.VecEnv("driving/ring", 2, seed=3, horizon=10, warmup_steps=0)
    b_env = eftb.VecEnv("driving/ring", 2, seed=3, horizon=10, warmup_steps=0)
    np.testing.assert_array_equal(a_env.reset(), b_env.reset())
    n = a_env.n_agents
    rng = np.random.default_rng(0)
    for _ in range(4):
        cont = rng.uniform(-1.0, 1.0, (2, n, 1)).astype(np.float32)
        disc = rng.integers(-1, 2, (2, n)).astype(np.int64)
        a = a_env.step((cont, disc))
        b = b_env.step({"continuous": cont, "discrete": disc})
        assert a[0].shape == (2, n, 14)
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)
    # ... and a different action gives a different step.
    c = a_env.step((np.ones((2, n, 1), np.float32), np.zeros((2, n), np.int64)))
    d = b_env.step((-np.ones((2, n, 1), np.float32), np.zeros((2, n), np.int64)))
    assert not np.array_equal(c[0], d[0])
