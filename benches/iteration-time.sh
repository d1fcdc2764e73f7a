#!/bin/bash
# Time of one training iteration, split into its parts: trains 10 iterations of a config and
# prints the mean of iterations 3-10 of the log's t_* columns and of the wall time. Run it for
# two builds alternately (side by side) to compare them:
#   bash benches/iteration-time.sh target/release/swarm-bench now [--set record_agents=4 ...]
# CONFIG (default configs/assembly-quick-original.toml) chooses the config.
set -euo pipefail
bin=$1 label=$2
shift 2
config=${CONFIG:-configs/assembly-quick-original.toml}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
"$bin" train --config "$config" --set iterations=10 "$@" --out "$out/run" --quiet > /dev/null 2>&1
python3 - "$out/run/log.csv" "$label" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
late = rows[2:]
mean = lambda k: sum(float(r[k]) for r in late) / len(late)
wall = (float(rows[-1]["wall_time"]) - float(rows[1]["wall_time"])) / len(late)
print(f"{sys.argv[2]:<14} sampling {mean('t_sampling'):.3f} gradient {mean('t_gradient'):.3f} fvp+cg {mean('t_fvp_cg'):.3f} "
      f"line search {mean('t_line_search'):.3f} value fit {mean('t_value_fit'):.3f} | iteration {wall:.3f} s")
PY
