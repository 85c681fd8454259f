"""``ridegym`` command line: benchmark | train | optimise | lookup | validate | simulate.

Each command is a thin front to a library function or a script in ``scripts/``; torch and
stable-baselines3 are imported only by the commands that need them.
"""

from __future__ import annotations

import argparse
import json
import runpy
import sys
from pathlib import Path

__all__ = ["main"]

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


def _run_script(name: str, argv: list[str]) -> int:
    path = SCRIPTS / name
    if not path.is_file():
        print(f"ridegym: {path} not found (the scripts/ folder ships with the source checkout)", file=sys.stderr)
        return 2
    old = sys.argv
    sys.argv = [str(path), *argv]
    try:
        runpy.run_path(str(path), run_name="__main__")
    except SystemExit as exc:
        return int(exc.code or 0)
    finally:
        sys.argv = old
    return 0


def _simulate(argv: list[str]) -> int:
    from . import simulate

    parser = argparse.ArgumentParser(prog="ridegym simulate", description="one scenario with fixed damping")
    parser.add_argument("scenario", help="scenario name (ridegym.SCENARIO_NAMES)")
    parser.add_argument("--damping-nsmm", type=float, nargs=4, default=[2.5, 3.0, 2.5, 3.0],
                        metavar=("FC", "FR", "RC", "RR"), help="front comp/reb, rear comp/reb [N s/mm]")
    parser.add_argument("--physics-hz", type=float, default=10_000)
    parser.add_argument("--damper-delay-s", type=float, default=0.0)
    parser.add_argument("--trace-csv", type=Path, default=None, help="write the trace here")
    args = parser.parse_args(argv)
    try:
        result = simulate(args.scenario, damping=[1000.0 * c for c in args.damping_nsmm], physics_hz=args.physics_hz,
                          damper_delay_s=args.damper_delay_s, record_trace=args.trace_csv is not None)
    except ValueError as exc:
        print(f"ridegym simulate: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result.metrics, indent=2))
    if args.trace_csv is not None:
        from .files import atomic_write_bytes

        atomic_write_bytes(args.trace_csv, result.trace.to_csv(index=False).encode())
    return 0


COMMANDS = {
    "benchmark": ("the scripted benchmark (README's main job)", lambda a: _run_script("benchmark.py", a)),
    "train": ("train PPO on the native vector env", lambda a: _run_script("train.py", a)),
    "optimise": ("optimise passive damping for a scenario (Solver method)",
                 lambda a: _run_script("optimise_passive.py", a)),
    "lookup": ("regenerate the lookup table on this model", lambda a: _run_script("make_lookup_table.py", a)),
    "validate": ("regenerate the model validation table and plots", lambda a: _run_script("validate_model.py", a)),
    "reproduce": ("redo the thesis's studies on this model", lambda a: _run_script("reproduce_thesis.py", a)),
    "simulate": ("simulate one scenario with fixed damping", _simulate),
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        print("usage: ridegym COMMAND [args]\n\ncommands:")
        for name, (text, _) in COMMANDS.items():
            print(f"  {name:<10} {text}")
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    return COMMANDS[argv[0]][1](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
