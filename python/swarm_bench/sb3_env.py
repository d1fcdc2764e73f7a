"""A Stable-Baselines3 ``VecEnv`` over the native worlds: every agent of every world one sub-env.

SB3 learns one policy for its sub-envs, so a swarm with a shared policy is ``num_worlds x
agents`` sub-envs, each an agent's observation and ``(v, w)``, all agents of a world sharing
its reward and ending together. Episodes end by their time limit only: at the last step every
agent of the world is ``done`` with ``infos[i]["TimeLimit.truncated"] = True`` and
``infos[i]["terminal_observation"]`` its last observation, and the world has already reset
(same-step autoreset, as SB3 expects). Fixed agent counts only.

Example::

    from stable_baselines3 import PPO
    from swarm_bench.sb3_env import SwarmSB3VecEnv

    env = SwarmSB3VecEnv("assemble", num_worlds=32, seed=101)
    PPO("MlpPolicy", env, n_steps=512, seed=101).learn(100_000)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv as SB3VecEnv

from ._native import VecEnv
from .vectors import check_layout, open_fixed, vectors, width


class SwarmSB3VecEnv(SB3VecEnv):  # type: ignore[misc]
    """``num_worlds`` worlds of a scenario as ``num_worlds x agents`` SB3 sub-envs.

    Args:
        scenario: a task name, a run folder, a scenario or training config file, or TOML text.
        num_worlds: the worlds stepped side by side.
        seed: the first episodes' seed (world ``w``: ``derive_seed(seed, w)``); ``seed()``
            replaces it for the next ``reset()`` (SB3 gives sub-env ``i`` the seed ``s + i``;
            the worlds take sub-env 0's ``s``).
        layout: ``"flat"`` (the MLP baseline's padded vector) or ``"sets"`` (flattened by
            :func:`flatten_sets`).
        sensing: ``[sensing]`` keys replacing the scenario's.
        num_threads: threads stepping the worlds.
    """

    def __init__(
        self,
        scenario: str = "assemble",
        num_worlds: int = 32,
        *,
        seed: int = 0,
        layout: str = "flat",
        sensing: dict[str, float | str] | None = None,
        num_threads: int | None = None,
    ) -> None:
        check_layout(layout)
        self._core = core = open_fixed(
            scenario,
            "an SB3 VecEnv (one sub-env per agent)",
            num_envs=num_worlds,
            seed=seed,
            layout=layout,
            sensing=sensing,
            num_threads=num_threads,
            autoreset_mode="same_step",
        )
        self.num_worlds = num_worlds
        self.render_mode: str | None = None
        self.agents = core.max_agents
        self.layout = layout
        self._seed = seed
        self._actions: np.ndarray | None = None
        observation_space = spaces.Box(-np.inf, np.inf, (width(core, layout),), np.float32)
        action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        super().__init__(num_worlds * self.agents, observation_space, action_space)

    @property
    def core(self) -> VecEnv:
        """The native env."""
        return self._core

    def _flat(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return vectors(obs, self.layout).reshape(self.num_envs, -1)

    def reset(self) -> np.ndarray:
        """Resets every world (with the seed of ``seed()``, if one was set)."""
        if self._seeds[0] is not None:
            self._seed = int(self._seeds[0])
            obs, _ = self._core.reset(seed=self._seed)
        else:
            obs, _ = self._core.reset()
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._flat(obs)

    def step_async(self, actions: np.ndarray) -> None:
        """Takes one ``(v, w)`` per sub-env, ``(num_envs, 2)``."""
        a = np.asarray(actions, dtype=np.float32)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions: expected shape ({self.num_envs}, 2), got {a.shape}")
        self._actions = a.reshape(self.num_worlds, self.agents, 2)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Steps every world with the actions of ``step_async``."""
        if self._actions is None:
            raise ValueError("actions: step_wait() without step_async()")
        actions, self._actions = self._actions, None
        obs, rewards, _terminated, truncated, info = self._core.step(actions)
        dones = np.repeat(truncated, self.agents)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if "final_observation" in info:
            final = self._flat(info["final_observation"])
            for i in np.flatnonzero(dones):
                infos[i] = {"terminal_observation": final[i], "TimeLimit.truncated": True}
        return self._flat(obs), rewards.reshape(-1).astype(np.float32), dones, infos

    def close(self) -> None:
        """Releases the worlds."""
        self._core.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """An attribute of the sub-envs (they share the adapter's)."""
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Sets an attribute for every sub-env (they share one)."""
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        """Calls a method of the adapter once per named sub-env."""
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: Any = None
    ) -> list[bool]:
        """No sub-env is a wrapped Gymnasium env."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One frame per world, repeated for its agents' sub-envs."""
        frames = [self._core.render(w) for w in range(self.num_worlds)]
        return [frames[i // self.agents] for i in range(self.num_envs)]

    def _get_indices(self, indices: Any) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return list(indices)
