"""The Kilobot world stepped from Python (the swarm_bench package) against `swarm-bench bench-env`
and VMAS on the CPU, in one sitting, alternating, best of the rounds.

    python3 benches/peers/python_env_throughput.py --python .venv/bin/python \
        --vmas-python /tmp/peers/bin/python --rounds 3

Every side steps the reference scenario (configs/reference.toml: 10 kilobots, 4 squares, 10
physics steps per env step, episodes of 512 steps) with uniform random actions and an
observation of every agent after every step. Ours from Python: `VecEnv.step` in the sets and
flat layouts, `same_step` autoreset (an ended world resets inside the step that ended it, as
`bench-env`'s envs do), actions drawn before the clock starts. `bench-env`: the vectorised run at
the same world counts. VMAS: `benches/peers/vmas_throughput.py transport 10 1024 100`. An
agent-physics-step is one agent through one physics step: ours are 10 per agent and env step,
VMAS's 1. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "configs" / "reference.toml"
AGENTS, SUBSTEPS = 10, 10
STEPS = {64: 400, 1024: 100}


def measure_ours(layout: str, worlds: int, steps: int) -> float:
    """Env steps per second of the Python package's vector env (run in the package's venv)."""
    import numpy as np

    import swarm_bench

    env = swarm_bench.VecEnv(
        str(SCENARIO), num_envs=worlds, seed=3, layout=layout, autoreset_mode="same_step"
    )
    env.reset()
    rng = np.random.default_rng(100)
    pool = [
        rng.uniform(-1, 1, (worlds, env.max_agents, 2)).astype(np.float32) for _ in range(8)
    ]
    for k in range(5):
        env.step(pool[k % 8])
    start = time.perf_counter()
    for k in range(steps):
        env.step(pool[k % 8])
    return worlds * steps / (time.perf_counter() - start)


def run_ours(python: str, layout: str, worlds: int) -> float:
    out = subprocess.run(
        [python, __file__, "--measure", layout, str(worlds)],
        capture_output=True, text=True, check=True, cwd=REPO,
    )
    return float(out.stdout.strip())


def run_bench_env(binary: Path, worlds: int) -> float:
    out = subprocess.run(
        [str(binary), "bench-env", "--envs", str(worlds), "--steps", str(4 * STEPS[worlds])],
        capture_output=True, text=True, check=True, cwd=REPO,
    )
    return float(json.loads(out.stdout)["vectorised"]["env_steps_per_s"])


def run_vmas(python: str) -> float:
    """VMAS `transport` with 10 agents and 1,024 envs: agent steps per second."""
    out = subprocess.run(
        [python, str(REPO / "benches/peers/vmas_throughput.py"), "transport", "10", "1024", "100"],
        capture_output=True, text=True, check=True, cwd=REPO,
    )
    fields = dict(kv.split("=") for kv in out.stdout.split() if "=" in kv)
    return float(fields["agent_steps_per_s"])


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--python", default=sys.executable, help="a Python with swarm_bench installed")
    p.add_argument("--vmas-python", help="a Python with torch and vmas 1.5.2 (left out if absent)")
    p.add_argument("--binary", type=Path, default=REPO / "target/release/swarm-bench")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--measure", nargs=2, metavar=("LAYOUT", "WORLDS"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.measure:
        layout, worlds = args.measure[0], int(args.measure[1])
        print(measure_ours(layout, worlds, STEPS[worlds]))
        return
    best: dict[str, float] = {}

    def keep(key: str, value: float) -> None:
        best[key] = max(best.get(key, 0.0), value)
        print(f"  {key}: {value:,.0f}", file=sys.stderr)

    for r in range(args.rounds):
        print(f"round {r + 1} of {args.rounds}", file=sys.stderr)
        for worlds in STEPS:
            keep(f"bench-env {worlds}", run_bench_env(args.binary, worlds))
            for layout in ("sets", "flat"):
                keep(f"python {layout} {worlds}", run_ours(args.python, layout, worlds))
        if args.vmas_python:
            keep("vmas 1024", run_vmas(args.vmas_python))
    aps = AGENTS * SUBSTEPS
    print(f"{cpu_name()}, {args.rounds} rounds alternating, best of each\n")
    print("| world count | `bench-env` (env steps/s) | Python, sets | Python, flat | sets / `bench-env` | flat / `bench-env` |")
    print("|---|---|---|---|---|---|")
    for worlds in STEPS:
        b, s, f = best[f"bench-env {worlds}"], best[f"python sets {worlds}"], best[f"python flat {worlds}"]
        print(f"| {worlds:,} | {b:,.0f} | {s:,.0f} | {f:,.0f} | {s / b:.2f}x | {f / b:.2f}x |")
    if "vmas 1024" in best:
        v = best["vmas 1024"]
        s = best["python sets 1024"] * aps
        print(f"\nVMAS transport, 10 agents, 1,024 envs: {v / 1e6:.2f} M agent-physics-steps/s; "
              f"ours from Python (sets, 1,024 worlds): {s / 1e6:.2f} M, {s / v:.2f}x VMAS")


if __name__ == "__main__":
    main()
