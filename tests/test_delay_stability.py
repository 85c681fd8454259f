"""Quarter-car root analysis of the thesis's damper delay (ridegym.agents.delay_stability)."""

import inspect
import math

import numpy as np
import pytest
from ridegym.agents.delay_stability import (
    CORNERS,
    QuarterCar,
    boundary_damping,
    characteristic,
    critical_damping,
    critical_damping_pade,
    damper_energy_j,
    kernel_linear_threshold,
    max_root_real_part_hydraulic,
    max_root_real_part_pade,
    quarter_car,
    simulate_quarter_car,
)

import ridegym


def _integrate(qc: QuarterCar, c: float, tau_s: float, dt_s: float, duration_s: float) -> np.ndarray:
    """A tiny independent fixed-step integration (semi-implicit Euler) of the delayed quarter car;
    returns the travel rate [m/s] at every step, from 1 mm of initial travel at rest."""
    n_delay = round(tau_s / dt_s)
    buf = np.zeros(max(n_delay, 1))
    zs, zu, vs, vu = 0.0, 1e-3, 0.0, 0.0
    out = np.empty(round(duration_s / dt_s))
    for i in range(out.size):
        rate = vu - vs
        j = i % n_delay
        rate_delayed, buf[j] = buf[j], rate
        f = qc.spring_n_per_m * (zu - zs) + c * rate_delayed
        vs += f / qc.sprung_mass_kg * dt_s
        vu += (-f - qc.tyre_stiffness_n_per_m * zu - qc.tyre_damping_n_s_per_m * vu) / qc.unsprung_mass_kg * dt_s
        zs += vs * dt_s
        zu += vu * dt_s
        out[i] = vu - vs
    return out


@pytest.mark.parametrize("corner", CORNERS)
def test_no_delay_no_critical_damping(corner):
    qc = quarter_car(corner=corner)
    assert critical_damping(qc, 0.0) == (math.inf, pytest.approx(math.nan, nan_ok=True))
    # every root of the delay-free quarter car stays in the left half plane for any c > 0
    for c in np.geomspace(10.0, 1e6, 25):
        assert max_root_real_part_pade(qc, float(c), 0.0) < 0.0


@pytest.mark.parametrize("corner", CORNERS)
def test_critical_damping_falls_with_delay(corner):
    qc = quarter_car(corner=corner)
    values = [critical_damping(qc, tau_ms / 1000)[0] for tau_ms in range(1, 13)]
    assert all(math.isfinite(v) and v > 0 for v in values)
    assert all(b < a for a, b in zip(values, values[1:]))


def test_issue_figures_at_3_ms():
    """7.35 N s/mm front near 85 Hz and 6.05 rear (static sprung share)."""
    c_f, f_f = critical_damping(quarter_car(corner="front"), 0.003)
    c_r, f_r = critical_damping(quarter_car(corner="rear"), 0.003)
    assert c_f == pytest.approx(7350.0, rel=2e-3) and f_f == pytest.approx(85.0, rel=0.01)
    assert c_r == pytest.approx(6050.0, rel=2e-3) and f_r == pytest.approx(85.5, rel=0.01)


@pytest.mark.parametrize("corner", CORNERS)
@pytest.mark.parametrize("tau_ms", [1, 3, 8])
def test_boundary_is_a_root_and_pade_agrees(corner, tau_ms):
    qc = quarter_car(corner=corner)
    c, f = critical_damping(qc, tau_ms / 1000)
    w = 2 * math.pi * f
    assert abs(boundary_damping(qc, np.array([w]), tau_ms / 1000)[0].imag) < 1e-6 * c
    scale = abs(characteristic(qc, 1j * w, 0.0, tau_ms / 1000))
    assert abs(characteristic(qc, 1j * w, c, tau_ms / 1000)) < 1e-8 * scale
    c_pade, f_pade = critical_damping_pade(qc, tau_ms / 1000)
    assert c_pade == pytest.approx(c, rel=1e-4) and f_pade == pytest.approx(f, rel=1e-4)


@pytest.mark.parametrize("corner", CORNERS)
def test_crossing_matches_a_simulated_quarter_car(corner):
    qc = quarter_car(corner=corner)
    tau, dt = 0.003, 1e-5  # at 100 kHz the integration's half-step lag is 0.2 % of the delay
    c, f = critical_damping(qc, tau)
    below = _integrate(qc, 0.98 * c, tau, dt, 0.6)
    above = _integrate(qc, 1.02 * c, tau, dt, 0.6)
    n = round(0.1 / dt)
    assert np.abs(below[-n:]).max() < np.abs(below[n:2 * n]).max()
    assert np.abs(above[-n:]).max() > 2 * np.abs(above[n:2 * n]).max()
    late = above[-3 * n:]
    zc = np.flatnonzero(np.signbit(late[:-1]) != np.signbit(late[1:]))
    f_sim = (zc.size - 1) / (2 * (zc[-1] - zc[0]) * dt)
    assert f_sim == pytest.approx(f, rel=0.03)


@pytest.mark.parametrize("corner", CORNERS)
def test_damper_injects_energy_only_above_critical(corner):
    qc = quarter_car(corner=corner)
    c, _ = critical_damping(qc, 0.003)
    for factor, sign in ((0.8, 1.0), (1.2, -1.0)):
        out = simulate_quarter_car(qc, factor * c, 0.003, dt_s=1e-4, duration_s=0.5)
        energy = damper_energy_j(out["damper_force_n"], out["travel_rate_mps"], 1e-4)
        assert sign * energy > 0.0
    out = simulate_quarter_car(qc, 1.2 * c, 0.0, dt_s=1e-4, duration_s=0.5)
    assert damper_energy_j(out["damper_force_n"], out["travel_rate_mps"], 1e-4) > 0.0


def test_kernel_limit_matches_the_apparent_mass_quarter_car():
    """The full kernel's small-amplitude limit at 3 ms (rear) lies within 3 % of the analysis with
    the body's apparent mass at the corner (the kernel's own half-step lag makes it 2 % lower)."""
    kwargs = {"delay_model": "thesis"} if "delay_model" in inspect.signature(ridegym.simulate).parameters else {}
    c_kernel = kernel_linear_threshold("rear", 0.003, **kwargs)
    c_apparent, _ = critical_damping(quarter_car(corner="rear", sprung_mass="apparent"), 0.003)
    assert c_kernel == pytest.approx(c_apparent, rel=0.03)


def test_bad_input():
    with pytest.raises(ValueError, match="corner"):
        quarter_car(corner="middle")
    with pytest.raises(ValueError, match="sprung_mass"):
        quarter_car(sprung_mass="half")
    with pytest.raises(ValueError, match="delay_s"):
        critical_damping(quarter_car(), -0.001)
    with pytest.raises(ValueError, match="sprung_mass_kg"):
        QuarterCar(0.0, 18.0, 8e4, 4e5, 300.0)
    with pytest.raises(ValueError, match="whole number"):
        simulate_quarter_car(quarter_car(), 1000.0, 0.00015, dt_s=1e-4)


@pytest.mark.parametrize("corner", CORNERS)
def test_hydraulic_lag_is_stable_for_every_damping(corner):
    qc = quarter_car(corner=corner)
    for lag_ms in (1, 3, 12):
        for c in np.geomspace(100.0, 1e6, 30):
            assert max_root_real_part_hydraulic(qc, float(c), lag_ms / 1000) < 0.0
