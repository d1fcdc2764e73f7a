"""The Stable-Baselines3 adapter (skipped without stable-baselines3): SB3's own checker on the
single-world env, the VecEnv under SB3's wrappers and `evaluate_policy`, and a short PPO run."""

from __future__ import annotations

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402
from stable_baselines3.common.vec_env import (  # noqa: E402
    VecCheckNan,
    VecMonitor,
    VecNormalize,
)

import swarm_bench  # noqa: E402
from conftest import REPO, cli_json  # noqa: E402
from swarm_bench.sb3_env import SwarmSB3VecEnv  # noqa: E402

MLP_RUN = REPO / "results" / "push" / "mlp" / "seed-101"


def test_sb3_check_env_on_the_single_world_env(small: str) -> None:
    check_env(swarm_bench.SwarmEnv(small, layout="flat"))


def test_one_sub_env_per_agent(small: str) -> None:
    env = SwarmSB3VecEnv(small, num_worlds=3, seed=1)
    assert env.num_envs == 3 * 4
    obs = env.reset()
    assert obs.shape == (12, env.core.flat_dim) and obs.dtype == np.float32
    assert env.observation_space.contains(obs[0])
    length = env.core.episode_length
    for t in range(length):
        obs, rewards, dones, infos = env.step(np.full((12, 2), 0.5, dtype=np.float32))
        # every agent of a world shares its reward
        assert (rewards.reshape(3, 4) == rewards.reshape(3, 4)[:, :1]).all()
    assert dones.all()
    assert all(i["TimeLimit.truncated"] for i in infos)
    assert infos[5]["terminal_observation"].shape == (env.core.flat_dim,)
    assert not np.array_equal(infos[5]["terminal_observation"], obs[5])  # obs is the reset's


def test_seed_is_applied_at_the_next_reset(small: str) -> None:
    a, b = SwarmSB3VecEnv(small, num_worlds=2), SwarmSB3VecEnv(small, num_worlds=2)
    a.seed(7)
    b.seed(7)
    first = a.reset()
    np.testing.assert_array_equal(first, b.reset())
    # the constructor's seed is the same as seed() before the first reset
    np.testing.assert_array_equal(first, SwarmSB3VecEnv(small, num_worlds=2, seed=7).reset())
    # a reset without a new seed draws the next episodes
    assert not np.array_equal(first, a.reset())


def test_attributes_and_methods(small: str) -> None:
    env = SwarmSB3VecEnv(small, num_worlds=2, layout="sets")
    assert env.get_attr("layout") == ["sets"] * 8
    env.set_attr("tag", 3)
    assert env.get_attr("tag", [0, 1]) == [3, 3]
    seeds = env.env_method("seed", 3, indices=[2])
    assert len(seeds) == 1 and seeds[0][:2] == [3, 4]
    assert env.env_is_wrapped(VecMonitor) == [False] * 8


def test_refuses_count_ranges(variable: str) -> None:
    with pytest.raises(ValueError, match="agents.count"):
        SwarmSB3VecEnv(variable)


def test_under_sb3_wrappers_and_ppo(small: str) -> None:
    env = VecNormalize(
        VecMonitor(VecCheckNan(SwarmSB3VecEnv(small, num_worlds=4, seed=1), raise_exception=True))
    )
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=1, device="cpu")
    model.learn(10_000)
    mean, std = evaluate_policy(model, env, n_eval_episodes=16)
    assert np.isfinite(mean) and np.isfinite(std)


def test_a_trpo_mlp_earns_its_eval_returns_through_the_adapter() -> None:
    """What SB3's PPO sees and earns is what our TRPO's MLP saw and earned: the committed TRPO
    MLP policy, acting on the adapter's flat observations and summing its rewards, gets
    `swarm-bench eval`'s returns on the same episodes."""
    worlds = 3
    policy = swarm_bench.Policy.from_run(MLP_RUN)
    env = SwarmSB3VecEnv(str(MLP_RUN), num_worlds=worlds, seed=1000)
    n = env.agents
    obs = env.reset()
    returns = np.zeros(worlds)
    mask = np.ones((worlds, n), dtype=bool)
    for _ in range(env.core.episode_length):
        actions = policy.act({"flat": obs.reshape(worlds, n, -1), "agent_mask": mask})
        obs, rewards, dones, _ = env.step(actions.reshape(-1, 2))
        returns += rewards.reshape(worlds, n)[:, 0]
    assert dones.all()
    theirs = cli_json("eval", "--run", MLP_RUN, "--episodes", str(worlds), "--seed", "1000")
    np.testing.assert_array_equal(returns, theirs["returns"])

