#!/usr/bin/env bash
# Create .venv, install ridegym from the committed lock, and compile the numba kernels once (so
# the first run is not slow).
#
#   bash scripts/setup_env.sh         # the main job: the package alone, no torch (requirements/main.lock)
#   bash scripts/setup_env.sh --dev   # tests and training: torch 2.13.0 (the CPU wheel) and the train,
#                                     # render, dev and cluster extras (requirements/dev.lock)
#
# Every package comes at the exact version and hash in the lock (pip --require-hashes, no
# dependency resolution), so a fresh machine gets what CI got; `bash scripts/lock.sh` regenerates
# the locks from pyproject.toml's ranges and `bash scripts/try_latest.sh` tries the newest releases.
set -euo pipefail
cd "$(dirname "$0")/.."
lock=requirements/main.lock
case "${1:-}" in
    "") ;;
    --dev) lock=requirements/dev.lock ;;
    *) echo "usage: bash scripts/setup_env.sh [--dev]" >&2; exit 2 ;;
esac
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install --quiet --no-compile --require-hashes --no-deps -r "$lock"  # bytecode as imported
# the project itself, editable, with the locked setuptools (no build environment to resolve)
.venv/bin/python -m pip install --quiet --no-deps --no-build-isolation -e .
.venv/bin/python -m pip check
OMP_NUM_THREADS=1 .venv/bin/python -m ridegym.warmup
