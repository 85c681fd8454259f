"""Seed sweeps: one PPO training per seed, spread over :func:`ridegym.agents.parallel.parallel_map`.

Each seed trains in its own run folder, ``<out_dir>/seed<k>``, with the settings of ``config``
and ``seed=k``; a rerun resumes every unfinished seed from its last checkpoint (as
:func:`ridegym.agents.ppo.train` does) and keeps the finished ones.

    python scripts/train.py --out-dir runs/ppo_delay3 --damper-delay-s 0.003 --seeds 0-9 --workers 2
"""

from __future__ import annotations

import os
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any

from ridegym.agents.parallel import parallel_map
from ridegym.agents.ppo import TrainConfig

__all__ = ["parse_seeds", "seed_configs", "train_seeds"]


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0-9"`` (inclusive range), ``"0,2,5"``, ``"3"`` or a mix (``"0-2,7"``).

    :raises ValueError: an empty, negative, reversed or duplicated entry, naming it.
    """
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        low, sep, high = part.partition("-")
        try:
            first = int(low)
            last = int(high) if sep else first
        except ValueError:
            raise ValueError(f"--seeds: {part!r} is not a seed, a range like 0-9 or a list like 0,2,5") from None
        if first < 0 or last < first:
            raise ValueError(f"--seeds: {part!r} must be non-negative and low-high with low <= high")
        seeds += range(first, last + 1)
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds: {text!r} names a seed twice")
    return seeds


def seed_configs(config: TrainConfig, seeds: list[int]) -> list[TrainConfig]:
    """One config per seed, in ``<config.out_dir>/seed<k>`` (``out_dir`` None: each seed's own default
    run folder, :func:`ridegym.agents.ppo.default_run_dir`), without a progress bar."""
    return [replace(config, seed=int(k), out_dir=None if config.out_dir is None else str(Path(config.out_dir) / f"seed{k}"),
                    progress_bar=False) for k in seeds]


def _train_one(config: TrainConfig, baselines: dict[str, float] | None = None) -> dict[str, Any]:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from ridegym.agents.ppo import train

    return train(config, baselines=baselines)


def train_seeds(config: TrainConfig, seeds: list[int], backend: str = "process", workers: int | None = None,
                address: str | None = None, progress: bool | None = None,
                baselines: dict[str, float] | None = None) -> dict[int, dict[str, Any]]:
    """Train ``config`` once per seed through the map; return the policy cards by seed.

    ``baselines`` is passed to every :func:`ridegym.agents.ppo.train` call.

    Each training uses one core (torch and numba on one thread), so ``workers`` trainings run at
    once; ``n_envs`` sub-envs step in the one process of each.
    """
    configs = seed_configs(config, seeds)
    cards: dict[int, dict[str, Any]] = {}
    # forkserver: the driver has imported torch (ridegym.agents.ppo), which must not be forked
    job = partial(_train_one, baselines=baselines)
    for index, card in parallel_map(job, configs, backend=backend, workers=workers, address=address,
                                    progress=progress, desc="seeds", start_method="forkserver"):
        cards[configs[index].seed] = card
        last = card["evaluations"][-1]["average_grip_index"] if card["evaluations"] else float("nan")
        print(f"seed {configs[index].seed}: {card['timesteps']} steps, held-out average grip index {last:.4f} "
              f"-> {configs[index].run_dir()}", flush=True)
    return dict(sorted(cards.items()))
