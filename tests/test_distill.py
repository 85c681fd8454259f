"""Distillation of mpc_state (agents/distill.py) end to end on a tiny budget: the rounds are
recorded and reused, the policies are ordinary policy folders that reproduce their card, and a
folder made with other settings is refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from ridegym.agents.distill import DistillConfig, distill  # noqa: E402
from ridegym.agents.ppo import held_out_scenarios  # noqa: E402

from ridegym.controllers.policy import PolicyController
from ridegym.envs.episodes import EnvSettings  # noqa: E402
from ridegym.envs.evaluation import evaluate_controllers  # noqa: E402
from ridegym.physics.metrics import mean_score  # noqa: E402

TINY = dict(episodes_per_round=2, rounds=2, duration_s=0.3, epochs=3, seeds=(0, 1), n_eval_episodes=2, workers=1, bike_spread=0.0,
            hidden=(16,), mpc_changes={"samples": 8, "iterations": 1, "horizon_steps": 4})


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("distill") / "run"
    config = DistillConfig(out_dir=str(out), **TINY)
    return config, distill(config, log=lambda *_: None)


def test_policies_are_policy_folders_that_reproduce_their_card(run):
    config, folders = run
    assert [f.name for f in folders] == ["seed0", "seed1"]
    for folder in folders:
        card = json.loads((folder / "card.json").read_text())
        assert card["settings"]["observation_history"] == 3 and card["settings"]["wheelbase_preview"] is True
        assert card["distillation"]["rounds"] == 2 and card["distillation"]["episodes"] == 4
        policy = PolicyController.load(folder)
        settings = EnvSettings(**policy.trained_settings)
        results = evaluate_controllers(lambda policy=policy: policy, held_out_scenarios(2), settings)
        grip = mean_score(results).mean
        assert grip == pytest.approx(card["evaluations"][0]["average_grip_index"], rel=1e-9)
    a = PolicyController.load(folders[0]).folder.weights["action_net.weight"]
    b = PolicyController.load(folders[1]).folder.weights["action_net.weight"]
    assert not np.array_equal(a, b)  # the seeds differ


def test_rounds_are_reused_and_other_settings_refused(run):
    config, _ = run
    out = Path(config.out_dir)
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("round*.npz")}
    assert set(stamps) == {"round0.npz", "round1.npz"}
    with np.load(out / "round0.npz", allow_pickle=False) as f:
        assert f["obs"].shape[1] == 16 and f["labels"].shape[1] == 4 and np.all(np.abs(f["labels"]) <= 1.0)
        assert f["lengths"].sum() == f["obs"].shape[0]
        assert np.all(f["sprung_mass_kg"] == 160.0)  # no bike spread: the thesis's bike
    distill(config, log=lambda *_: None)
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("round*.npz")} == stamps
    with pytest.raises(ValueError, match="other settings"):
        distill(DistillConfig(out_dir=str(out), **(TINY | {"epochs": 4})), log=lambda *_: None)


def test_bike_spread_draws_bikes_within_it():
    from ridegym.agents.distill import _bike

    rng = np.random.default_rng(0)
    config = DistillConfig(bike_spread=0.3)
    bikes = [_bike(config, rng) for _ in range(50)]
    masses = np.array([b.sprung_mass_kg for b in bikes])
    assert masses.min() >= 160.0 * 0.7 and masses.max() <= 160.0 * 1.3 and masses.std() > 10.0
    assert all(b.fork_spring_left_n_per_m / 38_640.0 == pytest.approx(b.fork_spring_right_n_per_m / 40_674.0)
               for b in bikes)
    assert _bike(DistillConfig(bike_spread=0.0), rng).sprung_mass_kg == 160.0
