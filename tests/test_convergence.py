"""Time-step convergence (docs/MODEL.md section 13, check 8): halving the physics step moves the indexes < 0.5 %."""

import pytest

import ridegym

BASE = [2500.0, 3000.0, 2500.0, 3000.0]
INDEXES = ("front_grip_index", "rear_grip_index", "average_grip_index", "heave_comfort_index",
           "pitch_comfort_index", "rms_heave_accel_mps2", "rms_pitch_accel_degps2")


@pytest.mark.parametrize("scenario", ["random_road", "step"])
def test_indexes_converge_from_10_to_20_khz(scenario):
    coarse = ridegym.simulate(scenario, damping=BASE, physics_hz=10_000, record_trace=False).metrics
    fine = ridegym.simulate(scenario, damping=BASE, physics_hz=20_000, record_trace=False).metrics
    assert coarse["failure"] == "" and fine["failure"] == ""
    assert coarse["duration_s"] == pytest.approx(5.0) and fine["duration_s"] == pytest.approx(5.0)
    for name in INDEXES:
        assert fine[name] == pytest.approx(coarse[name], rel=5e-3), name
    # the indexes are not trivially constant: the scenario excites the bike
    assert coarse["front_grip_index"] < 10.0 and coarse["rms_heave_accel_mps2"] > 0.5
