"""One failure rule in every evaluation: a failed episode scores 0 (ridegym.physics.metrics.episode_score),
and the failures behind a mean are counted; simulate() marks a failed run so that its grip
before the failure cannot pass for a score."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest
from ridegym.agents.ppo import HYPERPARAMS_PATH, evaluation_entry, held_out_scenarios

from ridegym import simulate
from ridegym.controllers.semi_active import Groundhook
from ridegym.envs.episodes import EnvSettings
from ridegym.envs.evaluation import evaluate_batch
from ridegym.physics.metrics import BEFORE_FAILURE, GRIP_FIELDS, episode_score, is_failed, mean_score

#: front dampers hard, rear soft: at the thesis's 3 ms delay every held-out episode runs away,
#: after a stretch of grip far above any complete run's
CONSTANT_ACTION = np.array([1.0, 1.0, -1.0, -1.0])
THESIS_3MS = dict(damper_delay_s=0.003, delay_model="thesis")


def _constant(observations: np.ndarray) -> np.ndarray:
    return np.tile(CONSTANT_ACTION, (len(observations), 1))


def test_the_rule_scores_a_failed_episode_zero_and_counts_it():
    done = {"failure": "", "average_grip_index": 2.5}
    failed = {"failure": "velocity runaway", "average_grip_index": 112.0}
    read_back = {"failure": float("nan"), "average_grip_index": 2.0}  # an empty cell read from a CSV
    assert episode_score(done) == 2.5 and episode_score(failed) == 0.0 and episode_score(read_back) == 2.0
    assert mean_score([done, failed, read_back]) == (1.5, 1, 3)
    with pytest.raises(ValueError, match="failure"):
        episode_score({"average_grip_index": 2.5})  # failed or not is unknown: never guessed
    with pytest.raises(ValueError, match="no episodes"):
        mean_score([])


def test_training_evaluation_scores_a_policy_that_fails_every_episode_zero():
    results = evaluate_batch(_constant, held_out_scenarios(16), EnvSettings(**THESIS_3MS))
    # the hazard: the grip before the failures is far above the passive base's 2.5
    assert np.mean([r["average_grip_index"] for r in results]) > 50
    entry = evaluation_entry(results)
    assert entry["average_grip_index"] == 0.0 and entry["failures"] == 16


@pytest.mark.slow
def test_tune_objective_and_card_see_the_failures(tmp_path, monkeypatch):
    """A trial whose policy acts [1, 1, -1, -1] (every held-out episode fails at 3 ms thesis):
    the objective, the card, eval.json and the baselines passed all read 0 with 16 failures."""
    optuna = pytest.importorskip("optuna")
    from ridegym.agents import tune
    from stable_baselines3.common.policies import BasePolicy

    monkeypatch.setattr(BasePolicy, "predict", lambda self, obs, state=None, episode_start=None,
                        deterministic=False: (_constant(obs), None))
    monkeypatch.setattr(tune, "sample_ppo_params", lambda trial, n_envs: dict(n_steps=64, batch_size=128, n_epochs=1))
    args = argparse.Namespace(n_envs=2, seed=0, total_timesteps=128, control_hz=100, eval_freq_steps=128,
                              n_eval_episodes=16, hyperparams_path=HYPERPARAMS_PATH, action_mode="damping",
                              inner_law="skyhook_on_off", inner_law_hz=1000, scenario="training", **THESIS_3MS)
    from ridegym.agents.ppo import TrainConfig

    for name in tune.ENV_FIELDS:  # every env flag of `ridegym tune` not set above: its default
        if not hasattr(args, name):
            setattr(args, name, getattr(TrainConfig(), name))
    reported = []

    class Trial(optuna.trial.FixedTrial):
        def report(self, value: float, step: int) -> None:
            reported.append(value)

    value = tune._objective(args, tmp_path)(Trial({}))
    assert value == 0.0 and reported == [0.0]
    run = tmp_path / "trials" / "trial_0000"
    card = json.loads((run / "card.json").read_text())
    assert card["evaluations"][-1]["failures"] == 16
    assert json.loads((run / "eval.json").read_text())["history"][-1]["average_grip_index"] == 0.0


def test_simulate_marks_a_runaway_groundhook_failed():
    # groundhook behind the thesis's 12 ms transport delay pumps the wheel hop until it runs away
    m = simulate("random_road", controller=Groundhook(), control_hz=1000, damper_delay_s=0.012, delay_model="thesis",
                 record_trace=False).metrics
    assert m["failed"] is True and m["failure"] != "" and m["duration_s"] < 5.0
    assert m["score"] == 0.0 == episode_score(m) and is_failed(m)
    # the grip indexes are scored by the rule (a mean over them is the score); the figures of the
    # calm stretch before the runaway are kept, named as such
    assert all(m[name] == 0.0 for name in GRIP_FIELDS)
    before = [m[name + BEFORE_FAILURE] for name in GRIP_FIELDS]
    assert all(math.isfinite(g) and g > 0.0 for g in before)
    assert before[2] == pytest.approx(0.5 * (before[0] + before[1]), rel=1e-12)
    ok = simulate("random_road", controller=Groundhook(), control_hz=1000, **THESIS_3MS, record_trace=False).metrics
    assert ok["failed"] is False and ok["failure"] == ""
    assert ok["score"] == ok["average_grip_index"] == episode_score(ok) and np.isfinite(ok["score"])
