"""Train a PPO damping policy on the native vector env (resumes from its last checkpoint).

    python scripts/train.py --out-dir runs/ppo_delay3_s0 --seed 0 --damper-delay-s 0.003

Writes policy.zip, vecnormalize.pkl and card.json to --out-dir; checkpoints, held-out
evaluations (eval.json) and tensorboard logs beside them. Hyperparameters:
agents/hyperparams/ppo.yml (the RL Zoo file).
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import fields

os.environ.setdefault("OMP_NUM_THREADS", "1")

from agents.ppo import TrainConfig, train  # noqa: E402


def parse_args() -> tuple[TrainConfig, dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    defaults = TrainConfig()
    for f in fields(TrainConfig):
        if f.name == "extra_hyperparams":
            continue
        value = getattr(defaults, f.name)
        flag = "--" + f.name.replace("_", "-")
        if isinstance(value, bool):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=value)
        else:
            kind = int if f.name in ("total_timesteps", "n_envs") else type(value) if value is not None else str
            parser.add_argument(flag, type=kind, default=value)
    parser.add_argument("--hyperparam", action="append", default=[], metavar="KEY=JSON",
                        help="override one YAML hyperparameter, e.g. --hyperparam gamma=0.99")
    parser.add_argument("--baselines-json", default=None,
                        help="JSON file {name: mean average grip index on the held-out set} to time PPO against")
    args = vars(parser.parse_args())
    extra = {}
    for item in args.pop("hyperparam"):
        key, _, value = item.partition("=")
        extra[key] = json.loads(value)
    baselines_path = args.pop("baselines_json")
    baselines = json.loads(open(baselines_path).read()) if baselines_path else {}
    return TrainConfig(**args, extra_hyperparams=extra), baselines


if __name__ == "__main__":
    config, baselines = parse_args()
    card = train(config, baselines=baselines)
    last = card["evaluations"][-1] if card["evaluations"] else {}
    print(f"trained {card['timesteps']} steps in {card['wall_time_s']} s; "
          f"held-out average grip index {last.get('average_grip_index', float('nan')):.4f}")
