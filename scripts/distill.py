"""Distil ``mpc_state`` into a sensor-feedback policy (agents/distill.py): behaviour cloning with
DAgger rounds; one policy folder per seed in ``--out-dir``. Resumes from the rounds recorded.

    PYTHONPATH=$PWD .venv/bin/python scripts/distill.py --out-dir runs/distill/mpc_state_3ms_command
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

from ridegym.agents.distill import DistillConfig, distill  # noqa: E402

from ridegym.core.field_flags import add_field_flags, flag_values  # noqa: E402


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    pass


def parse_args() -> DistillConfig:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=_Formatter)
    names = add_field_flags(p, DistillConfig)  # the help: the string under each field
    return DistillConfig(**flag_values(p.parse_args(), names))


if __name__ == "__main__":
    folders = distill(parse_args())
    print("\n".join(str(f) for f in folders))
