#!/usr/bin/env bash
# Try the newest releases that pyproject.toml's ranges admit, in a venv of its own (.venv-latest),
# and report what differs from requirements/dev.lock and whether the test suite still passes:
#
#   bash scripts/try_latest.sh [pytest arguments]
#
# Not part of CI's verdict: it tells when the ranges admit a release that breaks something, so
# the range (or the code) can be fixed before the lock is regenerated with scripts/lock.sh.
set -uo pipefail
cd "$(dirname "$0")/.."
venv=.venv-latest
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet "torch==2.13.0"  # the CPU wheel; an open range pulls CUDA
"$venv/bin/python" -m pip install --quiet --upgrade --upgrade-strategy eager -e ".[train,render,dev,cluster]" || {
    echo "try_latest: the newest releases do not install together"; exit 1; }
echo "== versions that differ from requirements/dev.lock (lock -> newest)"
"$venv/bin/python" - <<'PY'
import re
from importlib.metadata import distributions
locked = {}
for line in open("requirements/dev.lock", encoding="utf-8"):
    m = re.match(r"^([A-Za-z0-9_.\-]+)==([^\s;\\]+)", line)
    if m:
        locked[re.sub(r"[-_.]+", "-", m.group(1)).lower()] = m.group(2)
installed = {re.sub(r"[-_.]+", "-", d.metadata["Name"]).lower(): d.version for d in distributions()}
changed = [(n, locked[n], installed[n]) for n in sorted(locked) if n in installed and installed[n] != locked[n]]
for name, old, new in changed:
    print(f"  {name}: {old} -> {new}")
print(f"  {len(changed)} of {len(locked)} locked packages differ")
PY
OMP_NUM_THREADS=1 "$venv/bin/python" -m ridegym.warmup >/dev/null
echo "== tests on the newest releases"
OMP_NUM_THREADS=1 "$venv/bin/python" -m pytest -q -p no:cacheprovider "$@"
status=$?
echo "try_latest: pytest exit status $status (0: the newest releases pass)"
exit $status
