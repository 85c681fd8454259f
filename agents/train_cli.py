"""``ridegym train``: train a damping policy on the native vector env (resumes its own run).

    ridegym train --seed 0 --damper-delay-s 0.003
    ridegym train --damper-delay-s 0.003 --seeds 0-9 --workers 2   # a sweep: <out-dir>/seed<k> each
    ridegym train --algo SAC --seed 0                              # an off-policy learner: SAC, TD3, TQC

Writes the policy folder (card.json, weights.safetensors, normalisation.json, policy.onnx,
eval.json) into --out-dir (default ``runs/ppo/<name from the settings>``), with run.json,
checkpoints and tensorboard logs beside them. A finished run is never overwritten; a run of
another configuration in the folder is refused. Needs the ``train`` extra.
Hyperparameters: agents/hyperparams/<algo>.yml (RL Zoo's files; ppo.yml for the default PPO).
An off-policy run's checkpoints also hold its replay buffer (agents/algorithms.py).

Fine-tuning: ``ridegym train --init-from agents/policies/mpc_distilled_delay0ms_seed0`` starts PPO
from that folder's actor and observation normalisation (frozen), on its env settings, with
agents/hyperparams/finetune.yml; the critic learns alone for --critic-warmup-steps first
(agents/finetune.py). Settings given on the command line replace the folder's.

The run folder is a policy folder: ``ridegym benchmark --policy <run folder>`` benchmarks it
(named from its card, e.g. ppo_3ms_command) and ``ridegym simulate SCENARIO --policy <run folder>``
rides one scenario with it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from ridegym.core.field_flags import add_field_flags
from ridegym.core.files import load_json_bounded

__all__ = ["build_parser", "parse_args", "main"]

def build_parser():
    from ridegym.agents.parallel import BACKENDS
    from ridegym.agents.ppo import TrainConfig

    class Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
        pass

    parser = argparse.ArgumentParser(prog="ridegym train", description=__doc__, formatter_class=Formatter)
    # one flag per field, the env's settings included; the help is each field's docstring
    add_field_flags(parser, TrainConfig)
    parser.add_argument("--hyperparam", action="append", default=[], metavar="KEY=JSON",
                        help="override one YAML hyperparameter, e.g. --hyperparam gamma=0.99")
    parser.add_argument("--baselines-json", default=None,
                        help="JSON file {name: mean average grip index on the held-out set} to time PPO against")
    parser.add_argument("--seeds", default=None, help="a seed sweep, e.g. 0-9 or 0,2,5: one run folder per seed")
    parser.add_argument("--backend", default="process", choices=BACKENDS,
                        help="seed sweep: ridegym.agents.parallel backend")
    parser.add_argument("--workers", type=int, default=None, help="seed sweep: trainings at once (None: one per core)")
    parser.add_argument("--address", default=None, help="seed sweep on Ray: your head's HOST:PORT (or ray://HOST:PORT)")
    return parser


def parse_args(argv: list[str] | None = None, sweep: dict | None = None):
    """(TrainConfig, baselines) from the command line; the seed-sweep flags go into ``sweep``."""
    from ridegym.agents.ppo import TrainConfig

    parser = build_parser()
    args = vars(parser.parse_args(argv))
    flags = {k: args.pop(k) for k in ("seeds", "backend", "workers", "address")}
    if sweep is not None:
        sweep.update(flags)
    extra = {}
    for item in args.pop("hyperparam"):
        key, _, value = item.partition("=")
        try:
            extra[key] = json.loads(value)
        except json.JSONDecodeError as exc:
            parser.error(f"--hyperparam {item!r}: the value must be JSON ({exc})")
    baselines_path = args.pop("baselines_json")
    baselines = {}
    if baselines_path:
        try:
            baselines = load_json_bounded(baselines_path)
        except (OSError, ValueError) as exc:
            parser.error(f"--baselines-json: {' '.join(str(exc).split())}")
    if args.get("init_from"):  # fine-tuning: the folder's settings and architecture, but what was given
        from dataclasses import fields

        from ridegym.agents.ppo import finetune_config

        defaults = {f.name: f.default for f in fields(TrainConfig)}
        folder = args.pop("init_from")
        given = {k: v for k, v in args.items() if v != defaults.get(k)}
        try:
            return finetune_config(folder, **given, extra_hyperparams=extra), baselines
        except ValueError as exc:
            parser.error(f"--init-from: {' '.join(str(exc).split())}")
    return TrainConfig(**args, extra_hyperparams=extra), baselines


def main(argv: list[str] | None = None) -> int:
    """Run training; 0 on success, 2 when a setting or the run folder is refused."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from ridegym.core.extras import missing_extra

    if (message := missing_extra("train", "torch", "stable_baselines3")) is not None:
        print(message, file=sys.stderr)
        return 2
    from ridegym.agents.ppo import train

    sweep: dict = {}
    config, baselines = parse_args(argv, sweep)
    try:
        if sweep["seeds"] is not None:
            from ridegym.agents.sweep import parse_seeds, train_seeds

            seeds = parse_seeds(sweep.pop("seeds"))
            cards = train_seeds(config, seeds, baselines=baselines, **sweep)
            for seed, c in sorted(cards.items()):
                last = c["evaluations"][-1] if c["evaluations"] else {}
                print(f"seed {seed}: {c['timesteps']} steps in {c['wall_time_s']} s; held-out average grip index "
                      f"{last.get('average_grip_index', float('nan')):.4f}")
            return 0
        card = train(config, baselines=baselines)
    except ValueError as exc:
        print(f"ridegym train: {exc}", file=sys.stderr)
        return 2
    last = card["evaluations"][-1] if card["evaluations"] else {}
    print(f"trained {card['timesteps']} steps in {card['wall_time_s']} s into {config.run_dir()}; "
          f"held-out average grip index {last.get('average_grip_index', float('nan')):.4f}\n"
          f"benchmark it: ridegym benchmark --policy {config.run_dir()}")
    return 0
