#!/usr/bin/env bash
# A seed sweep as a Slurm array: one training per array task, no Ray. Each task resumes its
# own run folder from its checkpoints, so a requeued or resubmitted task goes on where it stopped.
#
#   sbatch --array=0-9 scripts/slurm/seed_sweep_array.sbatch /shared/ppo3 --damper-delay-s 0.003
#
# $1: the sweep's folder (seed k trains in $1/seed<k>, on a shared disk); the rest: ridegym train flags.
#SBATCH --job-name=ridegym-seed
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=08:00:00
#SBATCH --output=ridegym-seed-%A_%a.out
set -euo pipefail
out=$1
shift
export OMP_NUM_THREADS=1
export NUMBA_CACHE_DIR=${NUMBA_CACHE_DIR:-${TMPDIR:-/tmp}/ridegym-numba-${USER:-$(id -un)}}   # local to the node
seed=${SLURM_ARRAY_TASK_ID:?submit with --array}
ridegym train --seed "$seed" --out-dir "$out/seed$seed" --no-progress-bar "$@"
