"""Distil ``mpc_state`` into a sensor-feedback policy (agents/distill.py): behaviour cloning with
DAgger rounds; one policy folder per seed in ``--out-dir``. Resumes from the rounds recorded.

    PYTHONPATH=$PWD .venv/bin/python scripts/distill.py --out-dir runs/distill/mpc_state_3ms_command
"""

from __future__ import annotations

import argparse
import os
from dataclasses import fields

os.environ.setdefault("OMP_NUM_THREADS", "1")

from agents.distill import DistillConfig, distill  # noqa: E402


def parse_args() -> DistillConfig:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    defaults = DistillConfig()
    for f in fields(DistillConfig):
        value = getattr(defaults, f.name)
        if isinstance(value, (dict,)):
            continue
        flag = "--" + f.name.replace("_", "-")
        if isinstance(value, bool):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=value)
        elif isinstance(value, tuple):
            p.add_argument(flag, type=int, nargs="+", default=list(value))
        else:
            p.add_argument(flag, type=type(value), default=value)
    args = vars(p.parse_args())
    return DistillConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in args.items()})


if __name__ == "__main__":
    folders = distill(parse_args())
    print("\n".join(str(f) for f in folders))
