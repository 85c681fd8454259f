"""Train a PPO damping policy on the native vector env (resumes from its last checkpoint).

    python scripts/train.py --out-dir runs/ppo_delay3_s0 --seed 0 --damper-delay-s 0.003
    python scripts/train.py --out-dir runs/ppo_delay3 --seeds 0-9 --workers 2   # runs/ppo_delay3/seed<k>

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
    parser.add_argument("--seeds", default=None, help="a seed sweep, e.g. 0-9 or 0,2,5: one run folder per seed")
    parser.add_argument("--backend", default="process", help="seed sweep: serial | process | ray")
    parser.add_argument("--workers", type=int, default=None, help="seed sweep: trainings at once")
    parser.add_argument("--address", default=None, help="seed sweep on Ray: auto | ray://HOST:PORT")
    args = vars(parser.parse_args())
    global SWEEP
    SWEEP = {k: args.pop(k) for k in ("seeds", "backend", "workers", "address")}
    extra = {}
    for item in args.pop("hyperparam"):
        key, _, value = item.partition("=")
        extra[key] = json.loads(value)
    baselines_path = args.pop("baselines_json")
    baselines = json.loads(open(baselines_path).read()) if baselines_path else {}
    return TrainConfig(**args, extra_hyperparams=extra), baselines


SWEEP: dict = {}

if __name__ == "__main__":
    config, baselines = parse_args()
    if SWEEP["seeds"] is not None:
        from agents.sweep import parse_seeds, train_seeds

        seeds = SWEEP.pop("seeds")
        train_seeds(config, parse_seeds(seeds), baselines=baselines, **SWEEP)
        raise SystemExit(0)
    card = train(config, baselines=baselines)
    last = card["evaluations"][-1] if card["evaluations"] else {}
    print(f"trained {card['timesteps']} steps in {card['wall_time_s']} s; "
          f"held-out average grip index {last.get('average_grip_index', float('nan')):.4f}")
