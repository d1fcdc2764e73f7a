"""Gymnasium adapters over the native :class:`~swarm_bench.VecEnv`.

:class:`SwarmVectorEnv` is a ``gymnasium.vector.VectorEnv`` whose sub-envs are worlds: each
takes the swarm's joint action ``(max_agents, 2)`` and returns the shared reward.
:class:`SwarmEnv` is one world as a ``gymnasium.Env``. Observations are a ``Dict`` of the sets
layout's arrays, or the flat layout's ``(max_agents, flat_dim)`` array (a ``Box``, so that
``NormalizeObservation`` and other Box wrappers apply); bounds are infinite wherever sensing
noise could carry a value past its nominal range.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ._native import VecEnv

RENDER_FPS = 10
"""Frames per second of ``render()`` sequences: one frame per env step of 0.1 s of Kilobot time
(the GIFs' rate)."""

GYMNASIUM_IDS = {
    "swarm_bench/Push-v0": "push",
    "swarm_bench/Assemble-v0": "assemble",
    "swarm_bench/Segregate-v0": "segregate",
    "swarm_bench/MoveToCenter-v0": "move_to_center",
}
"""The registered ids and the task each opens."""


def register_envs() -> None:
    """Registers :data:`GYMNASIUM_IDS` for ``gymnasium.make`` and ``gymnasium.make_vec``
    (done on ``import swarm_bench``)."""
    for env_id, task in GYMNASIUM_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="swarm_bench.gymnasium_env:SwarmEnv",
            vector_entry_point="swarm_bench.gymnasium_env:SwarmVectorEnv",
            kwargs={"scenario": task},
        )


def _unbounded(shape: tuple[int, ...]) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, shape, np.float32)


def _mask(shape: tuple[int, ...]) -> spaces.Box:
    return spaces.Box(0, 1, shape, np.bool_)


def observation_space(core: VecEnv) -> spaces.Space[Any]:
    """One world's observation space in the core's layout."""
    a, n, o = core.max_agents, max(core.max_agents - 1, 0), core.max_objects
    if core.layout == "flat":
        return _unbounded((a, core.flat_dim))
    if core.layout != "sets":
        raise ValueError(
            f"layout: {core.layout!r} has no Gymnasium space (it is not padded); use the native "
            "VecEnv for the ragged layout"
        )
    return spaces.Dict(
        {
            "agents": _unbounded((a, n, core.agent_dim)),
            "agents_mask": _mask((a, n)),
            "objects": _unbounded((a, o, core.object_dim)),
            "objects_mask": _mask((a, o)),
            "proprio": _unbounded((a, core.proprio_dim)),
            "agent_mask": _mask((a,)),
        }
    )


def action_space(core: VecEnv) -> spaces.Box:
    """One world's joint action: ``(v, w)`` per agent in ``[-1, 1]``. Finite values beyond
    saturate in the world (as ``World::step`` documents); padded agents' rows are ignored."""
    return spaces.Box(-1.0, 1.0, (core.max_agents, 2), np.float32)


