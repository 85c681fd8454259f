#!/usr/bin/env bash
# Create .venv, install ridegym, and compile the numba kernels once (so the first run is not slow).
#
#   bash scripts/setup_env.sh         # the package alone, no torch: pip install -e .
#   bash scripts/setup_env.sh --dev   # torch==2.13.0 (the CPU wheel) first, then the train, render,
#                                     # dev and cluster extras: what the tests and training need
#
# torch is pinned and installed first because an open range would pull a CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
dev=0
case "${1:-}" in
    "") ;;
    --dev) dev=1 ;;
    *) echo "usage: bash scripts/setup_env.sh [--dev]" >&2; exit 2 ;;
esac
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
if [ "$dev" = 1 ]; then
    .venv/bin/python -m pip install --quiet "torch==2.13.0"
    .venv/bin/python -m pip install --quiet -e ".[train,render,dev,cluster]"
else
    .venv/bin/python -m pip install --quiet -e .
fi
OMP_NUM_THREADS=1 .venv/bin/python -m ridegym.warmup
