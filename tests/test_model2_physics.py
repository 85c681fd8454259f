"""Model 2 physics: delay models, seated springs, equilibrium at any start, pro-dive, fork travel.

docs/MODEL.md sections 2, 10 and 11.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import ridegym
from ridegym.physics import dynamics as dyn
from ridegym.physics.engine import RideEngine
from ridegym.physics.params import VehicleParams
from ridegym.physics.scenarios import Scenario

BASE = np.array([2500.0, 3000.0, 2500.0, 3000.0])
POS = ["heave_m", "pitch_rad", "front_wheel_m", "rear_wheel_m"]


def _held_inputs(p: VehicleParams, duration_s: float, brake_bar: float, bank_deg: float):
    """A flat road with brake and bank held from t = 0 (the programmes cannot start non-zero)."""
    inputs = Scenario(name="held", duration_s=duration_s).build(p.wheelbase_m)
    series = inputs.series.copy()
    series[:, 0] = brake_bar
    series[:, 1] = math.radians(bank_deg)
    return dataclasses.replace(inputs, series=series)


def _run(p, inputs, damping, n_sub, **settings):
    engine = RideEngine(1, p, trace_steps=n_sub, **settings)
    engine.load(0, inputs, damping)
    engine.advance(damping[None, :], substeps=n_sub)
    return engine, engine.trace_frame(0)


@pytest.mark.parametrize("scenario", ["random_road", "braking", "trail_braking", "road_step"])
def test_command_delay_with_constant_damping_equals_no_delay(scenario):
    a = ridegym.simulate(scenario, damping=BASE)
    b = ridegym.simulate(scenario, damping=BASE, damper_delay_s=0.003, delay_model="command")
    assert a.metrics == b.metrics
    np.testing.assert_array_equal(a.trace.to_numpy(), b.trace.to_numpy())


@pytest.mark.parametrize("delay_s", [0.003, 0.012])
def test_command_delay_never_injects_energy(delay_s):
    """A damper with the command delay is passive: its power c(t - tau) v(t) v(t) <= 0 (force
    opposing the relative motion) at every substep, even when its command switches."""
    from ridegym.controllers.semi_active import Skyhook  # a switching controller exercises the delay line

    result = ridegym.simulate("road_step", controller=Skyhook(), damper_delay_s=delay_s, delay_model="command",
                              control_hz=1000)
    tr = result.trace
    for corner in ("front", "rear"):
        power = tr[f"{corner}_damper_force_n"].to_numpy() * tr[f"{corner}_travel_rate_mps"].to_numpy()
        assert power.min() >= 0.0  # damper force along the travel rate: it resists, never drives
    # the thesis's form, with the same controller and delay, does feed energy in
    tr = ridegym.simulate("road_step", controller=Skyhook(), damper_delay_s=delay_s, delay_model="thesis",
                          control_hz=1000).trace
    power = tr["front_damper_force_n"].to_numpy() * tr["front_travel_rate_mps"].to_numpy()
    assert power.min() < 0.0


def test_thesis_delay_runs_away_where_command_delay_does_not():
    stiff = np.array([2500.0, 3000.0, 8000.0, 8000.0])  # rear above the thesis form's critical damping
    thesis = ridegym.simulate("random_road", damping=stiff, damper_delay_s=0.003, delay_model="thesis",
                              record_trace=False)
    command = ridegym.simulate("random_road", damping=stiff, damper_delay_s=0.003, delay_model="command",
                               record_trace=False)
    assert thesis.metrics["failure"] != ""
    assert command.metrics["failure"] == ""


def test_hydraulic_lag_relaxes_the_force_towards_c_v():
    tr = ridegym.simulate("step", damping=BASE, damper_delay_s=0.003, delay_model="hydraulic").trace
    rate = tr["front_travel_rate_mps"].to_numpy()
    force = tr["front_damper_force_n"].to_numpy()
    target = np.where(rate > 0, BASE[0], BASE[1]) * rate
    # a first-order lag: the force trails its target and never exceeds its largest excursion
    assert np.max(np.abs(force)) <= np.max(np.abs(target)) + 1e-9
    assert np.max(np.abs(force - target)) > 1.0


def test_seated_springs_never_pull_and_thesis_springs_do():
    for spring_model, pulls in (("seated", False), ("thesis", True)):
        p = VehicleParams(spring_model=spring_model)
        tr = ridegym.simulate(ridegym.make_scenario("step", step_rise_time_s=0.04), damping=[3000.0] * 4,
                              params=p).trace
        lowest = min(tr["front_spring_force_n"].min(), tr["rear_spring_force_n"].min())
        assert (lowest < 0.0) == pulls


@pytest.mark.parametrize("spring_model", ["seated", "thesis"])
@pytest.mark.parametrize("preset", ["thesis", "knock_hill_2013"])
def test_start_braked_and_banked_is_in_equilibrium(spring_model, preset):
    """8 bar and 30 deg held from t = 0 on a flat road: nothing moves."""
    p = VehicleParams.preset(preset, spring_model=spring_model)
    n = 10_000
    engine, tr = _run(p, _held_inputs(p, 1.0, 8.0, 30.0), BASE, n)
    assert engine.status[0] == 0
    q0 = tr[POS].to_numpy()[0]
    assert np.abs(tr[POS].to_numpy() - q0).max() < 1e-9
    assert np.abs(tr["heave_accel_mps2"]).max() < 1e-6
    # the brake moves load to the front: F_bf h / L (Eq 4-48, 4-49), on top of the banked weight
    transfer = 8.0 * p.brake_load_transfer_per_bar_n
    front = tr["front_tyre_force_n"].to_numpy()
    np.testing.assert_allclose(front, p.front_static_tyre_load_n + transfer, rtol=1e-6)


def test_braked_start_moved_the_suspension_before():
    """The old start (equilibrium without the brake) is off by millimetres at 8 bar."""
    p = VehicleParams()
    q_brake = dyn.static_offsets(p, brake_bar=8.0)
    travel_front = q_brake[2] - q_brake[0] - p.cog_to_front_axle_m * q_brake[1]
    assert travel_front > 0.003  # dive of several mm that the old start left to happen


def test_static_offsets_exact_zero_and_linear_solution_kept():
    p = VehicleParams()
    assert np.array_equal(dyn.static_offsets(p), np.zeros(4))
    q = dyn.static_offsets(p, math.radians(20.0), 0.01, -0.02)
    np.testing.assert_allclose(dyn.static_residual(q, dyn.pack_params(p), 0.0, math.cos(math.radians(20.0)),
                                                   0.01, -0.02), 0.0, atol=1e-6)


def test_static_solution_where_a_spring_would_pull():
    """Heavy braking with a rear spring of little sag: the linear answer would have it pull; the
    seated spring leaves its seat and the top-out holds the wheel instead."""
    p = VehicleParams(cog_height_m=1.1)  # 14 bar moves 764 N off the rear: more than its 672 N spring load
    q = dyn.static_offsets(p, brake_bar=14.0)
    r = dyn.static_residual(q, dyn.pack_params(p), 14.0, 1.0, 0.0, 0.0)
    assert np.max(np.abs(r)) < 1e-3
    travel_r = q[3] - q[0] + p.cog_to_rear_axle_m * q[1]
    assert p.rear_spring_n_per_m * (p.rear_sag_m + travel_r) < 0.0  # a linear spring would pull here
    assert travel_r < -p.rear_topout_m  # the top-out carries the wheel


def test_preload_places_the_top_out():
    p = VehicleParams(front_spring_preload_m=0.005)
    assert math.isclose(p.front_topout_m, p.front_sag_m - 0.005)
    assert math.isclose(p.front_preload_at_topout_m, 0.005)
    with pytest.raises(ValueError, match="front_spring_preload_m"):
        VehicleParams(front_spring_preload_m=1.0)
    with pytest.raises(ValueError, match="not both"):
        VehicleParams(front_spring_preload_m=0.005, front_rebound_limit_m=0.02)
    with pytest.raises(ValueError, match="spring_model"):
        VehicleParams(spring_model="rubber")


def test_fork_travel_is_measured_along_the_fork_from_full_extension():
    p = VehicleParams()
    tr = ridegym.simulate("braking", damping=BASE, params=p).trace
    expected = (p.front_topout_m + tr["front_travel_m"]) / math.cos(math.radians(p.caster_angle_deg))
    np.testing.assert_allclose(tr["front_fork_travel_m"], expected, rtol=1e-12)


def test_pro_dive_deepens_the_dive_by_f_tan_caster():
    base = VehicleParams()
    pro = VehicleParams(brake_pro_dive=True)
    d0 = dyn.static_offsets(base, brake_bar=12.0)
    d1 = dyn.static_offsets(pro, brake_bar=12.0)
    travel = [q[2] - q[0] - base.cog_to_front_axle_m * q[1] for q in (d0, d1)]
    extra_force = 12.0 * base.brake_force_per_bar_n * math.tan(math.radians(24.0))
    # the extra spring compression carries the pro-dive force (the tyre load is unchanged)
    np.testing.assert_allclose((travel[1] - travel[0]) * base.front_spring_n_per_m, extra_force, rtol=1e-6)


def test_knock_hill_preset_fork_travel_at_12_bar():
    """The preset's calibration: 105-110 mm of fork travel (thesis 4.5, Figure 4-42) at 12 bar."""
    from ridegym.agents.calibration import hold_fork_travel_m

    travel = hold_fork_travel_m(VehicleParams.preset("knock_hill_2013"), 12.0)
    assert 0.105 <= travel <= 0.110
    thesis = hold_fork_travel_m(VehicleParams.preset("thesis"), 12.0)
    assert thesis < 0.05  # the printed parameters: far from the logged bike


