"""The swarm as one fixed-size vector per agent, for learners that take plain vectors (the
Stable-Baselines3 and TorchRL adapters): the flat layout as it is, or the sets layout
flattened. Both need a fixed agent count."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._native import VecEnv


def open_fixed(scenario: str, who: str, **kwargs: Any) -> VecEnv:
    """A native env of ``scenario`` whose agent count is fixed; ``who`` names the adapter in the
    error for a count range."""
    core = VecEnv(scenario, **kwargs)
    if core.min_agents != core.max_agents:
        raise ValueError(
            f"agents.count: the scenario draws {core.min_agents}-{core.max_agents} agents per "
            f"episode; {who} needs a fixed count"
        )
    return core


def check_layout(layout: str) -> None:
    """Only the padded layouts flatten."""
    if layout not in ("flat", "sets"):
        raise ValueError(f"layout: {layout!r}: expected 'flat' or 'sets'")


def flatten_sets(obs: dict[str, np.ndarray]) -> np.ndarray:
    """The sets layout as one float32 vector per agent, ``(worlds, agents, width)``: the agent
    rows, their mask, the object rows, their mask, the proprioception."""
    w, a = obs["agent_mask"].shape
    parts = [
        obs["agents"].reshape(w, a, -1),
        obs["agents_mask"].astype(np.float32),
        obs["objects"].reshape(w, a, -1),
        obs["objects_mask"].astype(np.float32),
        obs["proprio"],
    ]
    return np.concatenate(parts, axis=2)


def width(core: VecEnv, layout: str) -> int:
    """The length of one agent's vector."""
    if layout == "flat":
        return core.flat_dim
    n, o = core.max_agents - 1, core.max_objects
    return n * core.agent_dim + n + o * core.object_dim + o + core.proprio_dim


def vectors(obs: dict[str, np.ndarray], layout: str) -> np.ndarray:
    """Every agent's vector, ``(worlds, agents, width)``."""
    return np.ascontiguousarray(obs["flat"] if layout == "flat" else flatten_sets(obs))
