"""The tyre's grip physics of the capacity measure (docs/MODEL.md section 3): the load relaxed in
travelled distance, the load-sensitive friction, and that neither moves the bike."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ridegym import VehicleParams, simulate
from ridegym.physics import dynamics as dyn
from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M, RideEngine
from ridegym.physics.metrics import CAPACITY_NAMES
from ridegym.physics.scenarios import Scenario, make_scenario, shared_inputs
from ridegym.physics.settings import RideSettings

FLAT = Scenario(name="flat", duration_s=0.3, speed_mps=20.0)
ROUGH = make_scenario("random_road", road_seed=3, duration_s=0.5, name="rough")
CAPACITY = RideSettings(grip_measure="capacity")


def test_relaxed_load_after_a_load_step_follows_the_exponential_in_distance():
    """A tyre that takes up its load at t = 0 (relaxed load 0) on a flat road at constant speed:
    the relaxed load is ``W (1 - exp(-x / sigma))`` after ``x`` of travel, at every substep."""
    sigma = 0.2
    params = VehicleParams(tyre_relaxation_length_m=sigma)
    engine = RideEngine(1, settings=CAPACITY.replace(params=params))
    engine.load(0, shared_inputs(FLAT, params.wheelbase_m))
    engine.state[0, dyn.S_RELF] = engine.state[0, dyn.S_RELR] = 0.0
    for _ in range(300):  # 0.03 s, 0.6 m: three relaxation lengths
        engine.advance(BASE_DAMPING_N_S_PER_M[None, :], substeps=1)
        x = engine.state[0, dyn.S_X]
        lag = 1.0 - math.exp(-x / sigma)
        assert engine.state[0, dyn.S_RELF] == pytest.approx(params.front_static_tyre_load_n * lag, rel=1e-9)
        assert engine.state[0, dyn.S_RELR] == pytest.approx(params.rear_static_tyre_load_n * lag, rel=1e-9)
    assert engine.state[0, dyn.S_X] == pytest.approx(0.6, rel=1e-9)


def test_relaxation_factor_is_the_lag_in_distance():
    assert dyn.relaxation_factor(20.0, 1e-4, 0.2) == pytest.approx(1.0 - math.exp(-0.01), rel=1e-12)
    assert dyn.relaxation_factor(20.0, 1e-4, 0.0) == 1.0  # the point contact
    assert dyn.relaxation_factor(0.0, 1e-4, 0.2) == 0.0  # no rolling, no relaxation


def _capacity_of_trace(trace, params: VehicleParams) -> tuple[float, float]:
    """Mean capacity ratio of each wheel from the trace's contact forces, by the law written out."""
    out = []
    for column, static in (("front_tyre_force_n", params.front_static_tyre_load_n),
                           ("rear_tyre_force_n", params.rear_static_tyre_load_n)):
        f = trace[column].to_numpy()
        mu = np.maximum(1.0 + params.tyre_friction_load_sensitivity * (f - static) / static, dyn.MU_FLOOR_FRACTION)
        out.append(float(np.mean(mu * f / static)))
    return out[0], out[1]


def test_the_lag_tends_to_the_point_contact_as_sigma_goes_to_zero():
    point = VehicleParams(tyre_relaxation_length_m=0.0)
    run = simulate(ROUGH, damping=BASE_DAMPING_N_S_PER_M, settings=CAPACITY.replace(params=point))
    front, rear = _capacity_of_trace(run.trace, point)
    assert run.metrics["front_grip_capacity"] == pytest.approx(front, rel=1e-12)
    assert run.metrics["rear_grip_capacity"] == pytest.approx(rear, rel=1e-12)
    gaps = []
    for sigma in (0.2, 0.02, 0.002, 0.0002):
        m = simulate(ROUGH, damping=BASE_DAMPING_N_S_PER_M, record_trace=False,
                     settings=CAPACITY.replace(params=VehicleParams(tyre_relaxation_length_m=sigma))).metrics
        gaps.append(abs(m["front_grip_capacity_worst_1pct"] - run.metrics["front_grip_capacity_worst_1pct"])
                    + abs(m["average_grip_capacity"] - run.metrics["average_grip_capacity"]))
    assert gaps[0] > 0.01  # 0.2 m of relaxation changes the measure
    assert all(b <= a for a, b in zip(gaps, gaps[1:])) and gaps[-1] < 1e-3 * gaps[0]


