"""The passive optimiser and the gain tuner: known optima, reproducibility, failure scoring."""

import itertools
import math

import numpy as np
import pytest
from ridegym.agents.optimise import (
    PASSIVE_BOUNDS_N_S_PER_M,
    maximise_batched,
    objective_score,
    optimise_passive,
    passive_batch_width,
    tune_gains,
    worst_if_nan,
)

from ridegym import make_scenario, simulate, simulate_batch
from ridegym.controllers.passive import PassiveController
from ridegym.physics.engine import RideEngine

# a small, fast case: 1 s of random road 2 at 2 kHz physics
SMALL = make_scenario("random_road", duration_s=1.0)
SMALL_HZ = 2_000


def quadratic(peak, scale):
    def f(x):
        return 3.0 - np.sum(((x - peak) / scale) ** 2, axis=1)
    return f


def test_maximise_batched_finds_a_known_interior_optimum():
    peak = np.array([0.3, -1.2, 2.0, 0.7])
    calls = []
    f = quadratic(peak, np.array([1.0, 2.0, 0.5, 1.5]))

    def evaluate(x):
        calls.append(x.shape[0])
        return f(x)

    x, value, info = maximise_batched(evaluate, np.full(4, -3.0), np.full(4, 3.0), n_screen=8)
    np.testing.assert_allclose(x, peak, atol=2e-3)
    assert value == pytest.approx(3.0, abs=1e-5)
    assert info["calls"] == len(calls) and set(calls[1:]) == {9}  # value + gradient batches of 2n + 1


def test_maximise_batched_stops_at_a_bound():
    f = quadratic(np.array([5.0, 0.0]), np.array([1.0, 1.0]))
    x, _, _ = maximise_batched(f, np.array([-1.0, -1.0]), np.array([1.0, 1.0]), n_screen=4)
    np.testing.assert_allclose(x, [1.0, 0.0], atol=1e-3)


def test_maximise_batched_is_deterministic():
    f = quadratic(np.array([0.1, 0.2, 0.3]), np.ones(3))
    a = maximise_batched(f, -np.ones(3), np.ones(3), n_screen=8, seed=4)
    b = maximise_batched(f, -np.ones(3), np.ones(3), n_screen=8, seed=4)
    assert a[0].tobytes() == b[0].tobytes() and a[1] == b[1]


def test_a_nan_value_never_wins_the_batch():
    """A point whose evaluation gives NaN (a run that produced no number) counts as the worst:
    it neither wins the batch's argmax nor hides the batch's best finite value."""
    seen = []

    def evaluate(x):
        values = np.where(x[:, 0] < 0.0, np.nan, 1.0 - (x[:, 0] - 0.5) ** 2)
        seen.append(values)
        return values

    x, value, _ = maximise_batched(evaluate, np.array([-1.0]), np.array([1.0]), starts=np.array([[-0.9]]),
                                   n_screen=8, local_starts=0)
    finite = np.concatenate(seen)
    assert np.isnan(finite[0]) and value == np.nanmax(finite) and x[0] >= 0.0
    assert worst_if_nan([np.nan, 1.0]).tolist() == [-np.inf, 1.0]


@pytest.fixture(scope="module")
def small_engine():
    return RideEngine(passive_batch_width(), physics_hz=SMALL_HZ, control_hz=SMALL_HZ)


@pytest.fixture(scope="module")
def small_optimum(small_engine):
    return optimise_passive(SMALL, "average", engine=small_engine)


def test_optimise_passive_beats_a_coarse_grid_and_is_a_local_optimum(small_optimum, small_engine):
    r = small_optimum
    assert r.metrics["failure"] == ""
    lo, hi = PASSIVE_BOUNDS_N_S_PER_M
    assert np.all(r.damping_n_s_per_m >= lo - 1e-9) and np.all(r.damping_n_s_per_m <= hi + 1e-9)
    grid = np.array(list(itertools.product([800.0, 2500.0, 8000.0], repeat=4)))
    best_grid = max(m["average_grip_index"] for k in range(0, len(grid), 9)
                    for m in simulate_batch(SMALL, grid[k:k + 9], engine=small_engine))
    assert r.index >= best_grid
    assert r.index > r.base_index
    # +-5 % on any one coefficient does not improve it (beyond the optimiser's tolerance)
    probes = []
    for i in range(4):
        for f in (0.95, 1.05):
            d = r.damping_n_s_per_m.copy()
            d[i] = np.clip(d[i] * f, lo, hi)
            probes.append(d)
    probe_index = [m["average_grip_index"] for m in simulate_batch(SMALL, np.array(probes[:8]), engine=small_engine)]
    assert max(probe_index) <= r.index + 1e-3 * r.index
    # the reported index is the simulated one
    again = simulate(SMALL, damping=r.damping_n_s_per_m, physics_hz=SMALL_HZ, record_trace=False).metrics
    assert again["average_grip_index"] == pytest.approx(r.index, rel=1e-12)


