"""What a new process pays before its first result, on a warm numba cache: the import of ridegym,
the first ``simulate()`` (fixed damping, one kernel call), the first ``simulate()`` under a
semi-active law (the control-step kernel) and the first env reset and step through
``gymnasium.make``. Each figure is timed in a fresh Python process (``--repeats`` of them, taken in
turn), so nothing is loaded before it; the best and the median are printed.

    PYTHONPATH=$PWD .venv/bin/python scripts/bench_first_use.py [--repeats 5]

The numba cache must be warm (``python -m ridegym.warmup``, or any earlier run); the script says
when it is not.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CHILD = r"""
import json, time
t0 = time.perf_counter()
import ridegym
t1 = time.perf_counter()
out = {"import ridegym": t1 - t0}
what = WHAT
if what == "simulate":
    ridegym.simulate("random_road", damping=[2500.0, 3000.0, 2500.0, 3000.0], record_trace=False)
elif what == "simulate_law":
    from ridegym.controllers.registry import make_controller
    ridegym.simulate("random_road", controller=make_controller("skyhook"), record_trace=False)
else:
    import gymnasium
    env = gymnasium.make(ridegym.ENV_ID)
    env.reset(seed=0)
    env.step(env.action_space.sample())
t2 = time.perf_counter()
out[what] = t2 - t1
out["total"] = t2 - t0
print(json.dumps(out))
"""

LABELS = {
    "simulate": "first simulate('random_road', damping=...) (after the import)",
    "simulate_law": "first simulate('random_road', controller=skyhook) (registry import included)",
    "env": "first gymnasium.make + reset + step (after the import)",
}


def run(what: str) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))
    proc = subprocess.run([sys.executable, "-c", CHILD.replace("WHAT", repr(what))], capture_output=True, text=True,
                          env=env, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--repeats", type=int, default=5, help="fresh processes per figure (the best is reported)")
    args = p.parse_args()
    from ridegym.agents.parallel import numba_cache_status

    print(numba_cache_status())
    print(f"load average at start {os.getloadavg()[0]:.1f}; {args.repeats} fresh processes per figure, in turn")
    runs: dict[str, list[dict]] = {k: [] for k in LABELS}
    for _ in range(args.repeats):
        for what in LABELS:
            runs[what].append(run(what))
    print(f"{'what':80} {'best s':>7} {'median s':>9}")
    imports = [r["import ridegym"] for rs in runs.values() for r in rs]
    print(f"{'import ridegym':80} {min(imports):>7.3f} {statistics.median(imports):>9.3f}")
    for what, label in LABELS.items():
        times = [r[what] for r in runs[what]]
        totals = [r["total"] for r in runs[what]]
        print(f"{label:80} {min(times):>7.3f} {statistics.median(times):>9.3f}")
        print(f"{'  the same, with the import (the whole new process)':80} {min(totals):>7.3f} "
              f"{statistics.median(totals):>9.3f}")
    print(f"load average at end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
