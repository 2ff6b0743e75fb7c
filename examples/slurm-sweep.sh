#!/usr/bin/env bash
# A SLURM job array over one sweep: each array task runs one shard, then one job merges them.
#
#   sbatch --array=0-15 examples/slurm-sweep.sh examples/sweep.toml /scratch/$USER/sweep
#   # when all tasks are done (or with --dependency=afterok:<array job id>):
#   rsma-iov sweep merge --out /scratch/$USER/sweep/merged /scratch/$USER/sweep/shard-*
#
# Every task enumerates the same grid in the same order, so shard i of n is well defined
# everywhere; a task that is requeued or rerun skips the points it already wrote.
#SBATCH --job-name=rsma-sweep
#SBATCH --cpus-per-task=4
#SBATCH --time=02:00:00
#SBATCH --output=rsma-sweep-%A_%a.log
set -euo pipefail
SPEC=${1:?usage: slurm-sweep.sh SWEEP.toml OUTDIR}
OUT=${2:?usage: slurm-sweep.sh SWEEP.toml OUTDIR}
N=${SLURM_ARRAY_TASK_COUNT:?run as a job array (sbatch --array=0-(n-1))}
I=${SLURM_ARRAY_TASK_ID:?run as a job array}
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
rsma-iov sweep --config "$SPEC" --out "$OUT/shard-$I" --shard "$I/$N"
