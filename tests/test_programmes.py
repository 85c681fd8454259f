"""Programmes beyond one trapezoid: breakpoint fields (``brake_points``, ``bank_points``,
``speed_points``) of a Scenario and the constructors of ``ridegym.physics.programmes``."""

import math

import numpy as np
import pytest

import ridegym
from ridegym.physics.programmes import (
    brake_deceleration_mps2_per_bar,
    multi_phase_braking,
    panic_stop,
    pulsed_braking,
    slow_onset_braking,
    speed_under_braking,
)
from ridegym.physics.scenarios import INPUT_DT_S, Scenario, distance_travelled_m, make_scenario

BASE = [2500.0, 3000.0, 2500.0, 3000.0]
THESIS_TRAPEZOID = ((0.0, 0.0), (0.75, 12.0), (2.0, 12.0), (3.5, 0.0))


def _grid(series):
    return np.arange(series.shape[0]) * INPUT_DT_S


def test_breakpoints_are_linear_between_points_and_held_at_the_ends():
    scen = Scenario(duration_s=2.0, brake_points=((0.5, 4.0), (1.0, 8.0)), bank_points=((0.0, 0.0), (1.0, -30.0)),
                    speed_points=((0.0, 30.0), (2.0, 20.0)))
    series = scen.build(1.4).series
    t = _grid(series)
    np.testing.assert_allclose(series[:, 0], np.clip(4.0 + 8.0 * (t - 0.5), 4.0, 8.0), atol=1e-12)
    np.testing.assert_allclose(series[:, 1], np.radians(-30.0 * np.clip(t, 0.0, 1.0)), atol=1e-12)
    np.testing.assert_allclose(series[:, 2], np.maximum(30.0 - 5.0 * t, 20.0), atol=1e-12)
    np.testing.assert_allclose(scen.brake_pressure_bar(np.array([0.0, 0.75, 3.0])), [4.0, 6.0, 8.0])