def test_delay_model_is_validated():
    with pytest.raises(ValueError, match="delay_model"):
        ridegym.simulate("step", damping=BASE, delay_model="magic")


def test_kernel_comfort_metric_equals_the_trace_recomputation():
    """The kernel's running ISO 2631-1 filter (1 ms box average, then Wk) gives what the same
    definition gives from the physics-rate trace."""
    from ridegym.physics.metrics import heave_wk_rms_from_trace

    result = ridegym.simulate("road_step", damping=BASE)
    kernel = result.metrics["heave_wk_rms_mps2"]
    again = heave_wk_rms_from_trace(result.trace["heave_accel_mps2"].to_numpy(), 1e-4)
    assert kernel > 0.1
    np.testing.assert_allclose(kernel, again, rtol=1e-9)


def test_enveloping_smooths_what_the_wheel_sees():
    point = ridegym.simulate("random_road", damping=BASE, params=VehicleParams())
    env = ridegym.simulate("random_road", damping=BASE, params=VehicleParams(tyre_contact="enveloping"))
    road_rate = lambda tr: np.std(np.diff(tr["road_front_m"].to_numpy()))  # noqa: E731
    assert road_rate(env.trace) < 0.8 * road_rate(point.trace)
    assert env.metrics["average_grip_index"] > point.metrics["average_grip_index"]


