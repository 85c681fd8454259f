"""One evaluation loop behind the benchmark, the training callback, gain tuning and simulate():
damping goes to the kernel as the controller gave it, and a policy's actions give what the
env's own step gives."""

from __future__ import annotations

import numpy as np
import pytest
from ridegym.agents.optimise import run_controllers

from ridegym import make_scenario, simulate
from ridegym.controllers.lookup import ThesisLookupTable
from ridegym.controllers.passive import PassiveController
from ridegym.controllers.semi_active import Skyhook
from ridegym.envs.episodes import EnvSettings, EpisodeBatch
from ridegym.envs.evaluation import controller_decider, drive, evaluate_batch, evaluate_controllers
from ridegym.physics.actions import DampingRange, action_to_damping
from ridegym.physics.engine import RideEngine
from ridegym.physics.metrics import mark_failure
from ridegym.physics.observation import OBS_RATE_F

SHORT = make_scenario("trail_braking", duration_s=0.3, brake_peak_bar=8.0, bank_peak_deg=30.0, bank_duration_s=0.3,
                      brake_ramp_s=0.1, brake_hold_s=0.1, brake_release_s=0.1)
# unequal durations in one batch, and a run that fails (stiff dampers behind a 12 ms delay)
SCENARIOS = [SHORT, make_scenario("step", duration_s=0.25), make_scenario("random_road", duration_s=2.0)]
FAILING = EnvSettings(damper_delay_s=0.012, delay_model="thesis")  # the thesis form runs away


def policy(obs: np.ndarray) -> np.ndarray:
    """A deterministic feedback 'policy' in action space, saturating sometimes."""
    a = np.tanh(np.asarray(obs, dtype=np.float64)[:, [OBS_RATE_F] * 4] * np.array([3.0, -2.0, 1.0, 40.0]))
    return np.clip(a * 1.3 + 0.2, -1.5, 1.5).astype(np.float32)


def env_step_reference(act, scenarios, settings):
    """The env's own path: actions to EpisodeBatch.step (the kernel maps them and sums the reward)."""
    n = len(scenarios)
    batch = EpisodeBatch(n, settings)
    for i, s in enumerate(scenarios):
        batch.reset_slot(i, options={"scenario": s})
    returns, running, out = np.zeros(n), np.ones(n, dtype=bool), [None] * n
    obs = batch.engine.observe()
    while running.any():
        reward, terminated, truncated, _ = batch.step(np.asarray(act(obs.copy()), dtype=np.float64), active=running)
        returns[running] += reward[running]
        for i in np.flatnonzero(running & (terminated | truncated)):
            out[i] = batch.episode_info(int(i)) | {"return": float(returns[i])}
            running[i] = False
    return out


@pytest.mark.parametrize("settings", [EnvSettings(), FAILING, EnvSettings(control_hz=500, comfort_weight=0.3,
                                                                             objective="front")],
                         ids=["default", "failing", "500hz-front-comfort"])
def test_action_entry_gives_the_env_step_bit_for_bit(settings):
    got = evaluate_batch(policy, SCENARIOS, settings)
    want = env_step_reference(policy, SCENARIOS, settings)
    assert got == want  # metrics, failure and return, exactly
    if settings is FAILING:
        assert any(m["failure"] for m in got)  # the failure penalty is part of the return


def test_damping_reaches_the_kernel_unrounded():
    # 2500.123456789 is not a float32, and its action would not map back to it exactly
    damping = np.array([2500.123456789, 3000.987654321, 2511.5, 2999.75])
    engine = RideEngine(2)
    for i in range(2):
        engine.load(i, SHORT.build(engine.params.wheelbase_m))
    seen = []

    def decide(obs, running):
        seen.append(engine.command.copy())
        return np.tile(damping, (2, 1))

    drive(engine, decide, DampingRange())
    np.testing.assert_array_equal(engine.command, np.tile(damping, (2, 1)))
    assert len(seen) == 30  # 0.3 s at 100 Hz: one decision per control step
    np.testing.assert_array_equal(seen[1], np.tile(damping, (2, 1)))


def test_valid_damping_outside_the_range_is_clipped_to_it():
    engine = RideEngine(1)
    engine.load(0, SHORT.build(engine.params.wheelbase_m))
    drive(engine, lambda obs, running: np.array([[1e6, 50.0, 0.0, 3000.0]]), DampingRange())
    np.testing.assert_array_equal(engine.command, [[30_000.0, 200.0, 200.0, 3000.0]])


def test_one_loop_for_simulate_run_controllers_and_evaluate_controllers():
    controllers = [PassiveController.thesis_base(), ThesisLookupTable(0), Skyhook()]
    many = run_controllers(SHORT, controllers, control_hz=100)
    for c, m in zip(controllers, many, strict=True):
        assert simulate(SHORT, controller=c, control_hz=100, record_trace=False).metrics == mark_failure(m)
        one = evaluate_controllers(lambda c=c: c, [SHORT, SHORT], EnvSettings())
        for r in one:
            assert {k: v for k, v in r.items() if k not in ("return", "scenario")} == m


def test_controller_damping_equals_its_actions_through_the_map():
    # a controller whose damping is the map of the policy's actions scores as the policy does
    settings = EnvSettings()

    class FromActions:
        def reset(self):
            pass

        def act_batch(self, obs):
            return action_to_damping(policy(obs), settings.damping_range)

    instance = FromActions()
    assert evaluate_controllers(lambda: instance, SCENARIOS, settings) == evaluate_batch(policy, SCENARIOS, settings)


def test_stateful_controllers_get_one_instance_per_slot():
    made = []

    class Counting:
        def __init__(self):
            self.steps = 0
            made.append(self)

        def reset(self):
            self.steps = 0

        def act(self, obs):
            self.steps += 1
            return np.array([2500.0, 3000.0, 2500.0, 3000.0])

    evaluate_controllers(Counting, SCENARIOS[:2], EnvSettings())
    assert [c.steps for c in made] == [30, 25]  # each slot's own episode length at 100 Hz


def test_decider_names_and_empty_inputs():
    assert evaluate_controllers(PassiveController.thesis_base, [], EnvSettings()) == []
    assert run_controllers(SHORT, []) == []
    with pytest.raises(ValueError, match="2 names given for 1 controllers"):
        controller_decider([PassiveController.thesis_base()], ["a", "b"])
