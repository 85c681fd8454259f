"""Thesis indexes (sections 4.6.1-4.6.3): formulas on known signals, and the kernel's running
sums against the same indexes recomputed from the physics-rate trace."""

import math

import numpy as np
import pytest

import ridegym
from ridegym.physics import metrics
from ridegym.physics.metrics import GRIP_FIELDS, METRIC_NAMES, metrics_from_trace
from ridegym.physics.params import VehicleParams

BASE = [2500.0, 3000.0, 2500.0, 3000.0]


def test_rms_about_mean_of_a_sine():
    t = np.arange(10_000) / 10_000.0  # 5 whole periods of 5 Hz
    force = 1000.0 + 300.0 * np.sin(2 * math.pi * 5.0 * t)
    assert metrics.rms_about_mean(force) == pytest.approx(300.0 / math.sqrt(2.0), rel=1e-12)


def test_grip_index_of_a_sine():
    t = np.arange(10_000) / 10_000.0
    force = 1000.0 + 300.0 * np.sin(2 * math.pi * 5.0 * t)
    # grip = 1 / (RMS / 1000) = 1000 / 212.13 = 4.714
    grip = metrics.grip_index(metrics.rms_about_mean(force))
    assert grip == pytest.approx(1000.0 / (300.0 / math.sqrt(2.0)), rel=1e-12)
    assert grip == pytest.approx(4.7140452, rel=1e-7)


def test_rms_ignores_the_mean_and_grip_is_finite_at_rest():
    x = np.array([1.0, 3.0, 1.0, 3.0])
    assert metrics.rms_about_mean(x) == pytest.approx(1.0, rel=1e-12)
    assert metrics.rms_about_mean(x + 1e4) == pytest.approx(1.0, rel=1e-9)
    assert math.isfinite(metrics.grip_index(metrics.rms_about_mean(np.full(5, 900.0))))


@pytest.mark.parametrize(("rms", "expected"), [(2.0, 4.5), (0.5, 3.0), (100.0, 4.99), (1.0, 4.0)])
def test_comfort_index_is_5_minus_inverse_rms(rms, expected):
    assert metrics.comfort_index(rms) == pytest.approx(expected, rel=1e-12)


def _check_trace_metrics(result, params=None, dt=1e-4):
    recomputed = metrics_from_trace(result.trace, params or VehicleParams(), dt)
    for name in METRIC_NAMES:
        reported = result.metrics[name]
        if result.metrics["failed"] and name in GRIP_FIELDS:  # a failed run's grip scores 0; its raw figure kept
            assert reported == 0.0, name
            reported = result.metrics[name + "_before_failure"]
        assert recomputed[name] == pytest.approx(reported, rel=1e-9, abs=1e-12), name
    return recomputed


@pytest.mark.parametrize("scenario", ["random_road", "braking"])
def test_indexes_from_running_sums_equal_indexes_from_trace(scenario):
    result = ridegym.simulate(scenario, damping=BASE)
    assert result.metrics["failure"] == ""
    m = _check_trace_metrics(result)
    tr = result.trace
    # and the trace indexes are the thesis formulas on the trace columns
    ff = tr["front_tyre_force_n"].to_numpy()
    fr = tr["rear_tyre_force_n"].to_numpy()
    rms_f = math.sqrt(np.mean((ff - ff.mean()) ** 2))
    rms_r = math.sqrt(np.mean((fr - fr.mean()) ** 2))
    assert m["front_grip_index"] == pytest.approx(1.0 / (rms_f / 1000.0), rel=1e-12)
    assert m["rear_grip_index"] == pytest.approx(1.0 / (rms_r / 1000.0), rel=1e-12)
    assert m["average_grip_index"] == pytest.approx(0.5 * (1000.0 / rms_f + 1000.0 / rms_r), rel=1e-12)
    az = tr["heave_accel_mps2"].to_numpy()
    assert m["heave_comfort_index"] == pytest.approx(5.0 - 1.0 / np.std(az), rel=1e-12)
    ap = tr["pitch_accel_degps2"].to_numpy()
    assert m["pitch_comfort_index"] == pytest.approx(5.0 - 1.0 / np.std(ap), rel=1e-12)
    assert m["front_rms_dynamic_load_ratio"] == pytest.approx(rms_f / 1073.4942857142857, rel=1e-9)
    duration = {"random_road": 5.0, "braking": 3.5}[scenario]
    assert result.metrics["duration_s"] == pytest.approx(duration, rel=1e-12)
    assert len(tr) == int(round(duration * 10_000))


def test_pitch_accel_is_reported_in_degrees():
    result = ridegym.simulate(ridegym.make_scenario("random_road", duration_s=0.5), damping=BASE)
    tr = result.trace
    # pitch acceleration from the pitch trace by second differences, in deg/s^2
    th = tr["pitch_rad"].to_numpy()
    second = np.diff(th, 2) / 1e-4**2  # semi-implicit Euler: th[k+2] - 2 th[k+1] + th[k] = dt^2 a[k+1]
    np.testing.assert_allclose(np.degrees(second), tr["pitch_accel_degps2"].to_numpy()[1:-1], rtol=1e-5, atol=1e-3)


def test_indexes_from_trace_when_an_episode_fails():
    """Stiff damping behind a 12 ms transport delay feeds the wheel hop until the run stops early;
    the metrics must still describe exactly the samples the trace holds."""
    result = ridegym.simulate("random_road", damping=[30_000.0] * 4, damper_delay_s=0.012, delay_model="thesis")
    assert result.metrics["failure"] in ("velocity runaway", "suspension travel runaway",
                                         "front wheel airborne too long", "rear wheel airborne too long")
    assert result.metrics["duration_s"] < 5.0
    _check_trace_metrics(result)
