"""Whole evaluation episodes played from Python, as ``swarm-bench eval`` plays them.

Episode ``k`` of an evaluation seeded by ``seed`` is world ``k`` of a :class:`~swarm_bench.VecEnv`
reset with that seed (``derive_seed(seed, k)``), so these episodes are the CLI's. Sums are taken
in float64, one value after the other, in the CLI's order, so the figures agree to the last
digit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._native import EVAL_SEED, Policy, VecEnv

Actor = Callable[[dict[str, np.ndarray]], np.ndarray]
"""Anything that maps an observation batch to actions ``(worlds, max_agents, 2)`` float32."""


@dataclass(frozen=True)
class EpisodeResult:
    """What :func:`evaluate_policy` measured, with the CLI's ``eval.json`` names."""

    returns: list[float]
    """Every episode's return."""
    final_pair_distances: list[float]
    """Every episode's mean pairwise object distance at its end."""

    @property
    def mean_return(self) -> float:
        """The mean episode return."""
        return _mean(self.returns)

    @property
    def std_return(self) -> float:
        """The population standard deviation of the returns."""
        m = self.mean_return
        return float(np.sqrt(_mean([(r - m) * (r - m) for r in self.returns])))

    @property
    def mean_final_pair_distance(self) -> float:
        """The mean final pairwise object distance."""
        return _mean(self.final_pair_distances)

    def to_eval(self, policy: str, agents: int, objects: int) -> dict[str, Any]:
        """The evaluation as ``eval.json`` writes one side of it (what :func:`judge` reads)."""
        return {
            "mean_return": self.mean_return,
            "std_return": self.std_return,
            "returns": list(self.returns),
            "mean_final_pair_distance": self.mean_final_pair_distance,
            "agents": agents,
            "objects": objects,
            "policy": policy,
        }


def _mean(values: list[float]) -> float:
    # a plain left-to-right sum, as Rust's `Iterator::sum` (Python 3.12's `sum` compensates)
    total = 0.0
    for v in values:
        total += v
    return total / max(len(values), 1)


def evaluate_policy(
    policy: Policy | Actor | None,
    scenario: str,
    *,
    episodes: int = 20,
    seed: int = EVAL_SEED,
    layout: str = "sets",
    random_actions_seed: int | None = None,
) -> EpisodeResult:
    """Plays ``episodes`` whole episodes of ``scenario`` (a run folder, for example) through
    :meth:`VecEnv.step` and returns their returns and final pair distances. ``policy`` is a run's
    :class:`Policy` (its mean action, on the sets layout), or any function from an observation in
    ``layout`` to actions (a peer's learner); with ``None`` the agents act uniformly at random
    (numpy's generator seeded by ``random_actions_seed``; not the CLI's random stream)."""
    if episodes < 1:
        raise ValueError(f"episodes: {episodes}: must be at least 1")
    if isinstance(policy, Policy) and layout != "sets":
        raise ValueError(f"layout: a run's Policy acts on the sets layout, not {layout!r}")
    env = VecEnv(scenario, num_envs=episodes, seed=seed, layout=layout, autoreset_mode="disabled")
    try:
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(random_actions_seed)
        returns = [0.0] * episodes
        finals = [0.0] * episodes
        for _ in range(env.episode_length):
            if policy is None:
                actions = rng.uniform(-1.0, 1.0, (episodes, env.max_agents, 2)).astype(np.float32)
            elif isinstance(policy, Policy):
                actions = policy.act(obs)
            else:
                actions = policy(obs)
            obs, rewards, _terminated, truncated, info = env.step(actions)
            for k in range(episodes):
                returns[k] += float(rewards[k, 0])
            if bool(truncated.all()):
                break
        distances = info["mean_pairwise_distance"]
        for k in range(episodes):
            finals[k] = float(distances[k])
        return EpisodeResult(returns=returns, final_pair_distances=finals)
    finally:
        env.close()
