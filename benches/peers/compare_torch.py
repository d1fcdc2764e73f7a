"""Side-by-side timing of dme (criterion, `benches/dme_network.rs`) and PyTorch
(`benches/peers/torch_set_networks.py`) on the same machine, in one sitting; prints the
performance table of docs/performance.md.

    python3 benches/peers/compare_torch.py PYTHON_WITH_TORCH [ROUNDS] [FILTER]

It alternates ROUNDS runs (default 3) of the PyTorch script and of `cargo bench --bench
dme_network`, and keeps each case's fastest median on both sides (the machine is shared, so a
single run can be slowed by other load; both sides get the same treatment). With FILTER, only
the cases whose names contain it (`pointcloud` for the classifier's training step).
"""
import json
import os
import subprocess
import sys

py = sys.argv[1] if len(sys.argv) > 1 else "python3"
rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 3
only = sys.argv[3] if len(sys.argv) > 3 else ""
here = os.path.dirname(os.path.abspath(__file__))
root = os.path.dirname(os.path.dirname(here))
torch_script = os.path.join(here, "torch_set_networks.py")

torch, ours = {}, {}
for _ in range(rounds):
    out = subprocess.run([py, torch_script], capture_output=True, text=True, check=True).stdout
    for line in out.splitlines():
        name, ms = line.split()
        if only not in name:
            continue
        torch[name] = min(torch.get(name, float("inf")), float(ms))
    subprocess.run(["cargo", "bench", "--bench", "dme_network", "--", only], cwd=root, check=True, capture_output=True)
    for name in torch:
        est = os.path.join(root, "target", "criterion", name, "new", "estimates.json")
        with open(est) as f:
            ms = json.load(f)["median"]["point_estimate"] / 1e6  # ns -> ms
        ours[name] = min(ours.get(name, float("inf")), ms)

print("| case | dme (ms) | PyTorch (ms) | PyTorch / dme |")
print("|---|---|---|---|")
for name in torch:
    print(f"| {name} | {ours[name]:.4f} | {torch[name]:.4f} | {torch[name] / ours[name]:.2f}x |")
