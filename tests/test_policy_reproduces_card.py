"""Every shipped policy, loaded as a user loads it (PolicyController.load, no settings repeated),
reproduces the held-out evaluation its card records from training (the torch policy then, the
ONNX graph now: equal to float rounding, so the grip index agrees closely)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from ridegym.agents.ppo import held_out_scenarios

from ridegym.controllers.policy import PolicyController
from ridegym.envs.episodes import EnvSettings
from ridegym.envs.evaluation import evaluate_controllers
from ridegym.physics.metrics import mean_score

POLICIES = Path(__file__).resolve().parent.parent / "agents" / "policies"
SHIPPED = sorted(p for p in [*POLICIES.glob("ppo_*"), *POLICIES.glob("ablation/*/seed*")] if (p / "card.json").is_file())


def _case(folder: Path):
    """Each check is a full evaluation on the card's 16 held-out episodes (a third to most of a
    second, nearly all of it the physics: evaluating five policies in one engine saved 3-14 %).
    The registry's policies (``ppo_*``) run in the default layer, the ablation's variants
    in the slow layer."""
    rel = folder.relative_to(POLICIES)
    slow = rel.parts[0] == "ablation"
    return pytest.param(folder, id=str(rel), marks=[pytest.mark.slow] if slow else [])


@pytest.mark.parametrize("folder", [_case(p) for p in SHIPPED])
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
