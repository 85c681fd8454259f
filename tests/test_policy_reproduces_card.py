"""Every shipped policy, loaded as a user loads it (PolicyController.load, no settings repeated),
reproduces the held-out evaluation its card records from training (the torch policy then, the
ONNX graph now: equal to float rounding, so the grip index agrees closely)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.policy import PolicyController
from agents.ppo import held_out_scenarios
from ridegym.episodes import EnvSettings
from ridegym.evaluation import evaluate_controllers
from ridegym.metrics import mean_score

POLICIES = Path(__file__).resolve().parent.parent / "agents" / "policies"
SHIPPED = sorted(p for p in [*POLICIES.glob("ppo_*"), *POLICIES.glob("ablation/*/seed*")] if (p / "card.json").is_file())


@pytest.mark.parametrize("folder", SHIPPED, ids=lambda p: str(p.relative_to(POLICIES)))
def test_loaded_policy_reproduces_its_card(folder):
    card = json.loads((folder / "card.json").read_text())
    recorded = card["evaluations"][-1]["average_grip_index"]
    policy = PolicyController.load(folder)
    trained = policy.trained_settings
    settings = EnvSettings(**trained)
    scenarios = held_out_scenarios(16)  # the training callback's set (TrainConfig.n_eval_episodes)
    results = evaluate_controllers(lambda: policy, scenarios, settings)
    grip = mean_score(results).mean
    assert grip == pytest.approx(recorded, rel=2e-3), (folder.name, grip, recorded)
