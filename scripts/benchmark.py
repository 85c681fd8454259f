"""The scripted benchmark (the README's main job): every controller over the thesis's studies
and held-out random scenarios, with and without the 3 ms damper delay.

    python scripts/benchmark.py            # full run -> results/
    python scripts/benchmark.py --quick    # two scenarios per family (CI)

Writes results/benchmark.csv (one row per episode), results/summary.md (average grip index
relative to passive base, by family) and PNG plots; prints the summary.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

from pathlib import Path  # noqa: E402

from agents.benchmark import BenchmarkConfig, run_benchmark, write_outputs, write_results_doc  # noqa: E402
from ridegym.parallel import BACKENDS  # noqa: E402

WRITE_DOCS = False
DOCS = Path(__file__).resolve().parent.parent / "docs"


def parse_args() -> BenchmarkConfig:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    d = BenchmarkConfig()
    p.add_argument("--out-dir", default=d.out_dir)
    p.add_argument("--quick", action="store_true", help="two scenarios per family")
    p.add_argument("--delays-ms", type=int, nargs="+", default=list(d.delays_ms))
    p.add_argument("--control-rates-hz", type=int, nargs="+", default=list(d.control_rates_hz),
                   help="rates for the feedback (semi-active) laws")
    p.add_argument("--held-out-count", type=int, default=d.held_out_count)
    p.add_argument("--workers", type=int, default=d.workers, help="processes, or Ray tasks in flight")
    p.add_argument("--backend", default=d.backend, choices=BACKENDS, help="ridegym.parallel backend")
    p.add_argument("--address", default=d.address, help="Ray only: auto | ray://HOST:PORT (default: a local Ray)")
    p.add_argument("--policy-dir", default=d.policy_dir)
    p.add_argument("--controllers", nargs="*", default=[], help="only these controllers")
    p.add_argument("--docs", action="store_true", help="also write docs/RESULTS.md and docs/figures/results_*.png")
    a = p.parse_args()
    global WRITE_DOCS
    WRITE_DOCS = a.docs
    return BenchmarkConfig(out_dir=a.out_dir, quick=a.quick, delays_ms=tuple(a.delays_ms),
                           control_rates_hz=tuple(a.control_rates_hz), held_out_count=a.held_out_count,
                           workers=a.workers, backend=a.backend, address=a.address, policy_dir=a.policy_dir,
                           controllers=tuple(a.controllers))


if __name__ == "__main__":
    config = parse_args()
    t0 = time.perf_counter()
    df = run_benchmark(config)
    wall = time.perf_counter() - t0
    table = write_outputs(df, config, wall)
    with open(os.path.join(config.out_dir, "summary.md")) as f:
        summary = f.read().split("<!--")[0]
    print(summary)
    if WRITE_DOCS:
        write_results_doc(summary, config, wall, len(df), DOCS / "RESULTS.md", DOCS / "figures")
    print(f"{len(df)} episodes in {wall:.1f} s -> {config.out_dir}/")
