"""The table of SB3's PPO beside our TRPO on the same experiments (same budget, seeds and
evaluation): reads results/sb3-ppo/TASK/seed-*/eval.json and the committed TRPO runs'
eval.json, writes results/sb3-ppo/summary.md and prints it.

    python3 benches/peers/sb3_ppo_report.py
"""

from __future__ import annotations

import json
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


def wall(folder: Path, seed: int) -> float | None:
    meta = folder / f"seed-{seed}" / "metadata.json"
    if not meta.exists():
        return None
    m = json.loads(meta.read_text())
    if "wall_time_s" in m:
        return float(m["wall_time_s"])
    return None


def table(task: str) -> list[str]:
    sides = {"SB3 PPO, MlpPolicy (flat)": REPO / "results" / "sb3-ppo" / task}
    sides.update({k: REPO / v for k, v in TRPO[task].items()})
    lines = [
        f"### {task}",
        "",
        "| learner | runs | learned | assembled | final pair distance | eval return | per seed (final pair distance or return) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, folder in sides.items():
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
    random = next((e["random"] for e in runs(REPO / TRPO[task]["TRPO, mean/max DME"]).values()), None)
    if random:
        lines += ["", f"The random policy on the same 20 episodes: final pair distance {random['mean_final_pair_distance']:.3f}, return {random['mean_return']:.3f}."]
    return lines + [""]


def main() -> None:
    text = "\n".join(["# SB3's PPO beside our TRPO", "", "Same budget (819,200 world steps), seeds 101-105 and evaluation (20 episodes, seed 1000, the deterministic action); learned / assembled by `swarm_bench.judge`, the project's criterion.", ""] + table("assembly") + table("push"))
    out = REPO / "results" / "sb3-ppo" / "summary.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name("summary.md.tmp")
    tmp.write_text(text)
    os.replace(tmp, out)
    print(text)


if __name__ == "__main__":
    main()
