"""The native vector env and its Gymnasium adapter: shapes and dtypes against the spaces, the
autoreset modes as Gymnasium documents them, partial resets, seeding, variable counts, the
layouts, and Gymnasium's vector wrappers."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import swarm_bench
from swarm_bench import SwarmVectorEnv, VecEnv


def random_actions(env: VecEnv | SwarmVectorEnv, seed: int = 0) -> np.ndarray:
    core = env.core if isinstance(env, SwarmVectorEnv) else env
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, (core.num_envs, core.max_agents, 2)).astype(np.float32)


def test_spaces_contain_what_the_env_returns(small: str) -> None:
    env = SwarmVectorEnv(small, 3, seed=1)
    obs, info = env.reset(seed=2)
    assert env.observation_space.contains(obs)
    single = env.single_observation_space
    for k, v in obs.items():
        assert v.shape == (3, *single[k].shape), k
        assert v.dtype == single[k].dtype, k
    assert info["mean_pairwise_distance"].shape == (3,)
    obs, rewards, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    assert rewards.shape == (3,) and rewards.dtype == np.float32
    assert terminated.dtype == np.bool_ and not terminated.any()
    assert truncated.dtype == np.bool_ and not truncated.any()
    assert info["_agents"].all()


def test_sets_layout_rows(small: str) -> None:
    env = VecEnv(small, num_envs=2, seed=3)
    obs, _ = env.reset()
    # full sensing: every agent sees the 3 others and the 3 squares, valid rows first
    assert obs["agents_mask"].all() and obs["objects_mask"].all() and obs["agent_mask"].all()
    r = obs["agents"][..., 0]
    assert (r > 0).all()
    sin, cos = obs["agents"][..., 1], obs["agents"][..., 2]
    assert np.allclose(sin**2 + cos**2, 1, atol=1e-5)


def test_flat_layout_is_a_box(small: str) -> None:
    env = SwarmVectorEnv(small, 2, layout="flat")
    obs, _ = env.reset(seed=0)
    assert isinstance(env.single_observation_space, gymnasium.spaces.Box)
    assert obs.shape == (2, 4, env.core.flat_dim)
    assert env.observation_space.contains(obs)


def test_ragged_layout_holds_the_sets_rows(small: str) -> None:
    sets, _ = VecEnv(small, num_envs=2, seed=5).reset()
    ragged, _ = VecEnv(small, num_envs=2, seed=5, layout="ragged").reset()
    assert list(ragged["world_offsets"]) == [0, 4, 8]
    offsets = ragged["agents_offsets"]
    for s in range(8):
        w, i = divmod(s, 4)
        rows = ragged["agents"][offsets[s] : offsets[s + 1]]
        np.testing.assert_array_equal(rows, sets["agents"][w, i][sets["agents_mask"][w, i]])
    np.testing.assert_array_equal(ragged["proprio"], sets["proprio"].reshape(8, -1))


def test_same_seed_same_trajectory(small: str) -> None:
    def trajectory(seed: int) -> list[np.ndarray]:
        env = VecEnv(small, num_envs=2)
        obs, _ = env.reset(seed=seed)
        out = [obs["proprio"]]
        for t in range(10):
            obs, r, *_ = env.step(random_actions(env, t))
            out += [obs["proprio"], r]
        return out

    a, b, c = trajectory(4), trajectory(4), trajectory(5)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_constructor_seed_is_the_first_reset(small: str) -> None:
    a, _ = VecEnv(small, num_envs=2, seed=9).reset()
    b, _ = VecEnv(small, num_envs=2, seed=0).reset(seed=9)
    np.testing.assert_array_equal(a["proprio"], b["proprio"])
    # world i is derive_seed(seed, i): world 1 of seed 9 is not world 0 of seed 9
    assert not np.array_equal(a["proprio"][0], a["proprio"][1])


def test_next_step_autoreset(small: str) -> None:
    env = SwarmVectorEnv(small, 2, autoreset_mode=AutoresetMode.NEXT_STEP)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.autoreset_mode == AutoresetMode.NEXT_STEP
    env.reset(seed=0)
    length = env.core.episode_length
    for t in range(length):
        obs, rewards, _, truncated, info = env.step(random_actions(env, t))
        assert truncated.all() == (t == length - 1)
    # the next step is the reset: actions ignored, reward 0, a new episode's first observation
    obs, rewards, terminated, truncated, info = env.step(random_actions(env, 99))
    assert (rewards == 0).all() and not truncated.any() and not terminated.any()
    assert (info["episode_step"] == 0).all()


def test_same_step_autoreset(small: str) -> None:
    same = SwarmVectorEnv(small, 2, autoreset_mode="same_step")
    nxt = SwarmVectorEnv(small, 2, autoreset_mode="next_step")
    same.reset(seed=0)
    nxt.reset(seed=0)
    length = same.core.episode_length
    for t in range(length):
        a = random_actions(same, t)
        obs, rewards, _, truncated, info = same.step(a)
        obs_n, rewards_n, _, truncated_n, _ = nxt.step(a)
        np.testing.assert_array_equal(rewards, rewards_n)
        np.testing.assert_array_equal(truncated, truncated_n)
    assert truncated.all()
    assert info["_final_obs"].all() and info["_final_info"].all()
    # the final observation is the ended episode's last (next_step returns it as the observation)
    final = info["final_obs"][0]
    assert same.single_observation_space.contains(final)
    np.testing.assert_array_equal(final["proprio"], obs_n["proprio"][0])
    assert info["final_info"][1]["mean_pairwise_distance"] == info["mean_pairwise_distance"][1]
    # the returned observation is the next episode's first: next_step's after its reset step
    assert (info["episode_step"] == 0).all()
    obs_n, *_ = nxt.step(random_actions(nxt, 99))
    np.testing.assert_array_equal(obs["proprio"], obs_n["proprio"])


def test_disabled_autoreset_needs_a_reset(small: str) -> None:
    env = SwarmVectorEnv(small, 2, autoreset_mode=AutoresetMode.DISABLED)
    env.reset(seed=0)
    for t in range(env.core.episode_length):
        env.step(random_actions(env, t))
    with pytest.raises(swarm_bench.SwarmBenchError, match="autoreset is disabled"):
        env.step(random_actions(env))
    obs, _ = env.reset(options={"reset_mask": np.array([True, True])})
    env.step(random_actions(env))


def test_reset_mask_resets_only_the_named_worlds(small: str) -> None:
    env = VecEnv(small, num_envs=3, seed=1, autoreset_mode="disabled")
    env.reset()
    for t in range(5):
        before, *_ = env.step(random_actions(env, t))
    after, info = env.reset(reset_mask=np.array([False, True, False]))
    assert list(info["episode_step"]) == [5, 0, 5]
    np.testing.assert_array_equal(after["proprio"][0], before["proprio"][0])
    assert not np.array_equal(after["proprio"][1], before["proprio"][1])


def test_variable_counts_are_padded_and_masked(variable: str) -> None:
    env = VecEnv(variable, num_envs=8, seed=3)
    assert (env.max_agents, env.min_agents, env.max_objects) == (5, 2, 3)
    counts = set()
    obs, info = env.reset()
    for t in range(30):
        n = info["agents"]
        counts |= set(n.tolist())
        for w in range(8):
            assert obs["agent_mask"][w].sum() == n[w]
            assert obs["agent_mask"][w, : n[w]].all()
            # padded agents are zeros; each valid agent sees the other n - 1
            assert not obs["proprio"][w, n[w] :].any()
            assert (obs["agents_mask"][w, : n[w]].sum(axis=1) == n[w] - 1).all()
        actions = random_actions(env, t)
        actions[:, 4, :] = np.nan  # a padded agent's action is ignored whatever it holds
        actions[info["agents"] == 5, 4, :] = 0.0
        obs, rewards, _, _, info = env.step(actions)
        for w in range(8):
            assert not rewards[w, info["agents"][w] :].any() or info["episode_step"][w] == 0
    assert len(counts) > 1


def test_single_world_env_refuses_count_ranges(variable: str) -> None:
    with pytest.raises(ValueError, match="agents.count"):
        swarm_bench.SwarmEnv(variable)


def test_under_record_episode_statistics(small: str) -> None:
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    env = RecordEpisodeStatistics(SwarmVectorEnv(small, 2))
    env.reset(seed=0)
    total = np.zeros(2)
    for t in range(env.unwrapped.core.episode_length):
        _, r, _, truncated, info = env.step(random_actions(env.unwrapped, t))
        total += r
    assert "episode" in info and info["_episode"].all()
    np.testing.assert_allclose(info["episode"]["r"], total, rtol=1e-5)
    assert (info["episode"]["l"] == env.unwrapped.core.episode_length).all()


def test_under_normalize_observation(small: str) -> None:
    from gymnasium.wrappers.vector import NormalizeObservation

    env = NormalizeObservation(SwarmVectorEnv(small, 4, layout="flat"))
    obs, _ = env.reset(seed=0)
    for t in range(20):
        obs, *_ = env.step(random_actions(env.unwrapped, t))
    assert obs.shape == (4, 4, env.unwrapped.core.flat_dim) and np.isfinite(obs).all()


def test_make_and_make_vec_find_the_tasks() -> None:
    env = gymnasium.make("swarm_bench/Assemble-v0")
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.close()
    venv = gymnasium.make_vec("swarm_bench/Push-v0", num_envs=2, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    venv.close()


def test_tasks_open_their_quick_scenarios() -> None:
    counts = {"push": None, "assemble": (10, 4), "segregate": None, "move_to_center": (10, 4)}
    for task in swarm_bench.TASKS:
        env = VecEnv(task)
        assert env.task == task
        if counts[task]:
            assert (env.max_agents, env.max_objects) == counts[task]


def test_render_draws_rgb(small: str) -> None:
    env = SwarmVectorEnv(small, 2, render_mode="rgb_array")
    env.reset(seed=0)
    frames = env.render()
    assert frames is not None and len(frames) == 2
    assert frames[0].shape == (400, 400, 3) and frames[0].dtype == np.uint8
    assert len(np.unique(frames[0].reshape(-1, 3), axis=0)) >= 3  # table, walls, bodies


def test_sensing_options_replace_the_scenarios(small: str) -> None:
    env = VecEnv(small, num_envs=2, sensing={"range": 0.05, "mode": "kilobot"})
    obs, _ = env.reset(seed=0)
    assert env.agent_dim == 1 and env.proprio_dim == 2
    assert obs["agents_mask"].sum() < obs["agents_mask"].size  # a short range misses some
    # an int for a float key is its value
    whole, _ = VecEnv(small, num_envs=1, sensing={"range": 1}).reset()
    assert whole["agents_mask"].any()
