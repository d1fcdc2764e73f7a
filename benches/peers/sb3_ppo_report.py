"""The table of SB3's PPO beside our TRPO on the same experiments (same budget, seeds and
evaluation): reads results/sb3-ppo/TASK/seed-*/eval.json and the committed TRPO runs'
eval.json, writes results/sb3-ppo/summary.md and prints it; where matplotlib is installed (the
peers' venv of python-peers.sh has it), also draws the training returns of every run against
the world steps into docs/sb3-ppo-curves.svg.

    python3 benches/peers/sb3_ppo_report.py                 # the table
    /tmp/peers/bin/python benches/peers/sb3_ppo_report.py   # the table and the figure
"""

from __future__ import annotations

import csv
import json
import math
import os
import statistics
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SEEDS = [101, 102, 103, 104, 105]
# the committed TRPO runs of the same experiments and budget
TRPO = {
    "assembly": {"TRPO, mean/max DME": "results/assembly/mean-max", "TRPO, MLP": "results/assembly/mlp"},
    "push": {"TRPO, mean/max DME": "results/push/mean-max", "TRPO, MLP": "results/push/mlp"},
}


def sides(task: str) -> dict[str, tuple[Path, str]]:
    """Each learner's run folder and the log column that counts world steps."""
    out = {"SB3 PPO, MlpPolicy (flat)": (REPO / "results" / "sb3-ppo" / task, "world_steps")}
    out.update({k: (REPO / v, "env_steps") for k, v in TRPO[task].items()})
    return out


def random_policy(task: str) -> dict | None:
    """The random policy's evaluation, as the TRPO runs recorded it."""
    return next((e["random"] for e in runs(REPO / TRPO[task]["TRPO, mean/max DME"]).values()), None)


def runs(folder: Path) -> dict[int, dict]:
    out = {}
    for seed in SEEDS:
        path = folder / f"seed-{seed}" / "eval.json"
        if path.exists():
            out[seed] = json.loads(path.read_text())
    return out


def spread(values: list[float]) -> str:
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.3f}"
    return f"{statistics.mean(values):.3f} ± {statistics.stdev(values):.3f}"


def table(task: str) -> list[str]:
    lines = [
        f"### {task}",
        "",
        "| learner | runs | learned | assembled | final pair distance | eval return | per seed (final pair distance or return) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, (folder, _) in sides(task).items():
        r = runs(folder)
        done = list(r.values())
        learned = sum(1 for e in done if e.get("learned"))
        assembled = sum(1 for e in done if e.get("assembled"))
        dist = [e["trained"]["mean_final_pair_distance"] for e in done if e["trained"].get("mean_final_pair_distance") is not None]
        ret = [e["trained"]["mean_return"] for e in done]
        key = "mean_final_pair_distance" if task == "assembly" else "mean_return"
        per = ", ".join(f"{s}: {r[s]['trained'][key]:.3f}" for s in SEEDS if s in r)
        a = f"{assembled} of {len(done)}" if task == "assembly" else "-"
        lines.append(f"| {name} | {len(done)} of {len(SEEDS)} | {learned} of {len(done)} | {a} | {spread(dist)} | {spread(ret)} | {per} |")
    random = random_policy(task)
    if random:
        lines += ["", f"The random policy on the same 20 episodes: final pair distance {random['mean_final_pair_distance']:.3f}, return {random['mean_return']:.3f}."]
    return lines + [""]


def curves(task: str) -> dict[str, list[tuple[list[float], list[float]]]]:
    """Each learner's (world steps, training return) per seed, from the runs' log.csv: PPO's
    return is the mean of SB3's last 100 finished agent episodes, TRPO's the mean of the
    iteration's finished episodes of its recorded agents, both under the stochastic policy."""
    out: dict[str, list[tuple[list[float], list[float]]]] = {}
    for name, (folder, x_column) in sides(task).items():
        out[name] = []
        for seed in runs(folder):
            run = folder / f"seed-{seed}"
            xs, ys = [], []
            for row in csv.DictReader((run / "log.csv").open()):
                y = float(row["return_mean"] or "nan")
                if math.isfinite(y):
                    xs.append(float(row[x_column]))
                    ys.append(y)
            out[name].append((xs, ys))
    return out


def figure(path: Path) -> bool:
    """Draws docs/sb3-ppo-curves.svg; False where matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("svg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    plt.rcParams["svg.hashsalt"] = "sb3-ppo"  # stable ids: the file changes only with the data
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    colours = ["#d62728", "#1f77b4", "#7f7f7f"]
    for ax, task in zip(axes, ["assembly", "push"]):
        for (name, runs_of), colour in zip(curves(task).items(), colours):
            n = len(runs_of)
            for i, (xs, ys) in enumerate(runs_of):
                label = f"{name} ({n} seed{'s' if n > 1 else ''})" if i == 0 else None
                ax.plot([x / 1e3 for x in xs], ys, color=colour, alpha=0.7, lw=1.2, label=label)
        random = random_policy(task)
        if random:
            ax.axhline(random["mean_return"], color="black", ls="--", lw=1,
                       label="random policy (eval episodes)")
        ax.set_title(task)
        ax.set_xlabel("world steps (thousands)")
        ax.set_ylabel("training return per agent episode")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("SB3's PPO and our TRPO: training returns, one line per seed")
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, format="svg", metadata={"Date": None})
    os.replace(tmp, path)
    return True


def main() -> None:
    text = "\n".join(["# SB3's PPO beside our TRPO", "", "Same budget (819,200 world steps), seeds 101-105 and evaluation (20 episodes, seed 1000, the deterministic action); learned / assembled by `swarm_bench.judge`, the project's criterion.", ""] + table("assembly") + table("push"))
    out = REPO / "results" / "sb3-ppo" / "summary.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name("summary.md.tmp")
    tmp.write_text(text)
    os.replace(tmp, out)
    print(text)
    svg = REPO / "docs" / "sb3-ppo-curves.svg"
    if figure(svg):
        print(f"wrote {svg.relative_to(REPO)}")
    else:
        print("matplotlib is not installed here: the table only (the peers' venv draws the figure)")


if __name__ == "__main__":
    main()
