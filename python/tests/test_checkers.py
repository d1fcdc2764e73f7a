"""The frameworks' own API checkers."""

from __future__ import annotations

import numpy as np
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

from swarm_bench import SwarmEnv, SwarmParallelEnv


def test_gymnasium_check_env(small: str) -> None:
    check_env(SwarmEnv(small, render_mode="rgb_array"))
    check_env(SwarmEnv("assemble"))


def test_gymnasium_check_env_flat(small: str) -> None:
    check_env(SwarmEnv(small, layout="flat"))


def test_pettingzoo_parallel_api() -> None:
    # the assembly task's 512-step episodes, 1,000 cycles (the test stops at the episode's end)
    parallel_api_test(SwarmParallelEnv("assemble"), num_cycles=1000)


def test_pettingzoo_parallel_seed(small: str) -> None:
    parallel_seed_test(lambda: SwarmParallelEnv(small), num_cycles=500)


def test_pettingzoo_agents_and_state(variable: str) -> None:
    env = SwarmParallelEnv(variable)
    assert env.possible_agents == [f"kilobot_{i}" for i in range(5)]
    obs, infos = env.reset(seed=1)
    assert set(obs) == set(env.agents) and 2 <= len(env.agents) <= 5
    state = env.state()
    assert env.state_space.contains(state)
    # one valid flag per present agent
    assert state[4 : 5 * 5 : 5].sum() == len(env.agents)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)
        assert len(set(rewards.values())) == 1  # the shared reward
    assert all(truncations.values()) and not any(terminations.values())
    assert np.isfinite(env.state()).all()
