"""A TorchRL ``EnvBase`` over the native worlds: batch size ``(num_worlds,)``, the Kilobots as the
group ``"agents"`` of shape ``(num_worlds, agents, ...)``, as TorchRL's multi-agent envs (and
BenchMARL's tasks) lay them out.

Keys: ``("agents", "observation")`` (the flat layout, or the sets layout flattened),
``("agents", "action")`` (``(v, w)`` in ``[-1, 1]``), ``("agents", "reward")`` (the shared
reward, one per agent), and ``done`` / ``terminated`` / ``truncated`` per world. Resets follow
TorchRL: a ``"_reset"`` mask resets only the worlds it names. Fixed agent counts only.

Example::

    from torchrl.envs.utils import check_env_specs
    from swarm_bench.torchrl_env import SwarmTorchRLEnv

    env = SwarmTorchRLEnv("assemble", num_worlds=8, seed=1)
    check_env_specs(env)
    rollout = env.rollout(100)   # a TensorDict of batch size (8, 100)
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from ._native import VecEnv
from .vectors import check_layout, open_fixed, vectors, width


class SwarmTorchRLEnv(EnvBase):  # type: ignore[misc]
    """``num_worlds`` worlds of a scenario as one batched TorchRL env.

    Args:
        scenario: a task name, a run folder, a scenario or training config file, or TOML text.
        num_worlds: the batch size.
        seed: the first episodes' seed (world ``w``: ``derive_seed(seed, w)``); ``set_seed``
            replaces it for the next reset.
        layout: ``"flat"`` or ``"sets"`` (flattened).
        sensing: ``[sensing]`` keys replacing the scenario's.
        num_threads: threads stepping the worlds.
        device: where the tensors are put (the worlds step on the CPU).
    """

    def __init__(
        self,
        scenario: str = "assemble",
        num_worlds: int = 8,
        *,
        seed: int = 0,
        layout: str = "flat",
        sensing: dict[str, float | str] | None = None,
        num_threads: int | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([num_worlds]))
        check_layout(layout)
        self._core = core = open_fixed(
            scenario,
            "a TorchRL agent group",
            num_envs=num_worlds,
            seed=seed,
            layout=layout,
            sensing=sensing,
            num_threads=num_threads,
            autoreset_mode="disabled",
        )
        self.layout = layout
        self.n_agents = core.max_agents
        self._pending_seed: int | None = None
        w, a = num_worlds, self.n_agents
        group = (w, a)
        self.observation_spec = Composite(
            agents=Composite(
                observation=Unbounded(shape=(w, a, width(core, layout)), dtype=torch.float32, device=device),
                shape=group,
            ),
            shape=(w,),
        )
        self.action_spec = Composite(
            agents=Composite(
                action=Bounded(-1.0, 1.0, shape=(w, a, 2), dtype=torch.float32, device=device),
                shape=group,
            ),
            shape=(w,),
        )
        self.reward_spec = Composite(
            agents=Composite(
                reward=Unbounded(shape=(w, a, 1), dtype=torch.float32, device=device),
                shape=group,
            ),
            shape=(w,),
        )
        flag = {
            key: Categorical(2, shape=(w, 1), dtype=torch.bool, device=device)
            for key in ("done", "terminated", "truncated")
        }
        self.done_spec = Composite(**flag, shape=(w,))

    @property
    def core(self) -> VecEnv:
        """The native env."""
        return self._core

    def _observation(self, obs: dict[str, np.ndarray]) -> torch.Tensor:
        return torch.from_numpy(vectors(obs, self.layout)).to(self.device)

    def _group(self, entries: dict[str, torch.Tensor]) -> TensorDict:
        shape = torch.Size([self.batch_size[0], self.n_agents])
        return TensorDict(entries, batch_size=shape, device=self.device)

    def _flags(self, terminated: np.ndarray, truncated: np.ndarray) -> dict[str, torch.Tensor]:
        term = torch.from_numpy(terminated.copy()).reshape(-1, 1).to(self.device)
        trunc = torch.from_numpy(truncated.copy()).reshape(-1, 1).to(self.device)
        return {"done": term | trunc, "terminated": term, "truncated": trunc}

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(-1).cpu().numpy().astype(np.bool_)
        seed, self._pending_seed = self._pending_seed, None
        obs, _ = self._core.reset(seed=seed, reset_mask=mask)
        n = self.batch_size[0]
        none = np.zeros(n, dtype=np.bool_)
        agents = self._group({"observation": self._observation(obs)})
        return TensorDict(
            {"agents": agents, **self._flags(none, none)},
            batch_size=self.batch_size,
            device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict["agents", "action"].detach().cpu().numpy().astype(np.float32)
        obs, rewards, terminated, truncated, _ = self._core.step(action)
        reward = torch.from_numpy(rewards).unsqueeze(-1).to(self.device)
        agents = self._group({"observation": self._observation(obs), "reward": reward})
        return TensorDict(
            {"agents": agents, **self._flags(terminated, truncated)},
            batch_size=self.batch_size,
            device=self.device,
        )

    def _set_seed(self, seed: int | None) -> None:
        self._pending_seed = seed
