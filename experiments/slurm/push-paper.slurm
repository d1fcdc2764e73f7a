#!/bin/bash
# SLURM job array for experiment push-paper: 75 runs in 75 shards.
#   sbatch push-paper.slurm            submit (again after a time limit: finished runs are skipped)
#   swarm-bench experiment status experiments/push-paper.toml
#   swarm-bench experiment report experiments/push-paper.toml
#SBATCH --job-name=push-paper
#SBATCH --array=0-74
#SBATCH --cpus-per-task=2
#SBATCH --time=08:00:00
#SBATCH --output=slurm-push-paper-%a.out
set -euo pipefail
: "${SLURM_ARRAY_TASK_ID:?run this script with sbatch, or set SLURM_ARRAY_TASK_ID to 0..74}"
cd "${SLURM_SUBMIT_DIR:-.}"
[ -x "${SWARM_BENCH:-target/release/swarm-bench}" ] || { echo "build it first: cargo build --release --bin swarm-bench (in $PWD)" >&2; exit 1; }
export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-2}"
exec "${SWARM_BENCH:-target/release/swarm-bench}" experiment run 'experiments/push-paper.toml' --shard "$SLURM_ARRAY_TASK_ID/75"
