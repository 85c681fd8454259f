"""Engine slot cloning and the sampling MPC (ridegym.agents.mpc): exact clones, an optimiser that improves
on its own initial guess, a clairvoyant bound above the other controllers, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from ridegym.agents.benchmark_runs import POLICY_DIR
from ridegym.agents.bounds import passive_floor
from ridegym.agents.mpc import MPCPreview, MPCSettings, MPCState, rollout_scores, state_model_snapshot

from ridegym import make_scenario, simulate
from ridegym.controllers.registry import CONTROLLERS, RunSettings, controller_names, make_controller
from ridegym.controllers.semi_active import Groundhook, Skyhook
from ridegym.physics import dynamics as dyn
from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M, RideEngine
from ridegym.physics.roads import ROAD_DX_M
from ridegym.physics.settings import RideSettings

SMALL = MPCSettings(horizon_steps=8, samples=16, iterations=2)
BOUND = SMALL.replace(horizon_steps=16)  # the bound the comparisons below hold up against the others
#: the comparisons' scenarios are shortened to this [s]: the bound stays 20 % or more above every
#: other controller on each (as at 0.8 s), and its verification costs the square of the length
BOUND_S = 0.5
_bounds: dict[str, dict] = {}


def preview_bound(name: str) -> dict:
    """The metrics of mpc_preview (:data:`BOUND`) on ``name`` shortened to :data:`BOUND_S`.
    Deterministic for its seed (tested below), so run once per scenario for the module's comparisons."""
    if name not in _bounds:
        scenario = make_scenario(name, duration_s=BOUND_S)
        _bounds[name] = simulate(scenario, controller=MPCPreview(BOUND), record_trace=False).metrics
    return _bounds[name]


def _commands(rng: np.random.Generator, steps: int, n: int) -> np.ndarray:
    return np.exp(rng.uniform(np.log(300.0), np.log(20_000.0), size=(steps, n, 4)))


@pytest.mark.parametrize("delay_model", ["command", "thesis", "hydraulic"])
def test_clone_is_exact(delay_model: str) -> None:
    settings = RideSettings(damper_delay_s=0.003, valve_lag_s=0.004, delay_model=delay_model)
    inputs = make_scenario("trail_braking", duration_s=1.0).build(settings.params.wheelbase_m)
    plant = RideEngine(3, settings=settings)
    plant.load(0, inputs)
    rng = np.random.default_rng(1)
    for command in _commands(rng, 20, 3):
        plant.advance(command)
    plant.copy_slot(0, [1, 2])
    other = RideEngine(1, settings=settings)  # a fresh engine: its arrays grow to the snapshot's rows
    other.restore(0, plant.snapshot(0))
    for command in _commands(rng, 40, 1):
        plant.advance(np.repeat(command, 3, axis=0))
        other.advance(command)
    reference = plant.metrics(0)
    assert int(plant.state[0, dyn.S_STEP]) > 0 and reference["failure"] == ""
    for engine, slot in ((plant, 1), (plant, 2), (other, 0)):
        assert engine.metrics(slot) == reference
        assert np.array_equal(engine.state[slot], plant.state[0])
        assert np.array_equal(engine.delay_buf[slot], plant.delay_buf[0])
        assert np.array_equal(engine.wk_state[slot], plant.wk_state[0])


def test_restore_rejects_other_settings() -> None:
    a = RideEngine(1, damper_delay_s=0.003)
    b = RideEngine(1, damper_delay_s=0.0)
    a.load(0, make_scenario("random_road", duration_s=0.2).build(a.params.wheelbase_m))
    with pytest.raises(ValueError, match="delay_buf"):
        b.restore(0, a.snapshot(0))


def test_state_model_knows_the_road_behind_the_front_wheel_only() -> None:
    engine = RideEngine(1)
    engine.load(0, make_scenario("random_road", duration_s=1.0).build(engine.params.wheelbase_m))
    for _ in range(30):
        engine.advance()
    snap = engine.snapshot(0)
    model = state_model_snapshot(snap, engine.params.wheelbase_m)
    k0 = int(round((model.road_start_m - snap.road_start_m) / ROAD_DX_M))
    x = snap.state[dyn.S_X]
    assert model.road_start_m <= x - engine.params.wheelbase_m  # the rear's road is in the window
    assert np.array_equal(model.road[:-1], snap.road[k0:k0 + model.road.size - 1])
    assert model.road_start_m + (model.road.size - 2) * ROAD_DX_M <= x  # nothing ahead of the front
    assert np.allclose(model.series, model.series[0]) and model.series[0, 0] == snap.state[dyn.S_BRAKE]


def test_mpc_improves_on_its_initial_guess() -> None:
    controller = MPCPreview(SMALL)
    result = simulate(make_scenario("random_road", duration_s=0.5), controller=controller, record_trace=False)
    first, best = np.array(controller.history).T
    assert result.metrics["failure"] == ""
    assert np.all(best >= first)
    assert np.mean(best > first) > 0.5


