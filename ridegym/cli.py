"""``ridegym`` command line: one front over the package's command functions.

Each command is ``main(argv) -> int`` of a package module, imported only when the command runs
(torch and stable-baselines3 load only for the commands that need them); nothing runs files of
``scripts/``, so the command line works from an installed wheel. A mistake on the command line
(unknown command, bad flag or value, unknown controller or scenario, missing file, a folder
given as a file, an output folder under a file) prints one line on stderr and exits with status 2,
without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

from ridegym import __version__
from ridegym.core.extras import missing_package_message

__all__ = ["COMMANDS", "main"]

#: command -> (module, function, one-line description); the function takes ``argv`` and returns the exit status
COMMANDS: dict[str, tuple[str, str, str]] = {
    "benchmark": ("ridegym.agents.benchmark", "main", "every controller over the benchmark suite (the main job)"),
    "train": ("ridegym.agents.train_cli", "main", "train PPO on the native vector env; resumes"),
    "optimise": ("ridegym.agents.optimise_cli", "main", "passive optima per scenario / semi-active gains (Solver method)"),
    "lookup": ("ridegym.agents.lookup_generation", "main", "regenerate the bank x brake lookup table on this model"),
    "validate": ("ridegym.agents.validation", "main", "the model checks against the thesis (docs/MODEL.md section 13)"),
    "reproduce": ("ridegym.agents.reproduction", "main", "the thesis's optimisation studies redone on this model"),
    "tune": ("ridegym.agents.tune", "main", "hyperparameter search for PPO"),
    "import-sb3": ("ridegym.agents.sb3_import", "import_main", "convert a stable-baselines3 policy to the shipped format"),
    "export": ("ridegym.controllers.onnx_export", "main", "export a policy to ONNX"),
    "simulate": ("ridegym.cli", "simulate_main", "one scenario with fixed damping or a policy folder; metrics as JSON"),
}


def _one_line_error(self: argparse.ArgumentParser, message: str) -> NoReturn:
    """argparse's error, as one line on stderr (the usage stays available through ``--help``)."""
    self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def simulate_main(argv: Sequence[str] | None = None) -> int:
    """``ridegym simulate SCENARIO``: fixed damping, or a policy folder (``--policy PATH``, run at
    the settings it was trained at unless a flag says otherwise), over one named scenario; metrics
    as JSON."""
    from ridegym import SCENARIO_NAMES, simulate
    from ridegym.core.field_flags import add_field_flags, flag_values
    from ridegym.physics.params import PRESETS, VehicleParams
    from ridegym.physics.settings import RideSettings

    parser = argparse.ArgumentParser(prog="ridegym simulate",
                                     description="one scenario with fixed damping or a policy folder",
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("scenario", help=f"scenario name, one of: {', '.join(SCENARIO_NAMES)}")
    parser.add_argument("--damping-nsmm", type=float, nargs=4, default=None,
                        metavar=("FC", "FR", "RC", "RR"),
                        help="fixed damping: front comp/reb, rear comp/reb [N s/mm]; None: the thesis base "
                             "2.5 3.0 2.5 3.0 (not with --policy)")
    parser.add_argument("--policy", default=None, metavar="PATH",
                        help="run this policy folder (shipped, imported or a `ridegym train` run folder), "
                             "verified as the benchmark loads it")
    overridden = add_field_flags(parser, RideSettings, names=("physics_hz", "damper_delay_s", "delay_model"),
                                 optional=True, helps={
                                     "physics_hz": "integration rate [Hz]; None: the policy's, else 10000",
                                     "damper_delay_s": "damper delay [s]; None: the policy's, else 0",
                                     "delay_model": "how the delay acts (docs/MODEL.md section 4); None: the "
                                                    "policy's, else command"})
    parser.add_argument("--preset", default="thesis", choices=tuple(PRESETS),
                        help="vehicle parameter preset (docs/MODEL.md section 11)")
    parser.add_argument("--trace-csv", default=None, help="write the trace to this CSV file")
    args = parser.parse_args(argv)
    if args.scenario not in SCENARIO_NAMES:
        parser.error(f"unknown scenario {args.scenario!r}; choose from {', '.join(SCENARIO_NAMES)}")
    if args.policy is not None and args.damping_nsmm is not None:
        parser.error("give --damping-nsmm or --policy, not both")
    controller, damping = None, None
    try:
        if args.policy is not None:
            from ridegym.controllers.policy import (
                PolicyController,  # the registry's verified loader (ridegym/controllers/policy_format.py)
            )

            controller = PolicyController.load(args.policy)
        else:
            damping = [1000.0 * c for c in (args.damping_nsmm or (2.5, 3.0, 2.5, 3.0))]
        overrides = {k: v for k, v in flag_values(args, overridden).items() if v is not None}
        result = simulate(args.scenario, damping=damping, controller=controller,
                          params=VehicleParams.preset(args.preset), record_trace=args.trace_csv is not None,
                          **overrides)
    except ValueError as exc:
        parser.error(str(exc))
    print(json.dumps(result.metrics, indent=2))
    if args.trace_csv is not None:
        from ridegym.core.files import atomic_write_bytes

        assert result.trace is not None  # recorded (record_trace=True)
        atomic_write_bytes(args.trace_csv, result.trace.to_csv(index=False).encode())
    return 0


def _command(name: str) -> Callable[[list[str]], int]:
    module_name, function, _ = COMMANDS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module_name.startswith(exc.name):
            raise SystemExit(f"ridegym {name}: this build has no {module_name} module") from None
        raise SystemExit(missing_package_message(name, exc)) from None
    return getattr(module, function)


def _usage() -> str:
    lines = ["usage: ridegym [--version] COMMAND [--help | args]", "", "commands:"]
    lines += [f"  {name:<11} {text}" for name, (_, _, text) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ridegym COMMAND args``; returns the exit status (2 for a command-line mistake)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    if argv[0] == "--version":
        print(f"ridegym {__version__}")
        return 0
    name = argv[0]
    if name not in COMMANDS:
        print(f"ridegym: unknown command {name!r}; choose from {', '.join(COMMANDS)} (see ridegym --help)",
              file=sys.stderr)
        return 2
    original_error = argparse.ArgumentParser.error
    argparse.ArgumentParser.error = _one_line_error  # type: ignore[method-assign]  # every command's parser
    try:
        return int(_command(name)(argv[1:]) or 0)
    except SystemExit as exc:
        if isinstance(exc.code, str):  # a message: print it as one line
            print(exc.code, file=sys.stderr)
            return 2
        return int(exc.code or 0)
    except ModuleNotFoundError as exc:  # an extra imported only when the command gets to it
        if (exc.name or "").split(".")[0] in ("ridegym", "agents"):
            raise
        print(missing_package_message(name, exc), file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:  # bad input found after parsing: a field, or a file or folder
        # (a folder given as a file, an output folder under a file) that the system refused
        print(f"ridegym {name}: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"ridegym {name}: interrupted", file=sys.stderr)
        return 130
    finally:
        argparse.ArgumentParser.error = original_error  # type: ignore[method-assign]  # put back


if __name__ == "__main__":
    sys.exit(main())
