#!/usr/bin/env bash
# Regenerate the committed locks from pyproject.toml's ranges (and requirements/pins.in):
#
#   bash scripts/lock.sh
#
#   requirements/dev.lock   every extra (train, render, dev, cluster): what the tests and CI install
#   requirements/main.lock  the package alone (no torch): what the main job installs; resolved
#                           inside dev.lock, so both venvs hold the same version of every package
#   requirements/tools.lock the installer (uv) that scripts/setup_env.sh installs the locks with
#
# Both carry exact versions and sha256 hashes; scripts/setup_env.sh installs them with
# --require-hashes. The resolver (uv's pip-compatible compile, much faster than pip-tools here)
# runs from a throwaway venv at a pinned version, so the lock does not depend on what this machine
# has installed. torch's CPU wheel comes from the machine's wheel folder (/opt/wheels, or
# RIDEGYM_WHEELS); its hash is that file's. Commit the two files after a run.
set -euo pipefail
cd "$(dirname "$0")/.."
UV_VERSION=0.13.15  # the installer too: requirements/tools.lock
wheels="${RIDEGYM_WHEELS:-/opt/wheels}"
tools="$(mktemp -d)"
trap 'rm -rf "$tools"' EXIT
python3 -m venv "$tools/venv"
"$tools/venv/bin/python" -m pip install --quiet "uv==$UV_VERSION"
compile=("$tools/venv/bin/uv" pip compile --quiet --generate-hashes --python-version 3.11 --find-links "$wheels"
         --custom-compile-command "bash scripts/lock.sh")
"${compile[@]}" --extra train --extra render --extra dev --extra cluster \
    -o requirements/dev.lock pyproject.toml requirements/pins.in
# the main job's lock: the package's own dependencies and the build back-end, at dev.lock's versions
grep -E '^(setuptools|wheel)' requirements/pins.in > "$tools/build.in"
"${compile[@]}" --constraint requirements/dev.lock -o requirements/main.lock pyproject.toml "$tools/build.in"
echo "uv==$UV_VERSION" > "$tools/tools.in"
"${compile[@]}" -o requirements/tools.lock "$tools/tools.in"
echo "wrote requirements/tools.lock, requirements/dev.lock ($(grep -c '==' requirements/dev.lock) packages) and requirements/main.lock ($(grep -c '==' requirements/main.lock) packages)"
