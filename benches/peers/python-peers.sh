#!/bin/bash
# The Python package's suites with the peers' learners installed, in a virtual environment of
# their own (torch from the package index is a few GB): installs the package and one set of
# frameworks, runs every suite of python/tests (those of frameworks not installed skip, as the
# README's test command skips them all), and writes the log and the environment's `pip freeze`.
#   bash benches/peers/python-peers.sh [VENV] [SET]
# SET `peers` (the default; VENV defaults to target/peers-venv): torch, Stable-Baselines3,
# TorchRL and matplotlib (sb3_ppo_report.py's figure), into results/python-peers/.
# SET `benchmarl` (VENV defaults to target/benchmarl-venv): BenchMARL, which pins an older
# TorchRL (<0.12), so it gets its own venv; into results/python-benchmarl/.
set -euo pipefail
cd "$(dirname "$0")/../.."
set_name=${2:-peers}
case "$set_name" in
    peers) packages=(torch stable-baselines3 torchrl matplotlib) out=results/python-peers ;;
    benchmarl) packages=(benchmarl) out=results/python-benchmarl ;;
    *) echo "unknown set \`$set_name\` (peers or benchmarl)" >&2; exit 2 ;;
esac
venv=${1:-target/$set_name-venv}
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check "${packages[@]}" \
    "gymnasium>=1.0,<2" "pettingzoo>=1.24" numpy pytest mypy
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
