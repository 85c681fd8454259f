#!/usr/bin/env bash
# A Ray cluster for one Slurm job: the head on the job's first node, a worker on every other
# node, then the driver command (given after the script) on the head's node, with
# `--backend ray --address HEAD:PORT` appended. The cluster is the job's own: its port, its temp
# folders, and it ends with the job (no `ray stop`).
#
#   sbatch scripts/slurm/ray_cluster.sbatch ridegym benchmark --out-dir /shared/bench
#   sbatch --nodes=8 scripts/slurm/ray_cluster.sbatch ridegym lookup --out-dir /shared/lookup
#   sbatch scripts/slurm/ray_cluster.sbatch ridegym train --seeds 0-31 --out-dir /shared/ppo3 --damper-delay-s 0.003
#
# Submit from the checkout (or set RIDEGYM_SLURM_DIR to this folder): Slurm runs a copy of this
# file, so ray_node.sh is found through the submit folder. The environment with ridegym[cluster]
# must be active (or on PATH) on every node.
#SBATCH --job-name=ridegym-ray
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=1
#SBATCH --cpus-per-task=16
#SBATCH --time=02:00:00
#SBATCH --output=ridegym-ray-%j.out
set -euo pipefail
[[ $# -ge 1 ]] || { echo "usage: sbatch ray_cluster.sbatch COMMAND [ARGS...]" >&2; exit 2; }

node_sh=${RIDEGYM_SLURM_DIR:-${SLURM_SUBMIT_DIR:-$PWD}/scripts/slurm}/ray_node.sh
mapfile -t nodes < <(scontrol show hostnames "$SLURM_JOB_NODELIST")
head=${nodes[0]}
port=${RIDEGYM_RAY_PORT:-$((20000 + SLURM_JOB_ID % 20000))}   # this job's own port, not the shared 6379
address=$head:$port
cpus=${SLURM_CPUS_PER_TASK:-}

pids=()
cleanup() { kill "${pids[@]}" 2>/dev/null || true; wait || true; }
trap cleanup EXIT

srun --nodes=1 --ntasks=1 -w "$head" "$node_sh" head "$port" $cpus &
pids+=($!)
"$node_sh" wait "$address" 1                  # the head first: a worker that finds no head gives up
for node in "${nodes[@]:1}"; do
    srun --nodes=1 --ntasks=1 -w "$node" "$node_sh" worker "$address" $cpus &
    pids+=($!)
done
"$node_sh" wait "$address" "${#nodes[@]}"

export RAY_ADDRESS=$address
"$@" --backend ray --address "$address"
