"""The Python-driven env is the Rust world bit for bit: whole episodes played from a Python loop
through the public `step()` give `swarm-bench eval`'s returns and final pair distances to the last
printed digit, for every committed policy under `results/` and for runs trained here; and a
scripted roll-out gives `swarm-bench rollout`'s poses and rewards."""

from __future__ import annotations

import csv
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, cli, cli_json

import swarm_bench

EPISODES = 4


def committed_policies() -> list[Path]:
    """The run folders under results/ whose policy git tracks (not local runs beside them)."""
    out = subprocess.run(
        ["git", "ls-files", "--", "results/*policy.safetensors"],
        cwd=REPO, capture_output=True, text=True, check=True,
    )
    return sorted((REPO / line).parent for line in out.stdout.split())


COMMITTED = committed_policies()


def assert_same_as_cli(run: Path, episodes: int) -> None:
    """Python's evaluation of `run` equals the CLI's, field by field."""
    ours = swarm_bench.evaluate_policy(
        swarm_bench.Policy.from_run(run), str(run), episodes=episodes
    )
    theirs = cli_json("eval", "--run", run, "--episodes", str(episodes))
    assert ours.returns == theirs["returns"]
    assert ours.mean_return == theirs["mean_return"]
    assert ours.std_return == theirs["std_return"]
    assert ours.mean_final_pair_distance == theirs["mean_final_pair_distance"]


def test_the_committed_policies_are_found() -> None:
    assert len(COMMITTED) >= 4, COMMITTED


@pytest.mark.parametrize("run", COMMITTED, ids=lambda p: str(p.relative_to(REPO / "results")))
def test_committed_policy_evaluates_as_the_cli(run: Path) -> None:
    assert_same_as_cli(run, EPISODES)


@pytest.mark.parametrize(
    "name, overrides",
    [
        ("mlp", ["network.architecture=mlp"]),
        ("raw-object-rows", ["network.defect=raw-object-rows", "network.objects_pooling=softmax"]),
        ("obs-norm", ["network.obs_norm=true"]),
    ],
)
def test_tiny_run_evaluates_as_the_cli(tmp_path: Path, name: str, overrides: list[str]) -> None:
    run = tmp_path / name
    sets = [a for o in overrides for a in ("--set", o)]
    config = REPO / "tests" / "fixtures" / "tiny-assembly.toml"
    cli("train", "--config", config, *sets, "--out", run, "--quiet", "--eval-episodes", "0")
    policy = swarm_bench.Policy.from_run(run)
    expected = {"mlp": "flat", "raw-object-rows": "raw-object-rows", "obs-norm": "sets"}[name]
    assert policy.network_input == expected
    assert policy.obs_norm == (name == "obs-norm")
    assert_same_as_cli(run, 3)


def test_rollout_matches_the_cli_trace(tmp_path: Path, small: str) -> None:
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(small)
    seed = 7
    # the CLI seeds its one env by --seed; the Python env's world 0 is derive_seed(seed, 0)
    world_seed = swarm_bench.derive_seed(seed, 0)
    steps = 30
    trace = tmp_path / "trace.csv"
    cli(
        "rollout", "--scenario", scenario, "--policy", "constant", "--action", "0.6,-0.4",
        "--steps", str(steps), "--seed", str(world_seed), "--out", trace,
    )
    rows = list(csv.DictReader(trace.open()))
    env = swarm_bench.VecEnv(str(scenario), num_envs=1, seed=seed)
    obs, _ = env.reset()
    actions = np.tile(np.array([0.6, -0.4], dtype=np.float32), (1, env.max_agents, 1))
    for step in range(steps):
        agents = [r for r in rows if int(r["step"]) == step and r["body"] == "agent"]
        for r in agents:
            i = int(r["index"])
            # the proprioception is x, y, sin, cos of the pose the step starts from
            assert obs["proprio"][0, i, 0] == np.float32(r["x"])
            assert obs["proprio"][0, i, 1] == np.float32(r["y"])
            theta = np.float32(r["theta"])
            assert abs(obs["proprio"][0, i, 2] - np.sin(theta)) < 1e-6
            assert abs(obs["proprio"][0, i, 3] - np.cos(theta)) < 1e-6
        obs, rewards, _, _, _ = env.step(actions)
        assert rewards[0, 0] == np.float32(agents[0]["reward"])


def test_an_mlp_acts_on_the_flat_layout_as_on_the_sets() -> None:
    run = REPO / "results" / "push" / "mlp" / "seed-101"
    policy = swarm_bench.Policy.from_run(run)
    (sets, _) = swarm_bench.VecEnv(str(run), num_envs=2, seed=3).reset()
    (flat, _) = swarm_bench.VecEnv(str(run), num_envs=2, seed=3, layout="flat").reset()
    np.testing.assert_array_equal(policy.act(sets), policy.act(flat))
    sets_policy = swarm_bench.Policy.from_run(REPO / "results" / "push" / "mean-max" / "seed-103")
    with pytest.raises(ValueError, match='a flat observation, but this policy takes "sets"'):
        sets_policy.act(flat)
