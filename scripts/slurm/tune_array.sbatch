#!/usr/bin/env bash
# Tuning as a Slurm array: every array task is one Optuna worker of the same study, on one
# storage. Use an RDB URL (postgresql://...) across nodes; a journal file works only on a disk
# whose locks hold across nodes (docs/CLUSTER.md, "Optuna's journal over NFS").
#
#   sbatch --array=0-15 scripts/slurm/tune_array.sbatch --study-name ppo3ms \
#       --storage postgresql://user@dbhost/optuna --out-dir /shared/tune/ppo3ms --n-trials 200 \
#       --damper-delay-s 0.003 --observation-history 3 --wheelbase-preview
#SBATCH --job-name=ridegym-tune
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=12:00:00
#SBATCH --output=ridegym-tune-%A_%a.out
set -euo pipefail
export OMP_NUM_THREADS=1
export NUMBA_CACHE_DIR=${NUMBA_CACHE_DIR:-${TMPDIR:-/tmp}/ridegym-numba-${USER:-$(id -un)}}
# a worker of another node that died leaves a running trial: fail it after 2 h (journal storage)
ridegym tune --stale-after-s 7200 "$@"   # the same --seed in every task: trial k trains with seed + k