def test_optimise_passive_is_reproducible(small_optimum, small_engine):
    again = optimise_passive(SMALL, "average", engine=small_engine)
    assert again.damping_n_s_per_m.tobytes() == small_optimum.damping_n_s_per_m.tobytes()
    assert again.index == small_optimum.index and again.evaluations == small_optimum.evaluations
    fresh = optimise_passive(SMALL, "average", physics_hz=SMALL_HZ)  # its own engine: same answer
    assert fresh.damping_n_s_per_m.tobytes() == small_optimum.damping_n_s_per_m.tobytes()
    summary = small_optimum.to_dict()
    assert summary["time_s"] >= 0 and len(summary["damping_n_s_per_mm"]) == 4


def test_front_objective_maximises_front_grip(small_engine, small_optimum):
    front = optimise_passive(SMALL, "front", engine=small_engine)
    assert front.index == pytest.approx(front.metrics["front_grip_index"])
    assert front.index >= small_optimum.metrics["front_grip_index"] - 1e-9


def test_settings_are_checked(small_engine):
    with pytest.raises(ValueError, match="objective"):
        optimise_passive(SMALL, "comfort", engine=small_engine)
    with pytest.raises(ValueError, match="physics_hz"):
        optimise_passive(SMALL, engine=small_engine, physics_hz=10_000)
    with pytest.raises(ValueError, match="bounds"):
        optimise_passive(SMALL, engine=small_engine, bounds_n_s_per_m=(300.0, 100.0))


def test_failed_runs_score_below_completed_ones():
    done = {"failure": "", "duration_s": 5.0, "average_grip_index": 0.01}
    early = {"failure": "front wheel airborne too long", "duration_s": 4.9, "average_grip_index": 9.0}
    earlier = early | {"duration_s": 1.0}
    assert objective_score(done, "average", 5.0) > objective_score(early, "average", 5.0)
    assert objective_score(early, "average", 5.0) > objective_score(earlier, "average", 5.0)
    assert objective_score(early, "average", 5.0) < 0


def test_tune_gains_finds_a_known_one_parameter_optimum():
    """One coefficient c for all four dampers: the tuner's answer matches a dense scan."""
    scenario = make_scenario("random_road", duration_s=0.5)
    bounds = [(math.log(300.0), math.log(20_000.0))]

    def make(x):
        return PassiveController([math.exp(x[0])] * 4)

    result = tune_gains(make, bounds, scenario, "average", physics_hz=1_000, control_hz=100, popsize=6, maxiter=8)
    scan = np.exp(np.linspace(*bounds[0], 120))
    index = [m["average_grip_index"] for m in simulate_batch(scenario, np.repeat(scan[:, None], 4, axis=1),
                                                             physics_hz=1_000)]
    assert result.index >= max(index) - 2e-3 * max(index)
    assert abs(result.x[0] - math.log(scan[int(np.argmax(index))])) < 0.1
    again = tune_gains(make, bounds, scenario, "average", physics_hz=1_000, control_hz=100, popsize=6, maxiter=8)
    assert again.x.tobytes() == result.x.tobytes()


def test_free_dampers_keeps_the_others_fixed(small_engine):
    fixed = [1.0, 1.0, 5190.0, 5510.0]  # thesis Table 4-16 holds the rear at 5.190 / 5.510 N s/mm
    front = optimise_passive(SMALL, "front", engine=small_engine, free_dampers=(0, 1), fixed_n_s_per_m=fixed)
    assert front.damping_n_s_per_m[2:].tolist() == [5190.0, 5510.0]
    assert front.damping_n_s_per_m[0] != 1.0 and front.damping_n_s_per_m[1] != 1.0
    assert front.index >= front.base_index  # base_index: 2500 / 3000 on the free front damper
    with pytest.raises(ValueError, match="free_dampers"):
        optimise_passive(SMALL, engine=small_engine, free_dampers=(4,))
