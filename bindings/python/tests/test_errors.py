"""Bad input raises a Python exception naming the agent and field; the interpreter never
crashes and a failed step changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

import eftb


def test_unknown_env_and_parameters():
    with pytest.raises(KeyError, match="unknown environment 'mpe/nope'") as e:
        eftb.parallel_env("mpe/nope")
    assert isinstance(e.value, eftb.UnknownEnvError) and isinstance(e.value, eftb.EnvError)
    with pytest.raises(KeyError, match="unknown parameter 'bogus'.*allowed"):
        eftb.parallel_env("mpe/simple_spread", bogus=1)
    with pytest.raises(ValueError, match="'N'"):
        eftb.parallel_env("mpe/simple_spread", N=0)
    with pytest.raises(eftb.InvalidParameterError, match="lanes"):
        eftb.VecEnv("driving/ring", 2, lanes="many")
    with pytest.raises(eftb.UnknownEnvError):
        eftb.VecEnv("toy/nope", 2)
    with pytest.raises(ValueError, match="parameter 'N'"):
        eftb.parallel_env("mpe/simple_spread", N={"a": 1})
    with pytest.raises(ValueError, match="num_envs"):
        eftb.VecEnv("mpe/simple_spread", 0)
    with pytest.raises(ValueError, match="seed"):
        eftb.parallel_env("mpe/simple_spread").reset(seed=-1)


def test_parallel_bad_actions_name_agent_and_field():
    env = eftb.parallel_env("mpe/simple_spread", continuous_actions=True)
    env.reset(seed=0)
    good = {a: np.zeros(5, np.float32) for a in env.agents}
    bad = dict(good, agent_1=np.array([0, np.nan, 0, 0, 0], np.float32))
    with pytest.raises(eftb.ActionError, match=r"agent 'agent_1', field 'continuous'.*not finite"):
        env.step(bad)
    with pytest.raises(ValueError, match=r"agent 'agent_2', field 'continuous'.*shape \(5,\)"):
        env.step(dict(good, agent_2=np.zeros(4, np.float32)))
    with pytest.raises(ValueError, match=r"agent 'agent_0', field 'continuous'.*dtype"):
        env.step(dict(good, agent_0=np.zeros(5, np.int64)))
    with pytest.raises(ValueError, match=r"agent 'agent_0', field 'continuous'.*outside"):
        env.step(dict(good, agent_0=np.full(5, 2.0, np.float32)))
    with pytest.raises(ValueError, match=r"agent 'agent_1', field 'action': missing"):
        env.step({"agent_0": good["agent_0"]})
    with pytest.raises(KeyError, match="unknown agent 'agent_9'"):
        env.step(dict(good, agent_9=good["agent_0"]))
    with pytest.raises(ValueError, match="dict"):
        env.step([good])
    assert env.step_count == 0  # nothing above stepped


def test_parallel_bad_discrete_and_hybrid():
    env = eftb.parallel_env("mpe/simple_spread")
    env.reset(seed=0)
    ok = {a: 0 for a in env.agents}
    with pytest.raises(ValueError, match=r"agent 'agent_0', field 'discrete'.*outside"):
        env.step(dict(ok, agent_0=7))
    with pytest.raises(ValueError, match=r"agent 'agent_0', field 'discrete'.*integer"):
        env.step(dict(ok, agent_0=1.5))
    with pytest.raises(ValueError, match=r"field 'discrete'.*integer"):
        env.step(dict(ok, agent_0=np.array([1, 2])))
    ring = eftb.parallel_env("driving/ring", horizon=5, warmup_steps=0)
    ring.reset(seed=0)
    fine = {a: {"continuous": np.zeros(1, np.float32), "discrete": 0} for a in ring.agents}
    with pytest.raises(ValueError, match=r"agent 'veh_1', field 'discrete': missing"):
        ring.step(dict(fine, veh_1={"continuous": np.zeros(1, np.float32)}))
    with pytest.raises(ValueError, match=r"agent 'veh_0', field 'discrete'.*outside"):
        ring.step(dict(fine, veh_0={"continuous": np.zeros(1, np.float32), "discrete": 2}))
    with pytest.raises(ValueError, match=r"agent 'veh_2', field 'action'"):
        ring.step(dict(fine, veh_2=np.zeros(1, np.float32)))
    assert env.step_count == 0 and ring.step_count == 0


def test_stepping_before_reset_and_after_the_end():
    env = eftb.parallel_env("mpe/simple_spread", max_cycles=1)
    with pytest.raises(eftb.NotResetError):
        env.step({})
    env.reset(seed=0)
    env.step({a: 0 for a in env.agents})
    assert env.agents == []
    with pytest.raises(eftb.EpisodeFinishedError, match="reset"):
        env.step({})
    with pytest.raises(RuntimeError):
        env.step({a: 0 for a in env.possible_agents})


def test_bad_state():
    env = eftb.parallel_env("mpe/simple_spread")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="invalid state"):
        env.set_state_json("{not json")
    with pytest.raises(eftb.StateError):
        env.set_state_json('{"pos": 3}')


def test_vec_bad_actions_step_nothing():
    v = eftb.VecEnv("mpe/simple_spread", 4, continuous_actions=True)
    with pytest.raises(eftb.NotResetError):
        v.step(np.zeros((4, 3, 5), np.float32))
    v.reset()
    a = np.zeros((4, 3, 5), np.float32)
    a[2, 1, 3] = np.nan
    with pytest.raises(eftb.ActionError, match=r"env 2: agent 'agent_1', field 'continuous'.*action\[3\]"):
        v.step(a)
    with pytest.raises(ValueError, match=r"field 'continuous': expected shape \(4, 3, 5\)"):
        v.step(np.zeros((4, 3, 4), np.float32))
    with pytest.raises(ValueError, match=r"field 'continuous'.*dtype int64"):
        v.step(np.zeros((4, 3, 5), np.int64))
    a = np.zeros((4, 3, 5), np.float32)
    a[3, 0, 0] = 1.5
    with pytest.raises(ValueError, match=r"env 3: agent 'agent_0', field 'continuous'.*outside"):
        v.step(a)
    assert (v.step_counts() == 0).all()
    v.step(np.zeros((4, 3, 5)))  # float64 is accepted (cast)
    assert (v.step_counts() == 1).all()


@pytest.mark.parametrize("num_threads", [1, 2, 3])
def test_vec_the_lowest_bad_copy_is_named_on_any_thread_count(num_threads):
    # Two threads split the copies in halves (the second on the spinning partner): a bad action
    # in each half still names the lower copy, and nothing steps.
    v = eftb.VecEnv("mpe/simple_spread", 8, continuous_actions=True, num_threads=num_threads)
    v.reset()
    a = np.zeros((8, 3, 5), np.float32)
    a[6, 2, 0] = np.nan
    a[1, 0, 4] = -2.0
    with pytest.raises(ValueError, match=r"env 1: agent 'agent_0', field 'continuous'"):
        v.step(a)
    a[1, 0, 4] = 0.0
    with pytest.raises(eftb.ActionError, match=r"env 6: agent 'agent_2'"):
        v.step(a)
    assert (v.step_counts() == 0).all()
    a[6, 2, 0] = 0.0
    v.step(a)
    assert (v.step_counts() == 1).all()


def test_vec_bad_discrete_and_hybrid():
    v = eftb.VecEnv("mpe/simple_spread", 2)
    v.reset()
    with pytest.raises(ValueError, match=r"env 1: agent 'agent_2', field 'discrete'.*outside"):
        v.step(np.array([[0, 0, 0], [0, 0, 5]]))
    with pytest.raises(ValueError, match=r"field 'discrete'.*integer"):
        v.step(np.zeros((2, 3), np.float32))
    with pytest.raises(ValueError, match=r"env 0: agent 'agent_0', field 'discrete'"):
        v.step(np.array([[2**40, 0, 0], [0, 0, 0]]))
    ring = eftb.VecEnv("driving/ring", 2, horizon=5, warmup_steps=0)
    ring.reset()
    n = ring.n_agents
    with pytest.raises(ValueError, match="hybrid"):
        ring.step(np.zeros((2, n, 1), np.float32))
    with pytest.raises(ValueError, match=r"field 'discrete': expected shape"):
        ring.step((np.zeros((2, n, 1), np.float32), np.zeros((2, 2), np.int64)))
    assert (v.step_counts() == 0).all() and (ring.step_counts() == 0).all()
