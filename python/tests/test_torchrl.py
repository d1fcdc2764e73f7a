"""The TorchRL adapter (skipped without torchrl): TorchRL's spec checker and rollouts with
partial resets."""

from __future__ import annotations

import pytest

torchrl = pytest.importorskip("torchrl", reason="torchrl is not installed")

import torch  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from swarm_bench.torchrl_env import SwarmTorchRLEnv  # noqa: E402


@pytest.mark.parametrize("layout", ["flat", "sets"])
def test_check_env_specs(small: str, layout: str) -> None:
    check_env_specs(SwarmTorchRLEnv(small, num_worlds=3, seed=1, layout=layout))


def test_rollout_resets_ended_worlds(small: str) -> None:
    env = SwarmTorchRLEnv(small, num_worlds=3, seed=1)
    env.set_seed(5)
    length = env.core.episode_length
    r = env.rollout(2 * length + 5, break_when_any_done=False)
    assert r.batch_size == torch.Size([3, 2 * length + 5])
    assert r["next", "agents", "reward"].shape == (3, 2 * length + 5, 4, 1)
    done = r["next", "done"].squeeze(-1)
    assert done.sum() == 3 * 2 and done[:, length - 1].all() and done[:, 2 * length - 1].all()


def test_same_seed_same_rollout(small: str) -> None:
    def rollout() -> torch.Tensor:
        env = SwarmTorchRLEnv(small, num_worlds=2)
        env.set_seed(3)
        torch.manual_seed(0)
        return env.rollout(20)["next", "agents", "observation"]

    assert torch.equal(rollout(), rollout())


def test_refuses_count_ranges(variable: str) -> None:
    with pytest.raises(ValueError, match="agents.count"):
        SwarmTorchRLEnv(variable)
