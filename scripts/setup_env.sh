#!/usr/bin/env bash
# Create .venv, install ridegym from the committed lock, and compile the numba kernels once (so
# the first run is not slow).
#
#   bash scripts/setup_env.sh         # the main job: the package alone, no torch (requirements/main.lock)
#   bash scripts/setup_env.sh --dev   # tests and training: torch 2.13.0 (the CPU wheel) and the train,
#                                     # render, dev and cluster extras (requirements/dev.lock)
#
# Every package comes at the exact version and hash in the lock (--require-hashes, no dependency
# resolution), so a fresh machine gets what CI got; `bash scripts/lock.sh` regenerates the locks
# from pyproject.toml's ranges and `bash scripts/try_latest.sh` tries the newest releases.
# The installer is uv (itself pinned and hashed in requirements/tools.lock): it fetches and
# byte-compiles in parallel (the dev lock into a fresh venv with an empty cache: 76 s
# here, against about 4 min for pip without compiling); without it (RIDEGYM_INSTALLER=pip, or
# uv not installable) pip installs the same lock. Byte-compiling at install time matters where
# PYTHONDONTWRITEBYTECODE is set: every process would otherwise compile each module it imports.
set -euo pipefail
cd "$(dirname "$0")/.."
lock=requirements/main.lock
case "${1:-}" in
    "") ;;
    --dev) lock=requirements/dev.lock ;;
    *) echo "usage: bash scripts/setup_env.sh [--dev]" >&2; exit 2 ;;
esac
wheels="${RIDEGYM_WHEELS:-/opt/wheels}"  # torch's CPU wheel lies here on the project's machines
[ -x .venv/bin/python ] || python3 -m venv .venv
if [ "${RIDEGYM_INSTALLER:-uv}" = uv ] \
        && .venv/bin/python -m pip install --quiet --require-hashes --no-deps -r requirements/tools.lock; then
    links=()
    [ -d "$wheels" ] && links=(--find-links "$wheels")
    uv=(.venv/bin/uv pip install --quiet --python .venv/bin/python --no-deps "${links[@]}")
    "${uv[@]}" --require-hashes --compile-bytecode -r "$lock"
    # the project itself, editable, with the locked setuptools (no build environment to resolve)
    "${uv[@]}" --no-build-isolation -e .
else
    .venv/bin/python -m pip install --quiet --require-hashes --no-deps -r "$lock"
    .venv/bin/python -m pip install --quiet --no-deps --no-build-isolation -e .
fi
.venv/bin/python -m pip check
.venv/bin/python -m compileall -q -j 0 ridegym agents lookup_tables  # the project's own bytecode
OMP_NUM_THREADS=1 .venv/bin/python -m ridegym.warmup