def test_brake_points_override_the_trapezoid_and_reproduce_it():
    trapezoid = make_scenario("braking")
    pointed = make_scenario("braking", brake_points=THESIS_TRAPEZOID)
    assert pointed.brake_peak_bar == 12.0  # still there, not read
    np.testing.assert_allclose(pointed.build(1.4).series, trapezoid.build(1.4).series, atol=1e-12)
    a = ridegym.simulate(trapezoid, damping=BASE, record_trace=False).metrics
    b = ridegym.simulate(pointed, damping=BASE, record_trace=False).metrics
    for key, value in a.items():
        if isinstance(value, float):
            assert b[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    other = make_scenario("braking", brake_points=((0.0, 0.0), (0.2, 12.0), (3.5, 12.0)))
    assert other.build(1.4).series[:, 0].max() == pytest.approx(12.0)
    assert ridegym.simulate(other, damping=BASE, record_trace=False).metrics != a


def test_speed_points_size_the_road_by_the_integral():
    scen = make_scenario("random_road", duration_s=4.0, speed_points=((0.0, 30.0), (4.0, 15.0)))
    inputs = scen.build(1.4)
    assert distance_travelled_m(inputs.series[:, 2], INPUT_DT_S, 4.0) == pytest.approx(90.0, abs=1e-9)
    assert 91.0 <= inputs.road.end_m <= 92.5
    trace = ridegym.simulate(scen, damping=BASE).trace
    assert trace.speed_mps.iloc[0] == 30.0 and trace.speed_mps.iloc[-1] == pytest.approx(15.0, abs=1e-3)
    assert trace.speed_mps.sum() * 1e-4 == pytest.approx(90.0, abs=30.0 * 1e-4)


def test_constant_speed_roads_are_as_before():
    """speed x duration sizes a constant-speed road, bit for bit, and places the step."""
    from ridegym.physics.roads import iso8608_road, step_road

    scen = make_scenario("road_step", speed_mps=23.7, duration_s=3.3, step_time_s=0.7, step_rise_time_s=0.13)
    road = scen.build(1.4).road
    plain = iso8608_road("B", 2, -1.4 - 2.0, 23.7 * 3.3 + 2.0)
    step = step_road(0.1, 23.7 * 0.7, 23.7 * 0.13, plain.start_m, plain.end_m)
    assert road.start_m == plain.start_m and np.array_equal(road.heights_m, plain.heights_m + step.heights_m)


def test_constant_speed_distance_is_exact():
    v = np.full(5002, 23.7)
    assert distance_travelled_m(v, INPUT_DT_S, 5.0) == 23.7 * 5.0
    ramp = np.linspace(10.0, 20.0, 11)  # 10 -> 20 m/s over 10 samples of 1 s
    assert distance_travelled_m(ramp, 1.0, 10.0) == pytest.approx(150.0)
    assert distance_travelled_m(ramp, 1.0, 2.5) == pytest.approx(10.0 * 2.5 + 0.5 * 2.5**2)
    assert distance_travelled_m(ramp, 1.0, 12.0) == pytest.approx(150.0 + 40.0)  # the last speed held


def test_points_are_tuples_frozen_and_hashable():
    a = Scenario(brake_points=[[0, 0], [1, 5]], bank_points=[(0, 10)], speed_points=np.array([[0, 20], [1, 25]]))
    assert a.brake_points == ((0.0, 0.0), (1.0, 5.0)) and a.bank_points == ((0.0, 10.0),)
    assert a.speed_points == ((0.0, 20.0), (1.0, 25.0))
    b = Scenario(brake_points=((0.0, 0.0), (1.0, 5.0)), bank_points=((0.0, 10.0),), speed_points=((0, 20), (1, 25)))
    assert a == b and hash(a) == hash(b)
    assert a != b.replace(brake_points=((0.0, 0.0), (1.0, 6.0)))
    with pytest.raises(AttributeError):
        a.brake_points = None  # type: ignore[misc]


@pytest.mark.parametrize(
    ("field", "points", "message"),
    [
        ("brake_points", ((0.0, 0.0), (1.0, 5.0), (1.0, 6.0)), r"brake_points point 2: times must strictly increase"),
        ("brake_points", ((0.0, 0.0), (2.0, 5.0), (1.0, 6.0)), r"brake_points point 2: times must strictly increase"),
        ("brake_points", ((-0.1, 0.0), (1.0, 5.0)), r"brake_points point 0: time must be >= 0"),
        ("brake_points", ((0.0, 0.0), (1.0, 21.0)), r"brake_points point 1: value must be in \[0, 20\] bar"),
        ("brake_points", ((0.0, -1.0),), r"brake_points point 0: value must be in \[0, 20\] bar"),
        ("bank_points", ((0.0, 0.0), (1.0, 61.0)), r"bank_points point 1: value must be in \[-60, 60\] deg"),
        ("speed_points", ((0.0, 20.0), (1.0, 0.5)), r"speed_points point 1: value must be in \[1, 100\] m/s"),
        ("speed_points", ((0.0, 20.0), (math.nan, 30.0)), r"speed_points point 1 must be finite"),
        ("bank_points", (), "bank_points must hold at least one"),
        ("brake_points", ((0.0, 1.0, 2.0),), "brake_points must be a sequence of"),
        ("brake_points", ((0.0, "x"),), "brake_points must be a sequence of"),
        ("brake_points", 5.0, "brake_points must be a sequence of"),
    ],
)
def test_bad_points_name_the_field(field, points, message):
    with pytest.raises(ValueError, match=message):
        Scenario(name="bad", **{field: points})


# ------------------------------------------------------------------------------ constructors
def test_pulsed_braking_is_abs_like():
    scen = pulsed_braking(peak_bar=12.0, low_bar=3.0, pulse_hz=5.0, duty=0.5, start_s=0.2, braking_s=2.0)
    assert isinstance(scen, Scenario) and scen.name == "pulsed_braking" and scen.road_seed == 2
    series = scen.build(1.4).series
    t, p = _grid(series), series[:, 0]
    assert np.all(p[t < 0.2] == 0.0) and p.max() == pytest.approx(12.0)
    assert np.all(p[(t > 0.25) & (t < 2.08)] >= 3.0 - 1e-9)  # never released between pulses
    high = p > 7.5
    rises = np.flatnonzero(high[1:] & ~high[:-1])
    assert len(rises) == 10  # 5 Hz for 2 s
    np.testing.assert_allclose(np.diff(t[rises]), 0.2, atol=2 * INPUT_DT_S)
    assert np.all(p[t > 2.1 + 1e-9] == 0.0) and p[np.searchsorted(t, 2.08)] == pytest.approx(12.0)  # then released
    result = ridegym.simulate(scen, damping=BASE)
    assert result.metrics["failure"] == ""
    assert result.trace.brake_pressure_bar.max() == pytest.approx(12.0)
    with pytest.raises(ValueError, match="edge_s"):
        pulsed_braking(pulse_hz=30.0, edge_s=0.02)
    with pytest.raises(ValueError, match="low_bar"):
        pulsed_braking(peak_bar=5.0, low_bar=6.0)
    with pytest.raises(ValueError, match="duty"):
        pulsed_braking(duty=1.0)
    with pytest.raises(ValueError, match="shorter than one pulse period"):
        pulsed_braking(pulse_hz=2.0, braking_s=0.3)


def test_panic_stop_and_slow_onset():
    panic = panic_stop(peak_bar=14.0, start_s=0.5)
    assert panic.brake_points[:2] == ((0.5, 0.0), (0.6, 14.0))  # 0.1 s onset
    slow = slow_onset_braking(peak_bar=10.0, onset_s=2.0, start_s=0.2, duration_s=6.0)
    assert slow.brake_points[:2] == ((0.2, 0.0), (2.2, 10.0)) and slow.duration_s == 6.0
    rate = lambda s: np.max(np.diff(s.build(1.4).series[:, 0])) / INPUT_DT_S  # noqa: E731
    assert rate(panic) == pytest.approx(140.0, rel=1e-6) and rate(slow) == pytest.approx(5.0, rel=1e-6)
    assert panic_stop(base=make_scenario("step")).road_class is None  # any base scenario
    with pytest.raises(ValueError, match="onset_s must be > 0"):
        panic_stop(onset_s=0.0)
    with pytest.raises(ValueError, match=r"brake_points point 1: value must be in \[0, 20\] bar"):
        panic_stop(peak_bar=25.0)


def test_several_phases():
    scen = multi_phase_braking(((0.5, 6.0), (1.0, 12.0), (0.5, 2.0)), edge_s=0.1, start_s=0.2)
    np.testing.assert_allclose(scen.brake_points, ((0.2, 0.0), (0.3, 6.0), (0.8, 6.0), (0.9, 12.0), (1.9, 12.0),
                                                   (2.0, 2.0), (2.5, 2.0), (2.6, 0.0)), atol=1e-12)
    np.testing.assert_allclose(scen.brake_pressure_bar(np.array([0.55, 1.4, 2.2, 3.0])), [6.0, 12.0, 2.0, 0.0])
    with pytest.raises(ValueError, match=r"phases\[1\]: hold_s"):
        multi_phase_braking(((0.5, 6.0), (-1.0, 12.0)))


def test_the_speed_falls_under_braking():
    k = brake_deceleration_mps2_per_bar()
    assert k == pytest.approx(ridegym.VehicleParams().brake_force_per_bar_n / ridegym.VehicleParams().total_mass_kg)
    scen = panic_stop(peak_bar=12.0, onset_s=0.1, hold_s=2.0, release_s=0.3, start_s=0.5, speed_mps=30.0,
                      duration_s=3.5, deceleration_mps2_per_bar=k)
    # integral of the pressure: 0.05 + 2.0 + 0.15 = 2.2 s at 12 bar
    lost = k * 12.0 * (0.05 + 2.0 + 0.15)
    v = scen.speed_at_mps(np.array([0.0, 0.5, 3.5]))
    np.testing.assert_allclose(v, [30.0, 30.0, 30.0 - lost], atol=1e-9)
    assert np.all(np.diff(np.asarray(scen.speed_points)[:, 1]) <= 0.0)
    trace = ridegym.simulate(scen, damping=BASE).trace
    assert trace.speed_mps.iloc[-1] == pytest.approx(30.0 - lost, abs=1e-3)
    floored = speed_under_braking(((0.0, 20.0),), 5.0, 1.0, 2.0)
    assert floored[-1][1] == 1.0 and min(v for _, v in floored) == 1.0
    with pytest.raises(ValueError, match="deceleration_mps2_per_bar"):
        speed_under_braking(((0.0, 1.0),), 20.0, -1.0, 1.0)
