#!/bin/bash
# A `uam sweep` as a Slurm job array (docs/CLUSTER.md): each task runs one shard, the runs
# with index % N == K - 1, into OUT/shard_K, with no coordination between tasks. Then:
#
#   uam sweep merge sweep/shard_* --out sweep/all
#
# The small try, from the checkout (4 tasks of 10 runs):
#
#   RUNS=40 sbatch --array=1-4 --cpus-per-task=1 docs/slurm_sweep.sh
#
# Settings, from the environment (sbatch passes it) with these defaults:
#   UAM          the uam binary                       uam on PATH
#   RUNS         runs of the whole sweep              10000
#   JOBS         runs at once in a task               SLURM_CPUS_PER_TASK, else 0 (every core)
#   SCENARIO     --scenario                           study1
#   SENSORS      --sensors                            realistic
#   UNCERTAINTY  --uncertainty file                   examples/uncertainty/realistic.toml
#   OUT          the shards' folder                   sweep
#   SHARDS       N; the task id is then K itself      unset: K and N come from the array
#   COPY_TO      where a task copies its finished     unset: no copy (a shared file system)
#                shard: HOST:DIR by scp, or DIR
# Relative paths are from the folder sbatch was run in. Arguments after the script's name
# go to `uam sweep` (e.g. `--duration 5`); every task must see the same settings.
#
# K and N: K = (SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN) / SLURM_ARRAY_TASK_STEP + 1 and
# N = SLURM_ARRAY_TASK_COUNT, so any range works (1-20, 0-19, 1-39:2). A list (1,3,4) has no
# such numbering and is refused unless SHARDS=N is set, e.g. re-running the shards 3 and 7 of
# 20 that a merge named missing:  SHARDS=20 sbatch --array=3,7 docs/slurm_sweep.sh
#
# Slurm opens the log before the script runs, so it goes in the submission folder, which exists.
#SBATCH --job-name=uam-sweep
#SBATCH --cpus-per-task=8
#SBATCH --time=01:00:00
#SBATCH --output=%x-%A_%a.out
set -euo pipefail
shopt -s inherit_errexit # a failed check inside $(...) ends the script too

fail() {
    echo "slurm_sweep.sh: $*" >&2
    exit 2
}

# A non-negative integer or nothing else.
count() {
    [[ $2 =~ ^[0-9]+$ ]] || fail "$1=\`$2\`: expected a whole number"
    echo $((10#$2))
}

# Prints "K N" for this task.
shard() {
    if [ -n "${SHARDS:-}" ]; then
        local k n
        n=$(count SHARDS "$SHARDS")
        [ -n "${SLURM_ARRAY_TASK_ID:-}" ] || fail "SHARDS=$n: needs a job array (--array=1-$n)"
        k=$(count SLURM_ARRAY_TASK_ID "$SLURM_ARRAY_TASK_ID")
        ((k >= 1 && k <= n)) || fail "SHARDS=$n: array task $k is not a shard 1..$n"
        echo "$k $n"
        return
    fi
    if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
        echo "1 1" # not an array: the whole sweep in one task
        return
    fi
    local id min max step n
    id=$(count SLURM_ARRAY_TASK_ID "$SLURM_ARRAY_TASK_ID")
    min=$(count SLURM_ARRAY_TASK_MIN "${SLURM_ARRAY_TASK_MIN:-}")
    max=$(count SLURM_ARRAY_TASK_MAX "${SLURM_ARRAY_TASK_MAX:-}")
    step=$(count SLURM_ARRAY_TASK_STEP "${SLURM_ARRAY_TASK_STEP:-}")
    n=$(count SLURM_ARRAY_TASK_COUNT "${SLURM_ARRAY_TASK_COUNT:-}")
    # Slurm gives a list the step 1: then MIN + (N - 1) * STEP falls short of MAX.
    ((step >= 1 && n >= 1 && min + (n - 1) * step == max)) ||
        fail "--array is a list (ids $min..$max, $n tasks, step $step): use a range such as 1-$n, or SHARDS=N with ids 1..N"
    echo "$(((id - min) / step + 1)) $n"
}

KN=$(shard)
K=${KN% *}
N=${KN#* }
UAM=${UAM:-uam}
command -v "$UAM" >/dev/null || fail "\`$UAM\` not found: put uam on PATH or set UAM=/path/to/uam"
RUNS=$(count RUNS "${RUNS:-10000}")
JOBS=$(count JOBS "${JOBS:-${SLURM_CPUS_PER_TASK:-0}}")
UNCERTAINTY=${UNCERTAINTY:-examples/uncertainty/realistic.toml}
[ -f "$UNCERTAINTY" ] || fail "UNCERTAINTY=$UNCERTAINTY: no such file (from $PWD)"
OUT=${OUT:-sweep}
echo "task ${SLURM_ARRAY_TASK_ID:-none} of job ${SLURM_ARRAY_JOB_ID:-${SLURM_JOB_ID:-none}}: shard $K/$N of $RUNS runs on ${SLURMD_NODENAME:-$(hostname)}, into $OUT/shard_$K"
# --force: a task that Slurm runs again (a requeue, or a shard re-run) replaces its own shard.
"$UAM" sweep --scenario "${SCENARIO:-study1}" --sensors "${SENSORS:-realistic}" \
    --uncertainty "$UNCERTAINTY" --runs "$RUNS" --shard "$K/$N" --jobs "$JOBS" --quiet \
    --out "$OUT/shard_$K" --force "$@"
# Nodes without a shared file system: the shard goes where the merge will run.
case ${COPY_TO:-} in
    "") ;;
    *:*) scp -rqB "$OUT/shard_$K" "$COPY_TO/" ;;
    *) mkdir -p "$COPY_TO" && cp -r "$OUT/shard_$K" "$COPY_TO/" ;;
esac
[ -z "${COPY_TO:-}" ] || echo "copied $OUT/shard_$K to $COPY_TO/"
