"""Stable-Baselines3's PPO on our tasks, beside our TRPO: the assembly scenario of
experiments/assembly.toml and the push scenario of experiments/push.toml, at those experiments'
env-step budget, judged as `swarm-bench eval` judges our runs.

    python benches/peers/sb3_ppo_swarm.py --task assembly --seeds 101 102 103 104 105
    python benches/peers/sb3_ppo_swarm.py --task push --seeds 101 --budget-fraction 0.01  # a try

Every agent is one SB3 sub-env (`swarm_bench.sb3_env.SwarmSB3VecEnv`, the flat layout: the MLP
baseline's input), 32 worlds of 10 agents. PPO's settings were fixed before the first run and are
not tuned on these seeds: `MlpPolicy`, `n_steps = 512` (one episode per rollout), gamma 0.99,
GAE lambda 0.95, SB3's defaults otherwise. The budget is the experiments' 50 iterations x 16,384
world steps = 819,200 world steps, which are 8,192,000 SB3 steps with 10 agents per world (our
TRPO records 8 of the 10 agents of each step: 6,553,600 samples). The trained policy's
deterministic action is evaluated on the 20 episodes of seed 1000 that `swarm-bench eval` plays
(`swarm_bench.evaluate_policy`), the random policy's figures are `swarm-bench eval --random` on
the same episodes, and `swarm_bench.judge` (the project's `Criterion`) says learned / assembled.

A run checkpoints its model every few minutes into OUT/SEED/checkpoint.zip and resumes from it
(the worlds start new episodes then: a resumed run is not the uninterrupted one bit for bit); its
small files (`log.csv`, `eval.json`, `metadata.json`) are written atomically.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[2]
TASKS = {
    # the experiment's base config (its scenario) and a committed TRPO run of that scenario, whose
    # folder `swarm-bench eval --random` plays the random policy in
    "assembly": ("configs/assembly-quick-0.2.toml", "results/assembly/mean-max/seed-102", "assemble"),
    "push": ("configs/push-quick.toml", "results/push/mean-max/seed-103", "push"),
}
WORLDS, N_STEPS, GAMMA, GAE_LAMBDA = 32, 512, 0.99, 0.95
WORLD_STEPS = 50 * 16_384
EVAL_EPISODES, EVAL_SEED = 20, 1000
CHECKPOINT_SECONDS = 300


def write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def cpu_name() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor()


def random_policy(run: str, binary: Path) -> dict[str, Any]:
    out = subprocess.run(
        [str(binary), "eval", "--run", run, "--random", "--episodes", str(EVAL_EPISODES),
         "--seed", str(EVAL_SEED)],
        cwd=REPO, capture_output=True, text=True, check=True,
    )
    return json.loads(out.stdout)


def train_one(
    task: str, seed: int, out: Path, binary: Path, fraction: float, threads: int
) -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    import swarm_bench
    from swarm_bench.sb3_env import SwarmSB3VecEnv

    config, random_run, task_name = TASKS[task]
    run = out / f"seed-{seed}"
    run.mkdir(parents=True, exist_ok=True)
    if (run / "eval.json").exists():
        print(f"{task} seed {seed}: done before", file=sys.stderr)
        return
    torch.set_num_threads(threads)
    env = SwarmSB3VecEnv(str(REPO / config), num_worlds=WORLDS, seed=seed, num_threads=threads)
    agents = env.agents
    total = int(WORLD_STEPS * agents * fraction)
    checkpoint = run / "checkpoint.zip"
    log_path = run / "log.csv"
    rows: list[dict[str, Any]] = []
    if log_path.exists():
        rows = list(csv.DictReader(log_path.open()))
    spent = float(rows[-1]["wall_time"]) if rows else 0.0
    if checkpoint.exists():
        model = PPO.load(checkpoint, env=env, device="cpu")
        # new episodes on resume, seeded by how far the run got
        env.seed(seed + model.num_timesteps)
    else:
        model = PPO("MlpPolicy", env, n_steps=N_STEPS, gamma=GAMMA, gae_lambda=GAE_LAMBDA,
                    seed=seed, device="cpu", verbose=0)
    start = time.perf_counter()

    class Progress(BaseCallback):  # type: ignore[misc]
        """Logs each rollout's episode returns and checkpoints every few minutes."""

        def __init__(self) -> None:
            super().__init__()
            self.saved = time.perf_counter()

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            # the mean return of the last 100 finished episodes (SB3's buffer): assembly's episodes
            # end with each rollout (n_steps is their length), push's with every second one
            returns = [ep["r"] for ep in self.model.ep_info_buffer] if self.model.ep_info_buffer else []
            rows.append({
                "timesteps": self.model.num_timesteps,
                "world_steps": self.model.num_timesteps // agents,
                "return_mean": float(np.mean(returns)) if returns else float("nan"),
                "wall_time": spent + time.perf_counter() - start,
            })
            if time.perf_counter() - self.saved > CHECKPOINT_SECONDS:
                self.save()

        def save(self) -> None:
            tmp = run / "checkpoint.tmp.zip"
            self.model.save(tmp)
            os.replace(tmp, checkpoint)
            write_log()
            self.saved = time.perf_counter()

    def write_log() -> None:
        lines = ["timesteps,world_steps,return_mean,wall_time"]
        lines += [f"{r['timesteps']},{r['world_steps']},{r['return_mean']},{r['wall_time']}" for r in rows]
        write_atomic(log_path, "\n".join(lines) + "\n")

    from stable_baselines3.common.vec_env import VecMonitor

    model.set_env(VecMonitor(env))
    progress = Progress()
    remaining = total - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=progress, reset_num_timesteps=False)
    progress.save()
    width = env.core.flat_dim

    def act(obs: dict[str, np.ndarray]) -> np.ndarray:
        flat = obs["flat"].reshape(-1, width)
        actions, _ = model.predict(flat, deterministic=True)
        return np.asarray(actions, dtype=np.float32).reshape(obs["flat"].shape[0], -1, 2)

    trained = swarm_bench.evaluate_policy(
        act, str(REPO / config), episodes=EVAL_EPISODES, seed=EVAL_SEED, layout="flat"
    ).to_eval("deterministic", agents, env.core.max_objects)
    random = random_policy(random_run, binary)
    verdict = swarm_bench.judge(task_name, json.dumps(trained), json.dumps(random))
    wall = spent + time.perf_counter() - start
    result = {
        "trained": trained, "random": random, **verdict,
        "return_difference": trained["mean_return"] - random["mean_return"],
        "episodes": EVAL_EPISODES, "seed": EVAL_SEED, "task": task_name,
    }
    meta = {
        "task": task, "config": config, "seed": seed, "sb3_steps": total, "world_steps": total // agents,
        "worlds": WORLDS, "n_steps": N_STEPS, "gamma": GAMMA, "gae_lambda": GAE_LAMBDA,
        "wall_time_s": wall, "threads": threads, "cpu": cpu_name(), "python": platform.python_version(),
        "torch": torch.__version__, "stable_baselines3": __import__("stable_baselines3").__version__,
    }
    write_atomic(run / "metadata.json", json.dumps(meta, indent=2) + "\n")
    write_atomic(run / "eval.json", json.dumps(result, indent=2) + "\n")
    checkpoint.unlink(missing_ok=True)
    print(f"{task} seed {seed}: final pair distance {trained['mean_final_pair_distance']:.3f}, "
          f"return {trained['mean_return']:.3f} (random {random['mean_return']:.3f}): "
          f"learned {verdict['learned']}, assembled {verdict['assembled']}, {wall:.0f} s",
          file=sys.stderr)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", choices=sorted(TASKS), required=True)
    p.add_argument("--seeds", type=int, nargs="+", default=[101, 102, 103, 104, 105])
    p.add_argument("--out", type=Path, help="default: results/sb3-ppo/TASK")
    p.add_argument("--binary", type=Path, default=REPO / "target/release/swarm-bench")
    p.add_argument("--budget-fraction", type=float, default=1.0,
                   help="a share of the budget, for trying the script (not for the table)")
    p.add_argument("--threads", type=int, default=2,
                   help="torch's and the worlds' threads; 1 lets two runs share 2 cores without "
                        "oversubscribing them (SB3's minibatches of 64 gain little from a second)")
    args = p.parse_args()
    out = args.out or REPO / "results" / "sb3-ppo" / args.task
    for seed in args.seeds:
        train_one(args.task, seed, out, args.binary, args.budget_fraction, args.threads)


if __name__ == "__main__":
    main()
