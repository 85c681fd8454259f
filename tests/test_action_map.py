"""The action -> damping map is written once (a numba scalar function) and gives, bit for bit,
what the kernel's step gave before, for the numpy callers too.

(The former numpy map used numpy's array power, which may run on SIMD code and then differs
from the scalar ``pow`` of the kernel in the last bit, e.g. for 150 of 3001 points on an
AVX-512 machine; the reference here is the scalar formula the kernel uses.)"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

from ridegym.envs.episodes import EnvSettings, EpisodeBatch
from ridegym.physics.actions import DampingRange, action_to_damping, action_to_damping_scalar

RANGES = [DampingRange(), DampingRange(mapping="linear"), DampingRange(150.0, 42_000.0, "log"),
          DampingRange(333.3, 7_777.7, "linear")]
GRID = np.concatenate([np.linspace(-1.5, 1.5, 3001), [-np.inf, np.inf, -1.0, 1.0, 0.0, -0.0, 1e-300, -1e-300,
                                                      np.nextafter(1.0, 2.0), np.nextafter(-1.0, -2.0)]])


def reference_map(action: np.ndarray, damping_range: DampingRange) -> np.ndarray:
    """The kernel's formula (ridegym.physics.dynamics.control_step before the map moved out), in
    Python floats: clip, ``u = (a + 1) / 2``, ``lo * (hi / lo) ** u`` or ``lo + u (hi - lo)``."""
    lo, hi = damping_range.min_n_s_per_m, damping_range.max_n_s_per_m
    ratio = hi / lo
    out = []
    for a in np.asarray(action, dtype=np.float64).ravel().tolist():
        u = (min(max(a, -1.0), 1.0) + 1.0) * 0.5
        out.append(lo * ratio**u if damping_range.mapping == "log" else lo + u * (hi - lo))
    return np.array(out).reshape(np.shape(action))


@pytest.mark.parametrize("damping_range", RANGES, ids=lambda r: f"{r.mapping}-{r.min_n_s_per_m:g}")
def test_array_map_is_bit_identical_to_the_reference(damping_range):
    got = action_to_damping(GRID, damping_range)
    np.testing.assert_array_equal(got, reference_map(GRID, damping_range))
    lo, hi = damping_range.min_n_s_per_m, damping_range.max_n_s_per_m
    assert got.min() == lo and got.max() == hi  # clipped at both ends, exactly the bounds


@nb.njit
def _inlined(a, lo, hi, log_map, out):
    """As the kernel calls the map: inlined into another njit function, the range given at run
    time (compiled once for every range below)."""
    for k in range(a.size):
        out[k] = action_to_damping_scalar(a[k], lo, hi, log_map)


@pytest.mark.parametrize("damping_range", RANGES, ids=lambda r: f"{r.mapping}-{r.min_n_s_per_m:g}")
def test_scalar_map_from_python_and_numba_agree(damping_range):
    lo, hi, log_map = damping_range.min_n_s_per_m, damping_range.max_n_s_per_m, damping_range.mapping == "log"
    out = np.empty(GRID.size)
    _inlined(GRID, float(lo), float(hi), log_map, out)
    python = np.array([action_to_damping_scalar.py_func(float(a), lo, hi, log_map) for a in GRID])
    np.testing.assert_array_equal(out, reference_map(GRID, damping_range))
    np.testing.assert_array_equal(python, out)


@pytest.mark.parametrize("damping_range", RANGES[:2], ids=lambda r: r.mapping)
def test_kernel_step_maps_as_the_package(damping_range):
    # the damping the env's numba step writes from an action is the package's map, bit for bit
    actions = GRID[np.isfinite(GRID)][: 4 * 250].reshape(250, 4)
    batch = EpisodeBatch(actions.shape[0], EnvSettings(scenario="step", damping_range=damping_range))
    for i in range(batch.n):
        batch.reset_slot(i)
    batch.step(actions)
    np.testing.assert_array_equal(batch.engine.command, action_to_damping(actions, damping_range))


def test_shapes_and_nan():
    assert action_to_damping(np.zeros((3, 2, 4))).shape == (3, 2, 4)
    assert math.isclose(float(action_to_damping(0.0)), math.sqrt(200.0 * 30_000.0))
    assert np.ndim(action_to_damping(0.0)) == 0
    assert action_to_damping(np.zeros(4, dtype=np.float32)).dtype == np.float64
    with pytest.raises(ValueError, match="NaN"):
        action_to_damping([0.0, np.nan, 0.0, 0.0])
