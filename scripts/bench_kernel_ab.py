"""Time the physics kernel against an earlier version of itself, in one process, interleaved.

The kernel module ``ridegym/physics/dynamics.py`` of the git revision ``--base`` is loaded beside
the working tree's (as a separate module, compiled once into a folder of the system's temporary
directory named by the revision's commit), and both advance the same engine's arrays (N bikes on
the ``--scenario``, 5 s at 10 kHz, base damping), one call per episode and as 100 Hz control
steps, taken in turn (the order alternating) ``--rounds`` times; the least time of each is kept. Times are the thread's
CPU time (``time.thread_time``), so the time the process waits for a core on a shared machine
does not count (what other processes do to the caches still does). It prints the throughput of
each and their ratio, and checks that both end in the same state and sums bit for bit (the
earlier kernel reads only the slots it knows: new slots go at the end of the state, parameter,
timing and accumulator layouts). Default settings, or ``--grip-measure capacity``: the working
tree's kernel then runs the capacity measure, which an earlier kernel ignores, so the ratio is that
measure's cost (the motion and the thesis's sums still agree bit for bit).

Usage: ``python scripts/bench_kernel_ab.py [--base HEAD] [--rounds 7]`` from the checkout's root.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ridegym import make_scenario
from ridegym.physics import dynamics as dyn
from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M, RideEngine
from ridegym.physics.scenarios import shared_inputs
from ridegym.physics.settings import GRIP_MEASURES, RideSettings

KERNEL = "ridegym/physics/dynamics.py"


def load_base_kernel(revision: str):
    """The kernel module of ``revision``, imported as ``dynamics_base`` from a folder of the system's
    temporary directory named by its commit (written once, so numba's cache there holds)."""
    commit = subprocess.run(["git", "rev-parse", revision], capture_output=True, text=True, check=True).stdout.strip()
    folder = Path(tempfile.gettempdir()) / f"ridegym_kernel_{commit}"
    folder.mkdir(exist_ok=True)
    path = folder / "dynamics_base.py"
    if not path.is_file():
        source = subprocess.run(["git", "show", f"{commit}:{KERNEL}"], capture_output=True, text=True,
                                check=True).stdout
        path.write_text(source, encoding="utf-8")
    spec = importlib.util.spec_from_file_location("dynamics_base", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["dynamics_base"] = module
    spec.loader.exec_module(module)
    return module


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--base", default="HEAD", help="git revision of the earlier kernel")
    parser.add_argument("--rounds", type=int, default=7, help="timed rounds of each kernel, taken in turn")
    parser.add_argument("--scenario", default="random_road", help="named scenario (5 s)")
    parser.add_argument("--sizes", default="1,64", help="batch sizes, comma-separated")
    parser.add_argument("--grip-measure", default="thesis", choices=list(GRIP_MEASURES),
                        help="the engine's grip measure (capacity: the working tree's kernel runs it)")
    args = parser.parse_args()
    base = load_base_kernel(args.base)
    scen = make_scenario(args.scenario)
    print(f"kernel of {args.base} ('base') against the working tree's ('now'), {args.scenario}, "
          f"grip measure {args.grip_measure!r}, best of {args.rounds} interleaved rounds; substeps per second")
    print(f"{'N':>4} {'mode':>14} {'base':>10} {'now':>10} {'now / base':>11}  bit-identical")
    for n in [int(s) for s in args.sizes.split(",")]:
        engine = RideEngine(n, settings=RideSettings(grip_measure=args.grip_measure))
        inputs = shared_inputs(scen, engine.params.wheelbase_m)
        n_total = int(round(scen.duration_s * engine.physics_hz))
        command = np.tile(BASE_DAMPING_N_S_PER_M, (n, 1))

        def run(kernel, per_call: int, engine=engine, inputs=inputs, command=command, n=n,
                n_total=n_total) -> tuple[float, np.ndarray, np.ndarray]:
            for i in range(n):
                engine.load(i, inputs)
            args_ = engine.kernel_args
            args_[1][:] = command
            t0 = time.thread_time()
            for _ in range(n_total // per_call):
                kernel.advance(*args_, per_call, 0, n)
            elapsed = time.thread_time() - t0
            return elapsed, engine.state[:, :base.STATE_SIZE].copy(), engine.acc[:, :base.ACC_SIZE].copy()

        for mode, per_call in (("1 call", n_total), ("100 Hz steps", engine.substeps)):
            run(base, per_call), run(dyn, per_call)  # compile / load, not timed
            best = {"base": np.inf, "now": np.inf}
            same = True
            for k in range(args.rounds):  # the order alternates, so neither always runs first
                if k % 2:
                    t_now, s_now, a_now = run(dyn, per_call)
                    t_base, s_base, a_base = run(base, per_call)
                else:
                    t_base, s_base, a_base = run(base, per_call)
                    t_now, s_now, a_now = run(dyn, per_call)
                best["base"] = min(best["base"], t_base)
                best["now"] = min(best["now"], t_now)
                same &= bool(np.array_equal(s_base, s_now) and np.array_equal(a_base, a_now))
            rate = {k: n * n_total / v for k, v in best.items()}
            print(f"{n:>4} {mode:>14} {rate['base'] / 1e6:>8.2f} M {rate['now'] / 1e6:>8.2f} M "
                  f"{rate['now'] / rate['base']:>11.3f}  {'yes' if same else 'NO'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
