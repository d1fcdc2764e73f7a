"""The BenchMARL tasks (skipped without benchmarl): the env BenchMARL builds passes TorchRL's
spec checker, the task answers BenchMARL's questions from the world, bad configs are refused, and
BenchMARL's MAPPO and IPPO train on it for two iterations (the policy's parameters move)."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("benchmarl", reason="benchmarl is not installed")

import torch  # noqa: E402
from benchmarl.algorithms import IppoConfig, MappoConfig  # noqa: E402
from benchmarl.experiment import Experiment, ExperimentConfig  # noqa: E402
from benchmarl.models.mlp import MlpConfig  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from swarm_bench.benchmarl_task import SwarmTask  # noqa: E402


def test_the_task_builds_a_checked_env(small: str) -> None:
    task = SwarmTask.ASSEMBLE.get_task({"scenario": small})
    env = task.get_env_fun(num_envs=3, continuous_actions=True, seed=2, device="cpu")()
    check_env_specs(env)
    assert env.batch_size == (3,)
    assert task.group_map(env) == {"agents": [f"kilobot_{i}" for i in range(4)]}
    assert task.max_steps(env) == 40
    assert task.observation_spec(env)["agents", "observation"].shape == (4, env.core.flat_dim)
    assert task.action_spec(env)["agents", "action"].shape == (4, 2)
    assert task.supports_continuous_actions() and not task.supports_discrete_actions()


def test_default_scenarios_are_the_task_names() -> None:
    for task, episode_length in [(SwarmTask.PUSH, 1024), (SwarmTask.MOVE_TO_CENTER, 512)]:
        env = task.get_task().get_env_fun(1, True, None, "cpu")()
        assert env.core.task == task.name.lower() and env.core.episode_length == episode_length


def test_bad_configs_are_refused(small: str) -> None:
    with pytest.raises(ValueError, match="unknown swarm_bench task config key `worlds`"):
        SwarmTask.PUSH.get_task({"worlds": 4})
    with pytest.raises(ValueError, match="actions are continuous"):
        SwarmTask.PUSH.get_task({"scenario": small}).get_env_fun(1, False, 0, "cpu")


@pytest.mark.parametrize("algorithm", [MappoConfig, IppoConfig])
def test_benchmarl_trains_two_iterations(small: str, tmp_path: Path, algorithm: type) -> None:
    config = ExperimentConfig.get_from_yaml()
    config.max_n_iters, config.max_n_frames = 2, None
    config.on_policy_collected_frames_per_batch = 4 * 40
    config.on_policy_n_envs_per_worker = 4
    config.on_policy_minibatch_size = 40
    config.on_policy_n_minibatch_iters = 2
    config.evaluation = False
    config.loggers = []
    config.create_json = False
    config.checkpoint_interval = 0
    config.save_folder = str(tmp_path)
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    experiment = Experiment(
        task=SwarmTask.ASSEMBLE.get_task({"scenario": small}),
        algorithm_config=algorithm.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=1,
        config=config,
    )
    before = [p.detach().clone() for p in experiment.policy.parameters()]
    experiment.run()
    assert experiment.n_iters_performed == 2 and experiment.total_frames == 2 * 4 * 40
    after = list(experiment.policy.parameters())
    assert any(not torch.equal(b, a) for b, a in zip(before, after)), "the policy did not move"
