#!/bin/bash
# The floor of one training iteration: the work each part of an iteration must do (env steps,
# network passes over its samples) at the rate this machine reaches on that work alone (bench-env's
# 64 envs on both cores; a policy forward over one env's 10 agents on one core; dme's passes over
# one 64-sample tile per core, whose activations stay in cache, and, for comparison, over 4,096
# samples on both threads), with the network's FLOPs beside them. Prints a markdown table.
#   bash benches/iteration-floor.sh [ENV_STEPS]     # 16384 (quick scale, default) or 81920 (paper)
# Build first: cargo build --release --bin swarm-bench --bin profile_toy
set -euo pipefail
cd "$(dirname "$0")/.."
env_steps=${1:-16384}
bin=target/release/swarm-bench
toy=target/release/profile_toy
rate() { "$@" | sed -E 's/.*: ([0-9.]+) ms per iteration.*/\1/'; }
env_rate=$("$bin" bench-env | python3 -c 'import json,sys; print(json.load(sys.stdin)["vectorised"]["env_steps_per_s"])')
fwd10=$(RAYON_NUM_THREADS=1 rate "$toy" swarm mean fwd 20000 10 max)
# one tile (64 samples) on one thread, where its activations stay in the core's cache
one=()
for mode in fwd fwd_bwd jvp_vjp; do one+=("$(RAYON_NUM_THREADS=1 rate "$toy" swarm mean $mode 4000 64 max)"); done
big=()
for mode in fwd fwd_bwd jvp_vjp; do big+=("$(rate "$toy" swarm mean $mode 200 4096 max)"); done
python3 - "$env_steps" "$env_rate" "$fwd10" "${one[@]}" "${big[@]}" <<'PY'
import sys
env_steps, env_rate, fwd10, *rates = map(float, sys.argv[1:])
agents, recorded = 10, 8            # configs/assembly-quick.toml and -paper.toml
fvp_every, cg_iters, epochs = 5, 10, 5
samples = env_steps * recorded
fvp_samples = -(-samples // fvp_every)
# multiply-adds per sample of the policy (bench_shapes' swarm case: agents 9 x 5, objects 4 x 6,
# proprioception 4, phi / proprio / head 64, 4 outputs); a backward or a tangent pass is two
# products per layer where the forward is one
macs = 9 * 5 * 64 + 4 * 6 * 64 + 4 * 64 + 3 * 64 * 64 + 64 * 4
def floor(fwd, fwd_bwd, jvp_vjp, per):
    return [
        ("sampling (env steps, and a policy forward per env step)", env_steps / env_rate + env_steps * fwd10 / 1e3 / 2, env_steps * 2 * macs * agents),
        ("values and GAE (a forward over the samples)", samples * per(fwd), samples * 2 * macs),
        ("surrogate gradient (forward with tape, backward)", samples * per(fwd_bwd), samples * 6 * macs),
        (f"FVP and CG (a tape, {cg_iters + 1} x tangent + backward on every {fvp_every}th sample)",
         fvp_samples * (per(fwd) + (cg_iters + 1) * per(jvp_vjp)), fvp_samples * (2 + (cg_iters + 1) * 8) * macs),
        ("line search (one forward: the full step is almost always taken)", samples * per(fwd), samples * 2 * macs),
        (f"value fit ({epochs} epochs of forward + backward)", epochs * samples * per(fwd_bwd), epochs * samples * 6 * macs),
    ]
# seconds per sample on both cores: a 64-sample tile on one thread (each core doing its own), or
# 4,096 samples on both threads
tile = floor(*rates[:3], lambda ms: ms / 1e3 / 64 / 2)
batch = floor(*rates[3:], lambda ms: ms / 1e3 / 4096)
gf = lambda ms, n, k: n * k * macs / ms / 1e6
print(f"rates: {env_rate:,.0f} env steps/s (64 envs, 2 threads); policy forward over 10 agents {fwd10 * 1e3:.1f} us (1 thread)")
for label, (f, fb, jv), n in (("64 samples, 1 thread", rates[:3], 64), ("4,096 samples, 2 threads", rates[3:], 4096)):
    print(f"{label}: forward {f:.3f} ms ({gf(f, n, 2):.1f} GFLOP/s), forward + backward {fb:.3f} ms ({gf(fb, n, 6):.1f}), "
          f"tangent + backward {jv:.3f} ms ({gf(jv, n, 8):.1f})")
print(f"\n| part, {env_steps:,.0f} env steps, {samples:,.0f} samples | GFLOP | floor (s), tiles in cache on both cores | floor (s), 4,096-sample passes |\n|---|---|---|---|")
for (name, t, flop), (_, t2, _) in zip(tile, batch):
    print(f"| {name} | {flop / 1e9:.1f} | {t:.3f} | {t2:.3f} |")
print(f"| **one iteration** | {sum(p[2] for p in tile) / 1e9:.1f} | **{sum(p[1] for p in tile):.3f}** | **{sum(p[1] for p in batch):.3f}** |")
PY