# grip indexes the kernel gave before model 2 (the thesis's linear springs and transport delay),
# at base damping, as float.hex: the thesis's forms, where selected, reproduce them to the last
# few bits (the step bit for bit; the random roads go through an FFT whose last bit differs
# between library releases, so those agree to 1e-12 relative, far below any physics change)
BEFORE_MODEL_2 = {
    ("random_road", 0.003): ("0x1.e7766863b2c49p+0", "0x1.548d57a82c751p+1"),
    ("braking", 0.003): ("0x1.d8d7a993e3458p+0", "0x1.4e13834363e47p+1"),
    ("trail_braking", 0.0): ("0x1.db8f2bd27fd4bp+0", "0x1.41da0dc1c5929p+1"),
    ("step", 0.003): ("0x1.9baf6851d4b52p+1", "0x1.92d761ee0986cp+2"),
}


@pytest.mark.parametrize(("scenario", "delay_s"), sorted(BEFORE_MODEL_2))
def test_thesis_forms_reproduce_the_results_before_model_2(scenario, delay_s):
    m = ridegym.simulate(scenario, damping=BASE, params=VehicleParams(spring_model="thesis"), damper_delay_s=delay_s,
                         delay_model="thesis", record_trace=False).metrics
    front, rear = BEFORE_MODEL_2[(scenario, delay_s)]
    assert m["front_grip_index"] == pytest.approx(float.fromhex(front), rel=1e-12, abs=0)
    assert m["rear_grip_index"] == pytest.approx(float.fromhex(rear), rel=1e-12, abs=0)
