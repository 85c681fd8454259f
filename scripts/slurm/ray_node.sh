#!/usr/bin/env bash
# One node of a ridegym Ray cluster, in the foreground (`ray start --block`): the node's Ray
# processes end with this script (a signal from srun / scancel / kill PID, or the job's end), so
# nothing is left running and no `ray stop` (which stops every Ray of the user on the machine)
# is needed. Used by ray_cluster.sbatch; runs as well by hand.
#
#   ray_node.sh head PORT [CPUS]            the head, listening on PORT (choose one of your own)
#   ray_node.sh worker HOST:PORT [CPUS]     a worker node joining that head
#   ray_node.sh wait HOST:PORT NODES [S]    block until NODES nodes are alive (at most S s, default 300)
#
# CPUS: default $SLURM_CPUS_ON_NODE, else Ray counts the cores. Environment:
#   RIDEGYM_RAY_TMP   this node's Ray temp root (default ${TMPDIR:-/tmp}/ray-$USER-${SLURM_JOB_ID:-$$}):
#                     per node and per job, on a local disk, short (Ray's sockets live in it)
#   NUMBA_CACHE_DIR   the compiled kernels (default ${TMPDIR:-/tmp}/ridegym-numba-$USER, local, kept across jobs)
#   RIDEGYM_RAY_IP    the address other nodes reach this one at (multi-homed nodes)
set -euo pipefail

usage() { echo "usage: ray_node.sh head PORT [CPUS] | worker HOST:PORT [CPUS] | wait HOST:PORT NODES [S]" >&2; exit 2; }
[[ $# -ge 2 ]] || usage
role=$1
where=$2

if [[ $role == wait ]]; then
    [[ $# -ge 3 ]] || usage
    # timeout: a Ray call can block when the head goes away under it
    exec timeout "${4:-300}" python - "$where" "$3" "${4:-300}" <<'PY'
import sys, time
import ray
address, nodes, limit = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
deadline = time.monotonic() + limit
while True:
    try:
        ray.init(address=address, logging_level="ERROR", log_to_driver=False)
        break
    except Exception as exc:  # the head is not up yet
        if time.monotonic() > deadline:
            sys.exit(f"ray_node.sh wait: no Ray head at {address} after {limit:g} s: {exc}")
        time.sleep(2)
while (alive := sum(n["Alive"] for n in ray.nodes())) < nodes:
    if time.monotonic() > deadline:
        sys.exit(f"ray_node.sh wait: {alive} of {nodes} nodes alive at {address} after {limit:g} s")
    time.sleep(1)
print(f"ray_node.sh: {alive} nodes, {ray.cluster_resources().get('CPU', 0):g} CPUs at {address}")
PY
fi

cpus=${3:-${SLURM_CPUS_ON_NODE:-}}
tmp=${RIDEGYM_RAY_TMP:-${TMPDIR:-/tmp}/ray-${USER:-$(id -un)}-${SLURM_JOB_ID:-$$}}
mkdir -p "$tmp"
export OMP_NUM_THREADS=1                      # one thread per job: ridegym counts one core per task
export NUMBA_CACHE_DIR=${NUMBA_CACHE_DIR:-${TMPDIR:-/tmp}/ridegym-numba-${USER:-$(id -un)}}
args=(--block --temp-dir "$tmp" --disable-usage-stats)
[[ -n $cpus ]] && args+=(--num-cpus "$cpus")
[[ -n ${RIDEGYM_RAY_IP:-} ]] && args+=(--node-ip-address "$RIDEGYM_RAY_IP")
case $role in
    head) exec ray start --head --port "$where" --include-dashboard=false "${args[@]}" ;;
    worker) exec ray start --address "$where" "${args[@]}" ;;
    *) usage ;;
esac