@pytest.mark.parametrize("name", ["random_road", "braking", "trail_braking"])
def test_preview_bound_is_above_the_other_controllers(name: str) -> None:
    scenario = make_scenario(name, duration_s=BOUND_S)
    grip = {
        "passive_base": simulate(scenario, damping=BASE_DAMPING_N_S_PER_M, record_trace=False).metrics,
        "skyhook_1khz": simulate(scenario, controller=Skyhook(), control_hz=1000, record_trace=False).metrics,
        "groundhook_1khz": simulate(scenario, controller=Groundhook(), control_hz=1000, record_trace=False).metrics,
        "passive_optimum": passive_floor(scenario, RideSettings(), max_iterations=15).metrics,
        "mpc_preview": preview_bound(name),
    }
    value = {k: m["average_grip_index"] for k, m in grip.items()}
    assert grip["mpc_preview"]["failure"] == ""
    for other in ("passive_base", "skyhook_1khz", "groundhook_1khz", "passive_optimum"):
        assert value["mpc_preview"] > value[other], value


@pytest.mark.parametrize("delay_model", ["command", "thesis"])
def test_preview_follows_its_whole_episode_prediction_and_never_falls_below_its_floor(delay_model: str) -> None:
    settings = RideSettings(damper_delay_s=0.003, delay_model=delay_model)
    scenario = make_scenario("braking", duration_s=0.4)  # 40 decisions, the plan improved at most of them
    controller = MPCPreview(SMALL)
    result = simulate(scenario, controller=controller, settings=settings, record_trace=False).metrics
    scores = np.array(controller.incumbent_scores)
    assert np.all(np.diff(scores) >= -1e-9 * scores[:-1])  # the plan followed only ever improves
    assert result["average_grip_index"] == pytest.approx(scores[-1], rel=1e-9)  # the model is exact
    assert result["average_grip_index"] >= controller.floor.index * (1 - 1e-9)
    plain = MPCPreview(SMALL.replace(verify=0))  # no verification at any decision: 20 of them show it
    simulate(make_scenario("braking", duration_s=0.2), controller=plain, settings=settings, record_trace=False)
    assert plain.incumbent_scores == [] and len(plain.history) == 20


def test_mpc_is_deterministic_for_a_seed() -> None:
    scenario = make_scenario("braking", duration_s=0.3)

    def run(seed: int) -> dict:
        return simulate(scenario, controller=MPCState(SMALL.replace(seed=seed)), record_trace=False).metrics

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_mpc_needs_the_plant_and_a_dividing_rate() -> None:
    controller = MPCPreview(SMALL)
    with pytest.raises(ValueError, match="plant"):
        controller.act(np.zeros(16, dtype=np.float32))
    with pytest.raises(ValueError, match="control_hz"):
        simulate(make_scenario("random_road", duration_s=0.1), controller=MPCPreview(SMALL.replace(control_hz=300)),
                 control_hz=1000, record_trace=False)
    with pytest.raises(ValueError, match="samples"):
        MPCSettings(samples=1)
    with pytest.raises(ValueError, match="mpc_preview only"):
        MPCState(SMALL.replace(base_policy="passive_floor"))


def test_rollout_scores_rank_failures_last() -> None:
    engine = RideEngine(2)
    inputs = make_scenario("random_road", duration_s=0.2).build(engine.params.wheelbase_m)
    engine.load(0, inputs)
    engine.load(1, inputs)
    engine.advance()
    engine.status[1] = 2
    score = rollout_scores(engine)
    assert score[0] == pytest.approx(engine.metrics(0)["average_grip_index"], rel=1e-12)
    assert score[1] < 0 < score[0]


def test_mpcs_are_registered_as_bounds_only() -> None:
    for name in ("mpc_preview", "mpc_state"):
        entry = CONTROLLERS[name]
        assert entry.feedback and not entry.stateless and entry.groups == ("bounds",)
        assert name not in controller_names("benchmark") and name in controller_names("bounds")
        assert make_controller(name).name == name


def test_preview_bound_is_above_every_benchmark_controller() -> None:
    """Every controller of the default benchmark (feedback laws at 1 kHz, tables, one shipped PPO
    policy at its own rate) on one short scenario at 0 ms."""
    scenario = make_scenario("random_road", duration_s=BOUND_S)
    bound = preview_bound("random_road")
    assert bound["failure"] == ""
    for name in controller_names("benchmark"):
        entry = CONTROLLERS[name]
        folder = None
        if entry.policies is not None:
            if name != "ppo_0ms":
                continue
            folder = str(sorted(POLICY_DIR.glob(entry.policies))[0])
        controller = make_controller(name, RunSettings(control_hz=100, policy=folder))
        hz = 1000 if entry.feedback and entry.policies is None else None
        m = simulate(scenario, controller=controller, control_hz=hz, record_trace=False).metrics
        assert bound["average_grip_index"] > m["average_grip_index"], name
