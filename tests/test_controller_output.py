"""A controller's output is exactly (4,) from ``act`` and (N, 4) from ``act_batch``, finite and
>= 0 N s/m, on every path (benchmark, evaluation, gain tuning, simulate); otherwise the run stops
with a ValueError naming the controller, and nothing is reshaped or clipped into range."""

from __future__ import annotations

import numpy as np
import pytest
from ridegym.agents.benchmark_runs import benchmark_suite, run_job
from ridegym.agents.optimise import run_controllers

from ridegym import make_scenario, simulate
from ridegym.controllers import registry
from ridegym.controllers.passive import PassiveController
from ridegym.envs.episodes import EnvSettings
from ridegym.envs.evaluation import evaluate_batch, evaluate_controllers

SHORT = make_scenario("step", duration_s=0.1)
GOOD = [2500.0, 3000.0, 2500.0, 3000.0]


class Batched:
    """A stateless controller whose act_batch returns ``bad(n)`` at the 3rd step."""

    name = "batched_test"

    def __init__(self, bad):
        self.bad, self.calls = bad, 0

    def reset(self):
        pass

    def act(self, obs):
        return np.array(GOOD)

    def act_batch(self, obs):
        self.calls += 1
        n = obs.shape[0]
        return self.bad(n) if self.calls >= 3 else np.tile(GOOD, (n, 1))


class PerStep:
    """A controller whose act returns ``bad`` at the 3rd step."""

    name = "per_step_test"

    def __init__(self, bad):
        self.bad, self.calls = bad, 0

    def reset(self):
        self.calls = 0

    def act(self, obs):
        self.calls += 1
        return self.bad if self.calls >= 3 else np.array(GOOD)


def _with(row, value):
    def bad(n):
        out = np.tile(GOOD, (n, 1))
        out[min(row, n - 1), 1] = value
        return out

    return bad


BAD_BATCHES = {
    "transposed (4, N)": (lambda n: np.tile(GOOD, (n, 1)).T.copy(), r"shape \(4, 5\).*must have shape \(5, 4\)"),
    "wrong length (N, 3)": (lambda n: np.ones((n, 3)), r"shape \(5, 3\)"),
    "one row short": (lambda n: np.ones((n - 1, 4)), r"shape \(4, 4\)"),
    "flat 4N": (lambda n: np.ones(4 * n), r"shape \(20,\)"),
    "negative": (_with(2, -1.0), r"-1\.0 at index \(2, 1\).*finite and >= 0"),
    "inf": (_with(0, np.inf), r"inf at index \(0, 1\)"),
    "-inf": (_with(4, -np.inf), r"-inf at index \(4, 1\)"),
    "nan": (_with(1, np.nan), r"nan at index \(1, 1\)"),
}
BAD_ACTS = {
    "wrong length 3": ([1.0, 2.0, 3.0], r"shape \(3,\)"),
    "wrong length 5": ([1.0] * 5, r"shape \(5,\)"),
    "column (4, 1)": (np.ones((4, 1)), r"shape \(4, 1\)"),
    "scalar": (2500.0, r"shape \(\)"),
    "negative": ([2500.0, 3000.0, -0.5, 3000.0], r"-0\.5 at index \(2,\)"),
    "inf": ([np.inf, 3000.0, 2500.0, 3000.0], r"inf at index \(0,\)"),
    "nan": ([2500.0, np.nan, 2500.0, 3000.0], r"nan at index \(1,\)"),
    "not numbers": (["soft", "firm", "soft", "firm"], "list"),
    "numbers as text": (["2500", "3000", "2500", "3000"], "list holding str '2500'.*must be real numbers"),
    "booleans": (np.ones(4, bool), "an array of dtype bool.*must be real numbers"),
}
SCENARIOS = [SHORT] * 5


@pytest.mark.parametrize("case", sorted(BAD_BATCHES))
def test_bad_act_batch_stops_the_evaluation(case):
    bad, message = BAD_BATCHES[case]
    instance = Batched(bad)
    with pytest.raises(ValueError, match=r"controller 'my_law' \(Batched\), act_batch: got .*" + message.split(".*")[0]):
        evaluate_controllers(lambda: instance, SCENARIOS, EnvSettings(), name="my_law")
    instance = Batched(bad)
    with pytest.raises(ValueError, match=message):
        evaluate_controllers(lambda: instance, SCENARIOS, EnvSettings())


@pytest.mark.parametrize("case", sorted(BAD_ACTS))
def test_bad_act_stops_every_path(case):
    bad, message = BAD_ACTS[case]
    label = r"controller 'per_step_test' \(PerStep\), act: got "
    with pytest.raises(ValueError, match=label + ".*" + message):
        simulate(SHORT, controller=PerStep(bad), record_trace=False)
    with pytest.raises(ValueError, match=r"controller 'law_b' \(PerStep\), act"):
        run_controllers(SHORT, [PassiveController.thesis_base(), PerStep(bad)], names=["passive_base", "law_b"])
    with pytest.raises(ValueError, match=r"controller 'per_step_test' \(PerStep\), act"):
        evaluate_controllers(lambda: PerStep(bad), SCENARIOS, EnvSettings())


def test_the_benchmark_stops_naming_the_registered_controller(monkeypatch):
    entry = registry.ControllerEntry("broken_law", lambda run: Batched(BAD_BATCHES["transposed (4, N)"][0]), True)
    monkeypatch.setitem(registry.CONTROLLERS, "broken_law", entry)
    suite = [(f, s) for f, s in benchmark_suite(quick=True) if f == "step"]
    with pytest.raises(ValueError, match=r"controller 'broken_law' \(Batched\), act_batch: got shape \(4, 2\)"):
        run_job(dict(name="broken_law", delay_ms=0, control_hz=100), suite)


def test_policy_actions_are_not_reshaped():
    with pytest.raises(ValueError, match=r"actions of shape \(4, 5\), expected exactly \(5, 4\)"):
        evaluate_batch(lambda obs: np.zeros((4, obs.shape[0])), SCENARIOS, EnvSettings())
    with pytest.raises(ValueError, match="NaN"):
        evaluate_batch(lambda obs: np.full((obs.shape[0], 4), np.nan), SCENARIOS, EnvSettings())


def test_a_valid_controller_outside_the_range_runs():
    # finite, >= 0 but outside the damping range: clipped to it, as the env clips actions
    m = simulate(SHORT, controller=PassiveController([0.0, 1e9, 2500.0, 3000.0]), record_trace=False).metrics
    clipped = simulate(SHORT, controller=PassiveController([200.0, 30_000.0, 2500.0, 3000.0]), record_trace=False)
    assert m == clipped.metrics