def _info_dict(info: dict[str, Any], num_envs: int) -> dict[str, Any]:
    """The core's info arrays with Gymnasium's ``_key`` masks."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if key in ("final_observation", "_final_observation"):
            continue
        out[key] = value
        out[f"_{key}"] = np.ones(num_envs, dtype=np.bool_)
    return out


_MODES = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


def _to_mode(mode: AutoresetMode | str) -> AutoresetMode:
    if isinstance(mode, AutoresetMode):
        return mode
    for m, name in _MODES.items():
        if str(mode).lower() in (name, m.value.lower()):
            return m
    raise ValueError(
        f"autoreset_mode: {mode!r}: expected an AutoresetMode or 'next_step', 'same_step', "
        "'disabled'"
    )


class SwarmVectorEnv(VectorEnv):  # type: ignore[misc]
    """``num_envs`` worlds of one scenario as a Gymnasium vector env, stepped in Rust.

    Args:
        scenario: a task name (``push``, ``assemble``, ``segregate``, ``move_to_center``), a run
            folder, a scenario or training config file, or TOML text.
        num_envs: the number of worlds.
        seed: the seed of the first episodes (world ``i``: ``derive_seed(seed, i)``).
        layout: ``"sets"`` (a ``Dict`` observation) or ``"flat"`` (a ``Box``).
        sensing: ``[sensing]`` keys replacing the scenario's (``range``, ``distance_noise``,
            ``bearing_noise``, ``drop``, ``mode``).
        num_threads: threads stepping the worlds (default: all cores).
        render_mode: ``None`` or ``"rgb_array"`` (``render()`` returns one frame per world).
        autoreset_mode: ``NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED``.
    """

    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array"],
        "render_fps": RENDER_FPS,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        scenario: str = "assemble",
        num_envs: int = 1,
        *,
        seed: int = 0,
        layout: str = "sets",
        sensing: dict[str, float | str] | None = None,
        num_threads: int | None = None,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ) -> None:
        mode = _to_mode(autoreset_mode)
        self._core = VecEnv(
            scenario,
            num_envs=num_envs,
            seed=seed,
            layout=layout,
            sensing=sensing,
            num_threads=num_threads,
            render_mode=render_mode,
            autoreset_mode=_MODES[mode],
        )
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.single_observation_space = observation_space(self._core)
        self.single_action_space = action_space(self._core)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._flat = layout == "flat"

    @property
    def core(self) -> VecEnv:
        """The native env."""
        return self._core

    def _obs(self, obs: dict[str, np.ndarray]) -> Any:
        return obs["flat"] if self._flat else obs

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Resets every world, or those ``options["reset_mask"]`` names; ``seed`` seeds world
        ``i`` by ``derive_seed(seed, i)``."""
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise TypeError(f"seed: expected an int, got {type(seed).__name__}")
        mask = None if options is None else options.get("reset_mask")
        obs, info = self._core.reset(seed=seed, reset_mask=mask)
        return self._obs(obs), _info_dict(info, self.num_envs)

    def step(
        self, actions: np.ndarray
    ) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Steps every world; returns the shared reward of each world."""
        obs, rewards, terminated, truncated, info = self._core.step(actions)
        out = _info_dict(info, self.num_envs)
        if "final_observation" in info:
            done = info["_final_observation"]
            final = info["final_observation"]
            items = np.empty(self.num_envs, dtype=object)
            infos = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(done):
                items[i] = final["flat"][i] if self._flat else {k: v[i] for k, v in final.items()}
                infos[i] = {k: v[i] for k, v in info.items() if not k.startswith(("_", "final"))}
            out["final_obs"], out["_final_obs"] = items, done.copy()
            out["final_info"], out["_final_info"] = infos, done.copy()
        return self._obs(obs), rewards[:, 0].copy(), terminated, truncated, out

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One RGB frame per world (``render_mode="rgb_array"``), else ``None``."""
        if self.render_mode is None:
            return None
        return tuple(self._core.render(i) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        """Releases the worlds."""
        self._core.close()


class SwarmEnv(gymnasium.Env):  # type: ignore[misc]
    """One world as a Gymnasium env: the swarm's joint action ``(max_agents, 2)``, the shared
    reward. The swarm's size is fixed: a scenario with an agent-count range is refused (its
    spaces would change from episode to episode); use :class:`SwarmVectorEnv`, whose agent mask
    covers ranges.

    Args are those of :class:`SwarmVectorEnv` without ``num_envs`` and ``autoreset_mode``.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(
        self,
        scenario: str = "assemble",
        *,
        seed: int = 0,
        layout: str = "sets",
        sensing: dict[str, float | str] | None = None,
        num_threads: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        self._core = VecEnv(
            scenario,
            num_envs=1,
            seed=seed,
            layout=layout,
            sensing=sensing,
            num_threads=num_threads,
            render_mode=render_mode,
            autoreset_mode="disabled",
        )
        if self._core.min_agents != self._core.max_agents:
            raise ValueError(
                f"agents.count: the scenario draws {self._core.min_agents}-"
                f"{self._core.max_agents} agents per episode; a single Gymnasium env needs a "
                "fixed count (use SwarmVectorEnv, whose agent mask covers ranges)"
            )
        self.render_mode = render_mode
        self.observation_space = observation_space(self._core)
        self.action_space = action_space(self._core)
        self._flat = layout == "flat"

    @property
    def core(self) -> VecEnv:
        """The native env (one world)."""
        return self._core

    def _obs(self, obs: dict[str, np.ndarray]) -> Any:
        return obs["flat"][0] if self._flat else {k: v[0] for k, v in obs.items()}

    @staticmethod
    def _info(info: dict[str, Any]) -> dict[str, Any]:
        return {k: v[0].item() for k, v in info.items() if not k.startswith(("_", "final"))}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Starts an episode; ``seed`` seeds the world by ``derive_seed(seed, 0)``."""
        super().reset(seed=seed)
        obs, info = self._core.reset(seed=seed)
        return self._obs(obs), self._info(info)

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """One env step with the joint action."""
        if not isinstance(action, np.ndarray):
            raise TypeError(
                f"actions: expected a float32 array of shape {self.action_space.shape}, got "
                f"{type(action).__name__}"
            )
        obs, rewards, terminated, truncated, info = self._core.step(action[None])
        return (
            self._obs(obs),
            float(rewards[0, 0]),
            bool(terminated[0]),
            bool(truncated[0]),
            self._info(info),
        )

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The world as an RGB array (``render_mode="rgb_array"``), else ``None``."""
        if self.render_mode is None:
            return None
        return self._core.render(0)

    def close(self) -> None:
        """Releases the world."""
        self._core.close()
