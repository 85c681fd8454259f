"""The bound table and its convergence (ridegym.agents.bounds, ridegym.agents.mpc); writes docs/BOUNDS.md.

On random_road, braking, trail_braking and three held-out sampler draws (``--seed``), all
``--duration`` long, at 0 ms and at 3 ms under the "command" and "thesis" delay models: the
per-episode passive floor, skyhook and groundhook at 1 kHz, mpc_state and the clairvoyant
mpc_preview, each relative to the passive base (2.5 / 3.0 N s/mm), with the wall time per
episode. Then how mpc_preview converges with its horizon, samples, iterations and method on one
scenario, and the horizon under the thesis's 3 ms delay (where a short greedy horizon walks into
the delay's instability).

    PYTHONPATH=$PWD .venv/bin/python scripts/mpc_bounds.py --write
    PYTHONPATH=$PWD .venv/bin/python scripts/mpc_bounds.py --duration 1 --held-out 1 --no-convergence
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ridegym.agents.bounds import (
    BOUND_COLUMNS,
    DELAY_SETTINGS,
    bound_rows,
    bound_scenarios,
    convergence_markdown,
    convergence_rows,
    markdown_table,
)
from ridegym.agents.mpc import MPCSettings
from ridegym.agents.optimise import run_provenance

from ridegym.core.files import atomic_write_text

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "BOUNDS.md"


def _honesty(rows: list[dict]) -> list[str]:
    """Rows where mpc_preview is not above every other column (the bound must be)."""
    bad = []
    for r in rows:
        bound = r["mpc_preview"]["ratio"] if not r["mpc_preview"]["failure"] else -1.0
        others = {c: r[c]["ratio"] for c in BOUND_COLUMNS if c != "mpc_preview" and not r[c]["failure"]}
        others["passive_base"] = 1.0
        worse = [f"{c} {v:.3f}" for c, v in others.items() if v >= bound]
        if worse:
            bad.append(f"{r['delay']} / {r['scenario']}: mpc_preview {bound:.3f} <= " + ", ".join(worse))
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--duration", type=float, default=3.0, help="episode length [s]")
    ap.add_argument("--held-out", type=int, default=3, help="held-out sampler draws")
    ap.add_argument("--seed", type=int, default=13, help="seed of the held-out draws")
    ap.add_argument("--horizon", type=int, default=MPCSettings.horizon_steps, help="MPC: control steps per rollout")
    ap.add_argument("--samples", type=int, default=MPCSettings.samples,
                    help="MPC: candidate sequences per iteration")
    ap.add_argument("--iterations", type=int, default=MPCSettings.iterations,
                    help="MPC: optimiser iterations per decision")
    ap.add_argument("--method", default=MPCSettings.method, choices=("cem", "mppi"),
                    help="MPC optimiser: cross-entropy or MPPI (exponentially weighted mean)")
    ap.add_argument("--convergence-scenario", default="random_road",
                    help="the bound scenario of the convergence sweep")
    ap.add_argument("--no-convergence", action="store_true", help="leave out the convergence sweep")
    ap.add_argument("--no-table", action="store_true", help="leave out the bound table")
    ap.add_argument("--write", action="store_true", help=f"write {DOC.relative_to(ROOT)}")
    args = ap.parse_args(argv)

    mpc = MPCSettings(horizon_steps=args.horizon, samples=args.samples, iterations=args.iterations,
                      method=args.method)
    scenarios = bound_scenarios(args.duration, args.held_out, args.seed)
    sections = []
    t0 = time.perf_counter()
    if not args.no_table:
        rows = bound_rows(scenarios, DELAY_SETTINGS, mpc)
        table = markdown_table(rows)
        bad = _honesty(rows)
        check = ("Check: mpc_preview is above passive base and every other column in every row."
                 if not bad else "Check FAILED: mpc_preview is not above every other column in:\n"
                 + "\n".join(f"- {b}" for b in bad))
        sections.append(f"## Bound table ({args.duration:g} s episodes, MPC {mpc.method}: horizon "
                        f"{mpc.horizon_steps} steps at {mpc.control_hz:g} Hz, {mpc.samples} samples, "
                        f"{mpc.iterations} iterations)\n\nAverage grip index relative to the passive base "
                        f"(2.5 / 3.0 N s/mm); passive floor = the per-episode optimal passive damping; "
                        f"skyhook / groundhook at 1 kHz with the gains of agents/gains/semi_active.json; "
                        f"mpc_preview is CLAIRVOYANT (an upper bound, not a bike's controller).\n\n{table}\n\n{check}")
        print(sections[-1], flush=True)
    if not args.no_convergence:
        by_name = {s.name: s for s in scenarios}
        scenario = by_name[args.convergence_scenario]
        zero = DELAY_SETTINGS[0][1]
        sweeps = {"horizon_steps": [4, 8, 16, 32], "samples": [16, 48, 128], "iterations": [1, 3, 6],
                  "method": ["cem", "mppi"],
                  "control_hz (same horizon in time)": [{"control_hz": 200.0, "horizon_steps": 2 * mpc.horizon_steps}]}
        conv = convergence_rows(scenario, zero, mpc, sweeps)
        sections.append(f"## Convergence of mpc_preview on {scenario.name} at 0 ms (one setting varied at a "
                        f"time around horizon {mpc.horizon_steps}, {mpc.samples} samples, {mpc.iterations} "
                        f"iterations, {mpc.method})\n\n{convergence_markdown(conv)}")
        print(sections[-1], flush=True)
        label, thesis = DELAY_SETTINGS[2]
        plain = {"verify": 0, "tail_s": 0.0}  # a plain greedy receding horizon
        for name in ("braking", "held_out_0"):
            if name not in by_name:
                continue
            conv = convergence_rows(by_name[name], thesis, mpc, {
                "horizon_steps": [4, 8, 16, 32], "plain greedy": [plain],
                "plain greedy, horizon": [plain | {"horizon_steps": 16}, plain | {"horizon_steps": 32}],
                "verify": [0], "tail_s": [0.0]})
            sections.append(f"## mpc_preview on {name} at {label}: horizon, and the plain greedy receding "
                            f"horizon (no whole-episode check, no tail), which walks into the delay's "
                            f"instability\n\n{convergence_markdown(conv)}")
            print(sections[-1], flush=True)
    wall = time.perf_counter() - t0
    print(f"\ntotal wall time {wall:.0f} s", flush=True)
    if args.write:
        prov = run_provenance(["scripts/mpc_bounds.py", *(argv if argv is not None else sys.argv[1:])])
        head = (DOC.read_text().split("<!-- generated -->")[0] if DOC.is_file()
                else "# Upper bounds on this model\n\n")
        body = "\n\n".join(sections)
        atomic_write_text(DOC, f"{head}<!-- generated -->\n\nMade by `PYTHONPATH=$PWD .venv/bin/python "
                               f"{prov['command']}` ({prov['date_utc']}, commit {prov['git_commit']}, "
                               f"total wall time {wall:.0f} s on a shared 2-core machine).\n\n{body}\n")
        print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
