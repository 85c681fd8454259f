"""Seed sweeps: the seed-range parser, and one run folder per seed trained through the map."""

from __future__ import annotations

import json

import pytest
from ridegym.agents.ppo import TrainConfig
from ridegym.agents.sweep import parse_seeds, seed_configs, train_seeds


@pytest.mark.parametrize("text, seeds", [("0-9", list(range(10))), ("0,2,5", [0, 2, 5]), ("3", [3]),
                                         ("0-2, 7", [0, 1, 2, 7])])
def test_seed_ranges_parse(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "3-1", "-2", "1,1", "0-2,2", "1.5"])
def test_bad_seed_ranges_are_refused(text):
    with pytest.raises(ValueError, match="--seeds"):
        parse_seeds(text)


@pytest.mark.slow
def test_each_seed_trains_in_its_own_folder(tmp_path):
    config = TrainConfig(out_dir=str(tmp_path), total_timesteps=256, n_envs=2, eval_freq_steps=256, n_eval_episodes=2,
                         checkpoint_freq_steps=10**6, progress_bar=False, tensorboard=False,
                         extra_hyperparams={"n_steps": 128, "batch_size": 64})
    assert [c.out_dir for c in seed_configs(config, [4, 7])] == [str(tmp_path / "seed4"), str(tmp_path / "seed7")]
    cards = train_seeds(config, [4, 7], backend="process", workers=2, progress=False)
    assert sorted(cards) == [4, 7]
    for seed in (4, 7):
        card = json.loads((tmp_path / f"seed{seed}" / "card.json").read_text())
        assert card["seed"] == seed and card["timesteps"] >= 256 and card["evaluations"]
    # the seeds differ, so the policies do
    assert cards[4]["evaluations"][-1]["average_grip_index"] != cards[7]["evaluations"][-1]["average_grip_index"]
