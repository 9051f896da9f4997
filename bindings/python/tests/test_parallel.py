"""eftb.parallel_env against PettingZoo's own API and seed tests, and the EFT-Bench extras."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ENV_CASES, case_id
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test

import eftb


def test_every_registered_env_is_covered():
    assert {c[0] for c in ENV_CASES} == set(eftb.list_envs())


@pytest.mark.parametrize("case", ENV_CASES, ids=case_id)
def test_pettingzoo_parallel_api(case):
    env_id, params = case
    parallel_api_test(eftb.parallel_env(env_id, **params), num_cycles=100)


@pytest.mark.parametrize("case", ENV_CASES, ids=case_id)
def test_pettingzoo_parallel_seed(case):
    env_id, params = case
    parallel_seed_test(lambda: eftb.parallel_env(env_id, **params), num_cycles=50)


@pytest.mark.parametrize("case", ENV_CASES, ids=case_id)
def test_pettingzoo_aec_api_and_seed(case):
    env_id, params = case
    api_test(eftb.env(env_id, **params), num_cycles=50)
    seed_test(lambda: eftb.env(env_id, **params), num_cycles=20)


@pytest.mark.parametrize("case", ENV_CASES, ids=case_id)
def test_rewards_are_character_times_components_plus_fixed(case):
    env_id, params = case
    env = eftb.parallel_env(env_id, **params)
    env.reset(seed=3)
    for _ in range(10):
        if not env.agents:
            break
        acts = {a: env.action_space(a).sample() for a in env.agents}
        _, rew, _, _, infos = env.step(acts)
        for a, r in rew.items():
            i = env.possible_agents.index(a)
            comp = infos[a]["reward_components"]
            assert comp.shape == (len(env.reward_component_names),)
            want = float(np.dot(env.characters[i], comp)) + infos[a]["fixed_reward"]
            assert r == pytest.approx(want, rel=1e-5, abs=1e-5)


def test_character_changes_the_reward_and_is_checked():
    env = eftb.parallel_env("mpe/simple_spread", character=[1.0, 0.0])
    env.reset(seed=0)
    _, rew, _, _, infos = env.step({a: 0 for a in env.agents})
    for a in env.possible_agents:
        assert rew[a] == pytest.approx(float(infos[a]["reward_components"][0]), rel=1e-6)
    env.set_character({"agent_1": [0.0, 2.0]})
    _, rew, _, _, infos = env.step({a: 0 for a in env.agents})
    assert rew["agent_1"] == pytest.approx(2.0 * float(infos["agent_1"]["reward_components"][1]))
    assert rew["agent_0"] == pytest.approx(float(infos["agent_0"]["reward_components"][0]))
    with pytest.raises(ValueError, match="character"):
        env.set_character([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="unknown agent"):
        env.set_character({"nobody": [1.0, 0.0]})
    with pytest.raises(ValueError, match="finite"):
        env.set_character([np.nan, 0.0])


def test_default_character_reproduces_the_original_reward():
    # simple_spread's reward with local_ratio 0.5: 0.5 * distance + 0.5 * collision.
    env = eftb.parallel_env("mpe/simple_spread")
    env.reset(seed=1)
    _, rew, _, _, infos = env.step({a: 1 for a in env.agents})
    for a in env.possible_agents:
        c = infos[a]["reward_components"]
        assert rew[a] == pytest.approx(0.5 * float(c[0]) + 0.5 * float(c[1]), rel=1e-6)


def test_state_is_the_concatenated_observations_for_mpe():
    env = eftb.parallel_env("mpe/simple_adversary")
    obs, _ = env.reset(seed=5)
    s = env.state()
    assert s.dtype == np.float32 and s.shape == env.state_space.shape
    np.testing.assert_array_equal(s, np.concatenate([obs[a] for a in env.possible_agents]))


def test_spaces_and_hybrid_actions():
    env = eftb.parallel_env("driving/ring", horizon=10, warmup_steps=0)
    space = env.action_space("veh_0")
    assert set(space.spaces) == {"continuous", "discrete"}
    assert space["discrete"].start == -1 and space["discrete"].n == 3
    env.reset(seed=0)
    # The pair form works as well as the dict form.
    acts = {a: (np.zeros(1, np.float32), 0) for a in env.agents}
    obs, *_ = env.step(acts)
    for a, o in obs.items():
        assert env.observation_space(a).contains(o)
    assert env.step_count == 1


def test_render_svg_for_driving_and_mpe_and_refused_for_toy():
    env = eftb.parallel_env("driving/ring", render_mode="svg", horizon=10, warmup_steps=0)
    env.reset(seed=0)
    pic = env.render()
    assert pic.lstrip().startswith("<svg") and "</svg>" in pic
    spread = eftb.parallel_env("mpe/simple_spread", render_mode="svg")
    spread.reset(seed=0)
    pic = spread.render()
    assert pic.count("<circle ") == 6 and 'data-name="agent_0"' in pic
    with pytest.raises(ValueError, match="render_mode"):
        eftb.parallel_env("toy/line", render_mode="svg")
    quiet = eftb.parallel_env("toy/line")
    quiet.reset(seed=0)
    with pytest.warns(UserWarning):
        assert quiet.render() is None


def test_fork_is_independent_and_state_json_round_trips():
    env = eftb.parallel_env("mpe/simple_spread", continuous_actions=True)
    env.reset(seed=9)
    saved = env.state_json()
    twin = env.fork()
    acts = {a: np.full(5, 0.7, np.float32) for a in env.agents}
    o_twin, *_ = twin.step(acts)
    assert env.step_count == 0 and twin.step_count == 1
    o_env, *_ = env.step(acts)
    for a in env.possible_agents:
        np.testing.assert_array_equal(o_env[a], o_twin[a])
    env.set_state_json(saved)
    assert env.step_count == 0
    o_again, *_ = env.step(acts)
    for a in env.possible_agents:
        np.testing.assert_array_equal(o_again[a], o_env[a])
    assert json.loads(saved)


def test_reset_without_seed_follows_the_last_seed():
    a = eftb.parallel_env("mpe/simple_spread")
    b = eftb.parallel_env("mpe/simple_spread")
    a.reset(seed=4)
    b.reset(seed=4)
    oa, _ = a.reset()
    ob, _ = b.reset()
    for k in oa:
        np.testing.assert_array_equal(oa[k], ob[k])
    oc, _ = a.reset(seed=4)
    assert any(not np.array_equal(oa[k], oc[k]) for k in oa)


def test_episode_ends_with_truncation_and_agents_empty():
    env = eftb.parallel_env("mpe/simple_spread", max_cycles=3)
    env.reset(seed=0)
    for t in range(3):
        assert env.agents == env.possible_agents
        _, _, term, trunc, _ = env.step({a: 0 for a in env.agents})
    assert all(trunc.values()) and not any(term.values())
    assert env.agents == []


def test_extras():
    env = eftb.parallel_env("mpe/simple_tag")
    env.reset(seed=0)
    assert set(env.visible_agents("agent_0")) == set(env.possible_agents) - {"agent_0"}
    mask = env.action_mask("agent_0")
    assert mask.dtype == np.int8 and mask.tolist() == [1] * 5
    assert isinstance(env.episode_metrics(), dict)
    assert env.teams["adversary_0"] != env.teams["agent_0"]
    assert eftb.describe_envs()[0]["params"] is not None
