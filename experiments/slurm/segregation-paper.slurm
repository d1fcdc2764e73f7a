#!/bin/bash
# SLURM job array for experiment segregation-paper: 50 runs in 50 shards.
#   sbatch segregation-paper.slurm            submit (again after a time limit: finished runs are skipped)
#   swarm-bench experiment status experiments/segregation-paper.toml
#   swarm-bench experiment report experiments/segregation-paper.toml
#SBATCH --job-name=segregation-paper
#SBATCH --array=0-49
#SBATCH --cpus-per-task=2
#SBATCH --time=08:00:00
#SBATCH --output=slurm-segregation-paper-%a.out
set -euo pipefail
: "${SLURM_ARRAY_TASK_ID:?run this script with sbatch, or set SLURM_ARRAY_TASK_ID to 0..49}"
cd "${SLURM_SUBMIT_DIR:-.}"
[ -x "${SWARM_BENCH:-target/release/swarm-bench}" ] || { echo "build it first: cargo build --release --bin swarm-bench (in $PWD)" >&2; exit 1; }
export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-2}"
exec "${SWARM_BENCH:-target/release/swarm-bench}" experiment run 'experiments/segregation-paper.toml' --shard "$SLURM_ARRAY_TASK_ID/50"
