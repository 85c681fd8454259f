"""Distil ``mpc_state`` into a sensor-feedback policy (agents/distill.py): behaviour cloning with
DAgger rounds; one policy folder per seed in ``--out-dir``. Resumes from the rounds recorded.

    PYTHONPATH=$PWD .venv/bin/python scripts/distill.py --out-dir runs/distill/mpc_state_3ms_command
"""

from __future__ import annotations

import argparse
import os
from dataclasses import fields

os.environ.setdefault("OMP_NUM_THREADS", "1")

from ridegym.agents.distill import DistillConfig, distill  # noqa: E402

HELP = {
    "out_dir": "run folder (its config.json must match; another run's folder is refused)",
    "damper_delay_s": "damper delay [s]",
    "delay_model": "how the delay acts: command | thesis | hydraulic",
    "control_hz": "control rate of the policy and the MPC [Hz]",
    "episodes_per_round": "episodes recorded in each round",
    "rounds": "round 0: the MPC rides; then DAgger rounds (the policy rides, the MPC labels)",
    "duration_s": "length of the sampled training scenarios [s]",
    "sampler_seed": "seed of the training scenario draws",
    "observation_history": "past observations appended to each observation",
    "wheelbase_preview": "append the road the rear wheel meets next, as the front read it",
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
    defaults = DistillConfig()
    for f in fields(DistillConfig):
        value = getattr(defaults, f.name)
        if isinstance(value, (dict,)):
            continue
        flag = "--" + f.name.replace("_", "-")
        if isinstance(value, bool):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=value, help=HELP[f.name])
        elif isinstance(value, tuple):
            p.add_argument(flag, type=int, nargs="+", default=list(value), help=HELP[f.name])
        else:
            p.add_argument(flag, type=type(value), default=value, help=HELP[f.name])
    args = vars(p.parse_args())
    return DistillConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in args.items()})


if __name__ == "__main__":
    folders = distill(parse_args())
    print("\n".join(str(f) for f in folders))
