"""BenchMARL tasks over :class:`~swarm_bench.torchrl_env.SwarmTorchRLEnv`: the four scenarios as
a BenchMARL ``Task`` enum, so that BenchMARL's algorithms (MAPPO, IPPO, MASAC, ...) train on the
Kilobot world with its experiment loop, logging and evaluation.

The Kilobots are BenchMARL's group ``"agents"``; actions are continuous ``(v, w)`` in
``[-1, 1]``. A task's config (``SwarmTask.PUSH.get_task(config)``) takes the keys
``scenario`` (a run folder, a scenario or training config file, or TOML text in place of the
task's default scenario), ``layout`` (``"flat"``, the default, or ``"sets"``), ``sensing`` and
``num_threads``, as :class:`~swarm_bench.torchrl_env.SwarmTorchRLEnv` takes them; any other
key is an error.

Example::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from swarm_bench.benchmarl_task import SwarmTask

    experiment = Experiment(
        task=SwarmTask.PUSH.get_task({"scenario": "configs/push-quick.toml"}),
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=101,
        config=ExperimentConfig.get_from_yaml(),
    )
    experiment.run()
"""

from __future__ import annotations

from typing import Any, Callable

from benchmarl.environments.common import Task, TaskClass
from torchrl.data import Composite
from torchrl.envs import EnvBase

from .torchrl_env import SwarmTorchRLEnv

CONFIG_KEYS = ("scenario", "layout", "sensing", "num_threads")


class SwarmTaskClass(TaskClass):  # type: ignore[misc]
    """How BenchMARL builds a task of :class:`SwarmTask`: one ``SwarmTorchRLEnv`` of
    ``num_envs`` worlds (BenchMARL's vectorised envs take it as the batch size)."""

    def __init__(self, name: str, config: dict[str, Any] | None) -> None:
        unknown = sorted(set(config or {}) - set(CONFIG_KEYS))
        if unknown:
            raise ValueError(
                f"unknown swarm_bench task config key `{unknown[0]}` (known: {', '.join(CONFIG_KEYS)})"
            )
        super().__init__(name, config)

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ValueError("the Kilobot world's actions are continuous (v, w): set continuous_actions")
        config = dict(self.config)
        scenario = config.pop("scenario", self.name.lower())
        return lambda: SwarmTorchRLEnv(
            scenario, num_worlds=num_envs, seed=seed or 0, device=device, **config
        )

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(env.core.episode_length)

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return {"agents": [f"kilobot_{i}" for i in range(env.n_agents)]}

    def observation_spec(self, env: EnvBase) -> Composite:
        return env.full_observation_spec_unbatched.clone()

    def info_spec(self, env: EnvBase) -> Composite | None:
        return None

    def state_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return "swarm_bench"


class SwarmTask(Task):  # type: ignore[misc]
    """The scenarios as BenchMARL tasks; ``get_task(config)`` builds one (``get_task()`` with
    no config takes the defaults: BenchMARL's YAML files do not know these tasks)."""

    PUSH = None
    ASSEMBLE = None
    SEGREGATE = None
    MOVE_TO_CENTER = None

    @staticmethod
    def associated_class() -> type[SwarmTaskClass]:
        return SwarmTaskClass

    def get_task(self, config: dict[str, Any] | None = None) -> SwarmTaskClass:
        return SwarmTaskClass(name=self.name, config=config or {})
