"""Write an eftb-mpe WorldState (JSON) into a live mpe2 parallel env, for the parity tests."""

import json

import numpy as np


def write_state(env, state_json):
    raw = env.unwrapped
    world = raw.world
    state = json.loads(state_json)
    assert len(state["agents"]) == len(world.agents)
    assert len(state["landmarks"]) == len(world.landmarks)
    for agent, s in zip(world.agents, state["agents"]):
        agent.state.p_pos = np.array(s["pos"], dtype=np.float64)
        agent.state.p_vel = np.array(s["vel"], dtype=np.float64)
        agent.state.c = np.zeros(world.dim_c)
    for landmark, s in zip(world.landmarks, state["landmarks"]):
        landmark.state.p_pos = np.array(s["pos"], dtype=np.float64)
        landmark.state.p_vel = np.zeros(world.dim_p)
    if state.get("goal") is not None:
        goal = world.landmarks[state["goal"]]
        for agent in world.agents:
            agent.goal_a = goal


def observe_all(env):
    raw = env.unwrapped
    return [raw.observe(name).astype(np.float32).tolist() for name in raw.possible_agents]
