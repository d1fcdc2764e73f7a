"""The Kilobot swarm tasks of swarm-bench, stepped in Rust, from Python.

The core is :class:`VecEnv`: ``num_envs`` worlds of one scenario stepped in parallel in Rust with
the GIL released, returning numpy arrays in the ``sets``, ``flat`` or ``ragged`` layout.
:class:`Policy` acts with a trained run's mean action. Framework adapters are imported on first
use, so only the framework you use needs to be installed:

- :class:`SwarmVectorEnv`: a Gymnasium ``VectorEnv`` (one world per sub-env, the swarm's joint
  action), :class:`SwarmEnv`: a single-world Gymnasium ``Env``;
- :class:`SwarmParallelEnv`: a PettingZoo ``ParallelEnv`` (one world, one agent per Kilobot).

Importing the package registers the Gymnasium ids ``swarm_bench/Push-v0``,
``swarm_bench/Assemble-v0``, ``swarm_bench/Segregate-v0`` and ``swarm_bench/MoveToCenter-v0``
when Gymnasium is installed.

Example::

    import numpy as np
    import swarm_bench

    env = swarm_bench.VecEnv("assemble", num_envs=4, seed=1)
    obs, info = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(env.episode_length):
        actions = rng.uniform(-1, 1, (4, env.max_agents, 2)).astype(np.float32)
        obs, rewards, terminated, truncated, info = env.step(actions)
    print(info["mean_pairwise_distance"])
"""

from __future__ import annotations

import importlib.util
from typing import TYPE_CHECKING, Any

from ._native import (
    EVAL_SEED,
    MAX_ENVS,
    MAX_OBSERVATION_FLOATS,
    TASKS,
    Policy,
    SwarmBenchError,
    VecEnv,
    __version__,
    derive_seed,
    judge,
)
from .episodes import EpisodeResult, evaluate_policy

if TYPE_CHECKING:
    from .gymnasium_env import SwarmEnv, SwarmVectorEnv
    from .pettingzoo_env import SwarmParallelEnv

__all__ = [
    "EVAL_SEED",
    "MAX_ENVS",
    "MAX_OBSERVATION_FLOATS",
    "TASKS",
    "EpisodeResult",
    "Policy",
    "SwarmBenchError",
    "SwarmEnv",
    "SwarmParallelEnv",
    "SwarmVectorEnv",
    "VecEnv",
    "__version__",
    "derive_seed",
    "evaluate_policy",
    "judge",
]

_LAZY = {
    "SwarmEnv": "gymnasium_env",
    "SwarmVectorEnv": "gymnasium_env",
    "SwarmParallelEnv": "pettingzoo_env",
}


def __getattr__(name: str) -> Any:
    """Imports a framework adapter on first use."""
    if name in _LAZY:
        module = importlib.import_module(f".{_LAZY[name]}", __name__)
        return getattr(module, name)
    raise AttributeError(f"module 'swarm_bench' has no attribute {name!r}")


if importlib.util.find_spec("gymnasium") is not None:
    from .gymnasium_env import register_envs as _register_envs

    _register_envs()
