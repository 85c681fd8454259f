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

#: help of the distillation's own fields (an env setting's flag has its EnvSettings help)
HELP = {
    "out_dir": "run folder (its config.json must match; another run's folder is refused)",
    "control_hz": "control rate of the policy and the MPC [Hz]",
    "episodes_per_round": "episodes recorded in each round",
    "rounds": "round 0: the MPC rides; then DAgger rounds (the policy rides, the MPC labels)",
    "duration_s": "length of the sampled training scenarios [s]",
    "sampler_seed": "seed of the training scenario draws",
    "hidden": "hidden layer widths of the policy network",
    "epochs": "training epochs per round",
    "batch_size": "minibatch size",
    "learning_rate": "AdamW learning rate",
    "weight_decay": "AdamW weight decay",
    "seeds": "seeds of the policies trained on the recorded data (one policy folder each)",
    "workers": "worker processes recording episodes",
    "n_eval_episodes": "held-out episodes of each policy's evaluation",
    "bike_spread": "s > 0: each episode's sprung mass, spring and tyre rates scaled by factors drawn in "
                   "[1 - s, 1 + s] (0: the thesis's bike)",
}


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    pass


def parse_args() -> DistillConfig:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=_Formatter)
    names = add_field_flags(p, DistillConfig, helps=HELP)
    return DistillConfig(**flag_values(p.parse_args(), names))


if __name__ == "__main__":
    folders = distill(parse_args())
    print("\n".join(str(f) for f in folders))
