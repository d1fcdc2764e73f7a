#!/bin/bash
# The Python package's suites with the peers' learners installed (Stable-Baselines3 and TorchRL,
# which pull torch, a few GB from the package index): builds its own virtual environment, installs
# the package and the frameworks, runs every suite of python/tests (test_sb3.py and test_torchrl.py
# run here; the README's test command skips them), and writes the log and the environment's
# `pip freeze` to results/python-peers/. (matplotlib draws sb3_ppo_report.py's figure.)
#   bash benches/peers/python-peers.sh [VENV]      # VENV defaults to target/peers-venv
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=${1:-target/peers-venv}
out=results/python-peers
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check torch stable-baselines3 torchrl \
    "gymnasium>=1.0,<2" "pettingzoo>=1.24" numpy pytest mypy matplotlib
"$venv/bin/pip" install --quiet --disable-pip-version-check --force-reinstall --no-deps ./python
cargo build --release --quiet --bin swarm-bench
mkdir -p "$out"
log=$(mktemp)
set +e
SWARM_BENCH_BIN=target/release/swarm-bench "$venv/bin/python" -m pytest -v -p no:cacheprovider \
    python/tests 2>&1 | tee "$log"
status=${PIPESTATUS[0]}
set -e
{ echo "# $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //'), $(git rev-parse --short HEAD)"; cat "$log"; } > "$out/pytest.txt.tmp"
mv "$out/pytest.txt.tmp" "$out/pytest.txt"
"$venv/bin/pip" freeze > "$out/pip-freeze.txt.tmp" && mv "$out/pip-freeze.txt.tmp" "$out/pip-freeze.txt"
rm -f "$log"
exit "$status"
