"""TorchRL's PPO on our world, every Kilobot one member of the group ``"agents"`` with shared
parameters (IPPO, as TorchRL's multi-agent tutorial trains VMAS): a smoke-sized run by default
to show the pieces fit, not a tuned benchmark.

    python benches/peers/torchrl_ippo_swarm.py --iterations 3      # a few seconds
    python benches/peers/torchrl_ippo_swarm.py --task push --iterations 100 --worlds 32

Prints the mean episode reward per agent and step of each collected batch.
"""

from __future__ import annotations

import argparse

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from swarm_bench.torchrl_env import SwarmTorchRLEnv

TASKS = {"assembly": "assemble", "push": "push"}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", choices=sorted(TASKS), default="assembly")
    p.add_argument("--worlds", type=int, default=8)
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args()
    torch.manual_seed(a.seed)
    env = SwarmTorchRLEnv(TASKS[a.task], num_worlds=a.worlds, seed=a.seed)
    obs = env.observation_spec["agents", "observation"].shape[-1]
    n = env.n_agents
    # one set of weights for every agent (share_params), each agent on its own observation
    policy_net = nn.Sequential(
        MultiAgentMLP(obs, 4, n, centralised=False, share_params=True, depth=2, num_cells=64,
                      activation_class=nn.Tanh),
        NormalParamExtractor(),
    )
    policy = ProbabilisticActor(
        TensorDictModule(policy_net, in_keys=[("agents", "observation")],
                         out_keys=[("agents", "loc"), ("agents", "scale")]),
        spec=env.action_spec, in_keys=[("agents", "loc"), ("agents", "scale")],
        out_keys=[env.action_key], distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True,
    )
    critic = TensorDictModule(
        MultiAgentMLP(obs, 1, n, centralised=False, share_params=True, depth=2, num_cells=64,
                      activation_class=nn.Tanh),
        in_keys=[("agents", "observation")], out_keys=[("agents", "state_value")],
    )
    frames = a.worlds * 512  # one episode of every world per batch
    collector = Collector(env, policy, frames_per_batch=frames, total_frames=frames * a.iterations,
                          auto_register_policy_transforms=False)
    buffer = ReplayBuffer(storage=LazyTensorStorage(frames), sampler=SamplerWithoutReplacement(),
                          batch_size=512)
    loss = ClipPPOLoss(actor_network=policy, critic_network=critic, entropy_coeff=0.0)
    loss.set_keys(reward=("agents", "reward"), action=env.action_key,
                  value=("agents", "state_value"), done=("agents", "done"),
                  terminated=("agents", "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), 3e-4)
    for i, batch in enumerate(collector):
        # the world's done flags, broadcast to its agents (the value estimator's shape)
        for key in ("done", "terminated"):
            shape = batch.get(("next", "agents", "reward")).shape
            batch.set(("next", "agents", key), batch.get(("next", key)).unsqueeze(-1).expand(shape))
        with torch.no_grad():
            loss.value_estimator(batch, params=loss.critic_network_params,
                                 target_params=loss.target_critic_network_params)
        buffer.extend(batch.reshape(-1))
        for _ in range(10 * frames // 512):
            out = loss(buffer.sample())
            (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
            nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
            optim.step()
            optim.zero_grad()
        collector.update_policy_weights_()
        reward = batch.get(("next", "agents", "reward")).mean().item()
        print(f"iteration {i + 1}: mean reward per agent and step {reward:.5f}", flush=True)


if __name__ == "__main__":
    main()
