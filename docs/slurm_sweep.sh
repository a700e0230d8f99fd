#!/bin/bash
# A large `uam sweep` as a Slurm job array: task K of N runs the K-th slice (runs with
# index % N == K - 1) into its own directory; no coordination between tasks. Afterwards join
# the slices:  uam sweep merge sweep/shard_* --out sweep/all
#
#   sbatch --array=1-20 docs/slurm_sweep.sh
#
#SBATCH --job-name=uam-sweep
#SBATCH --cpus-per-task=8
#SBATCH --time=01:00:00
#SBATCH --output=sweep/logs/%A_%a.out
set -euo pipefail
N=${SLURM_ARRAY_TASK_COUNT:?run me with sbatch --array=1-N}
K=${SLURM_ARRAY_TASK_ID:?}
mkdir -p sweep/logs
# Every task must see the same --runs, uncertainty file and scenario flags.
uam sweep --scenario study1 --sensors realistic \
    --uncertainty examples/uncertainty/realistic.toml --runs 10000 \
    --shard "$K/$N" --jobs "${SLURM_CPUS_PER_TASK}" --quiet \
    --out "sweep/shard_$K"