def test_friction_law_values():
    w = 1000.0
    assert dyn.friction_ratio(w, w, -0.1) == 1.0
    assert dyn.friction_ratio(1.5 * w, w, -0.1) == pytest.approx(0.95, rel=1e-12)
    assert dyn.friction_ratio(0.5 * w, w, -0.1) == pytest.approx(1.05, rel=1e-12)
    assert dyn.friction_ratio(20.0 * w, w, -0.1) == dyn.MU_FLOOR_FRACTION  # clipped, stays positive
    assert dyn.friction_ratio(1.5 * w, w, 0.0) == 1.0  # constant friction
    assert dyn.capacity_ratio(w, w, -0.1) == pytest.approx(1.0, rel=1e-15)
    # mu falls with load: twice the load carries less than twice the capacity
    assert dyn.capacity_ratio(2.0 * w, w, -0.1) == pytest.approx(2.0 * 0.9, rel=1e-12)
    assert dyn.capacity_ratio(0.0, w, -0.1) == 0.0


def test_capacity_is_one_at_the_static_load_on_a_smooth_road():
    m = simulate(FLAT, damping=BASE_DAMPING_N_S_PER_M, settings=CAPACITY, record_trace=False).metrics
    for name in ("front_grip_capacity", "rear_grip_capacity", "average_grip_capacity"):
        assert m[name] == pytest.approx(1.0, abs=1e-9), name
    for name in ("front_grip_capacity_worst_1pct", "rear_grip_capacity_worst_1pct"):
        assert abs(m[name] - 1.0) <= dyn.CAP_BIN_WIDTH, name


def test_the_tyre_grip_parameters_never_move_the_bike():
    """The capacity measure and its tyre parameters leave the motion and the thesis's figures
    unchanged bit for bit (they feed the measure alone)."""
    thesis = simulate(ROUGH, damping=BASE_DAMPING_N_S_PER_M)
    other = VehicleParams(tyre_relaxation_length_m=0.05, tyre_friction_load_sensitivity=-0.3)
    for settings in (CAPACITY, RideSettings(params=other), CAPACITY.replace(params=other)):
        run = simulate(ROUGH, damping=BASE_DAMPING_N_S_PER_M, settings=settings)
        assert run.trace.equals(thesis.trace)
        same = [k for k in thesis.metrics if k != "score"]  # the score is the measure's
        assert {k: run.metrics[k] for k in same} == {k: thesis.metrics[k] for k in same}
    assert set(CAPACITY_NAMES).isdisjoint(thesis.metrics) and "grip_measure" not in thesis.metrics


def test_relaxed_loads_start_at_the_starts_loads():
    """A start under the brake: the relaxed loads begin at the start's contact forces (the
    tyres have rolled at them), not at the unbraked static loads."""
    braked = Scenario(name="braked", duration_s=0.1, brake_points=((0.0, 8.0), (0.1, 8.0)))
    engine = RideEngine(1, settings=CAPACITY)
    engine.load(0, shared_inputs(braked, engine.params.wheelbase_m))
    transfer = 8.0 * engine.params.brake_load_transfer_per_bar_n
    assert engine.state[0, dyn.S_RELF] == pytest.approx(engine.params.front_static_tyre_load_n + transfer, rel=1e-9)
    assert engine.state[0, dyn.S_RELR] == pytest.approx(engine.params.rear_static_tyre_load_n - transfer, rel=1e-9)


@pytest.mark.parametrize("field, value", [("tyre_relaxation_length_m", -0.1), ("tyre_relaxation_length_m", 3.0),
                                          ("tyre_relaxation_length_m", "0.2"),
                                          ("tyre_friction_load_sensitivity", 0.1),
                                          ("tyre_friction_load_sensitivity", -0.8),
                                          ("tyre_friction_load_sensitivity", math.nan)])
def test_tyre_grip_parameters_are_validated(field, value):
    with pytest.raises(ValueError, match=field):
        VehicleParams(**{field: value})
