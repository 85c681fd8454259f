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
# the main lock first (a subset of the dev lock, at the same versions and hashes), so with --dev the
# numba kernels compile while the rest (torch, the training and cluster extras) is installed
install() {  # install LOCK: every package at its locked version and hash, then the project, editable
    if [ "$installer" = uv ]; then
        "${uv[@]}" --require-hashes --compile-bytecode -r "$1"
        "${uv[@]}" --no-build-isolation -e .  # with the locked setuptools (no build environment to resolve)
    else
        .venv/bin/python -m pip install --quiet --require-hashes --no-deps -r "$1"
        .venv/bin/python -m pip install --quiet --no-deps --no-build-isolation -e .
    fi
}
installer=pip
if [ "${RIDEGYM_INSTALLER:-uv}" = uv ] \
        && .venv/bin/python -m pip install --quiet --require-hashes --no-deps -r requirements/tools.lock; then
    installer=uv
    links=()
    [ -d "$wheels" ] && links=(--find-links "$wheels")
    uv=(.venv/bin/uv pip install --quiet --python .venv/bin/python --no-deps "${links[@]}")
fi
install requirements/main.lock
.venv/bin/python -m compileall -q -j 0 ridegym agents lookup_tables  # the project's own bytecode
OMP_NUM_THREADS=1 .venv/bin/python -m ridegym.warmup &
warmup=$!
if [ "$lock" != requirements/main.lock ]; then
    install "$lock" || { kill "$warmup" 2>/dev/null; exit 1; }
fi
.venv/bin/python -m pip check || { kill "$warmup" 2>/dev/null; exit 1; }
if [ "$lock" != requirements/main.lock ]; then
    # the tests' bytecode too, while the kernels compile: pytest rewrites the assertions of every
    # test module (and of its plugins' packages) on import, and where PYTHONDONTWRITEBYTECODE is
    # set it would do so again in every worker of every run; collecting once here writes the
    # rewritten modules to __pycache__, which pytest reads whatever that variable says
    env -u PYTHONDONTWRITEBYTECODE OMP_NUM_THREADS=1 .venv/bin/python -m pytest --collect-only -q -n 0 \
        -m "slow or heavy or not slow" -p no:cacheprovider >/dev/null \
        || { kill "$warmup" 2>/dev/null; echo "set-up: the tests do not collect" >&2; exit 1; }
fi
wait "$warmup"
