"""A PettingZoo ``ParallelEnv`` over one native world: each Kilobot an agent.

``possible_agents`` are ``kilobot_0`` ... ``kilobot_{max_agents - 1}``; ``agents`` are the
current episode's (all of them, or the first ``n`` when the scenario draws its count). Each
agent observes its own rows of the sets layout and acts with ``(v, w)`` in ``[-1, 1]``; every
agent gets the task's shared reward. Episodes end by their time limit only: ``truncations`` are
all true at the last step, ``terminations`` never, and ``agents`` is then empty. ``state()`` is
the global state a central critic sees.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ._native import VecEnv

RENDER_FPS = 10


class SwarmParallelEnv(ParallelEnv):  # type: ignore[misc]
    """One world of a scenario with one PettingZoo agent per Kilobot.

    Args:
        scenario: a task name (``push``, ``assemble``, ``segregate``, ``move_to_center``), a run
            folder, a scenario or training config file, or TOML text.
        seed: the seed of the first episode (``derive_seed(seed, 0)``).
        sensing: ``[sensing]`` keys replacing the scenario's.
        render_mode: ``None`` or ``"rgb_array"``.
    """

    metadata: dict[str, Any] = {
        "name": "swarm_bench_v0",
        "render_modes": ["rgb_array"],
        "render_fps": RENDER_FPS,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str = "assemble",
        *,
        seed: int = 0,
        sensing: dict[str, float | str] | None = None,
        render_mode: str | None = None,
    ) -> None:
        self._core = VecEnv(
            scenario,
            num_envs=1,
            seed=seed,
            sensing=sensing,
            render_mode=render_mode,
            autoreset_mode="disabled",
        )
        core = self._core
        self.render_mode = render_mode
        self.possible_agents: list[str] = [f"kilobot_{i}" for i in range(core.max_agents)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        n, o = max(core.max_agents - 1, 0), core.max_objects
        inf = np.inf
        self._observation_space = spaces.Dict(
            {
                "agents": spaces.Box(-inf, inf, (n, core.agent_dim), np.float32),
                "agents_mask": spaces.Box(0, 1, (n,), np.bool_),
                "objects": spaces.Box(-inf, inf, (o, core.object_dim), np.float32),
                "objects_mask": spaces.Box(0, 1, (o,), np.bool_),
                "proprio": spaces.Box(-inf, inf, (core.proprio_dim,), np.float32),
            }
        )
        self._action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.state_space = spaces.Box(-inf, inf, (core.global_state_dim,), np.float32)
        self._obs: dict[str, np.ndarray] = {}

    @property
    def core(self) -> VecEnv:
        """The native env (one world)."""
        return self._core

    @functools.lru_cache(maxsize=None)  # noqa: B019 (one space object per agent, as PettingZoo asks)
    def observation_space(self, agent: str) -> spaces.Space[Any]:
        """Every agent's observation space (the same object on every call)."""
        self._check_agent(agent)
        return self._observation_space

    @functools.lru_cache(maxsize=None)  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space[Any]:
        """Every agent's action space (the same object on every call)."""
        self._check_agent(agent)
        return self._action_space

    def _check_agent(self, agent: str) -> None:
        if agent not in self._index:
            raise ValueError(f"agent: {agent!r} is not one of kilobot_0..kilobot_{len(self._index) - 1}")

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        keys = ("agents", "agents_mask", "objects", "objects_mask", "proprio")
        return {a: {k: self._obs[k][0, i] for k in keys} for i, a in enumerate(self.agents)}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        """Starts an episode; ``seed`` seeds the world by ``derive_seed(seed, 0)``."""
        self._obs, info = self._core.reset(seed=seed)
        self.agents = self.possible_agents[: int(info["agents"][0])]
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[
        dict[str, Any],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """One env step with each live agent's ``(v, w)``."""
        if not self.agents:
            raise ValueError("actions: the episode has ended (agents is empty): call reset()")
        joint = np.zeros((1, self._core.max_agents, 2), dtype=np.float32)
        for agent in self.agents:
            if agent not in actions:
                raise ValueError(f"actions: no action for {agent!r}")
        for agent, action in actions.items():
            if agent not in self.agents:
                raise ValueError(f"actions: {agent!r} is not a live agent")
            a = np.asarray(action)
            if a.dtype != np.float32 or a.shape != (2,):
                raise TypeError(
                    f"actions[{agent!r}]: expected a float32 array of shape (2,), got "
                    f"{a.dtype} {a.shape}"
                )
            joint[0, self._index[agent]] = a
        self._obs, rewards, terminated, truncated, info = self._core.step(joint)
        agents = self.agents
        reward = float(rewards[0, 0])
        done = bool(truncated[0])
        observations = self._observations()
        metrics = {
            k: float(v[0])
            for k, v in info.items()
            if k in ("mean_pairwise_distance", "within_group_spread", "between_group_distance")
        }
        out = (
            observations,
            {a: reward for a in agents},
            {a: bool(terminated[0]) for a in agents},
            {a: done for a in agents},
            {a: dict(metrics) for a in agents},
        )
        if done:
            self.agents = []
        return out

    def state(self) -> np.ndarray:
        """The global state: every agent's and object's pose in the world frame, padded, each
        slot with a valid flag (``VecEnv.global_state``)."""
        return self._core.global_state(0)

    def render(self) -> np.ndarray | None:
        """The world as an RGB array (``render_mode="rgb_array"``), else ``None``."""
        if self.render_mode is None:
            return None
        return self._core.render(0)

    def close(self) -> None:
        """Releases the world."""
        self._core.close()
