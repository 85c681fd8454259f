"""The ``"hydraulic"`` delay model is passive for any command (docs/MODEL.md section 4).

The damper's cumulative work on the body-wheel system, counted as the energy it absorbs,
``sum(F_damper * travel_rate * dt)`` over the substeps, must never be negative, whatever the
controller does: a damper in series with a fixed compliance stores at most what it was given.
The adversarial laws below switch between extreme coefficients at every physics step from the
damper's own state; the former model (the force relaxing to ``C v`` with a fixed time constant
while ``C`` changes, a series stiffness ``C / tau`` that changes with the command) delivered net
energy under them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import ridegym
from ridegym.physics import dynamics as dyn
from ridegym.physics.engine import RideEngine
from ridegym.physics.settings import HYDRAULIC_REFERENCE_DAMPING_N_S_PER_M, RideSettings

HIGH, LOW = 30_000.0, 200.0
DELAY_S = 0.003


def _absorbed_energy(law, scenario: str = "random_road", duration_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative energy [J] the front and rear dampers absorbed, substep by substep, under
    ``law(t, stored_force, travel_rate) -> damping`` applied at every physics step."""
    settings = RideSettings(damper_delay_s=DELAY_S, delay_model="hydraulic", control_hz=10_000)
    inputs = ridegym.make_scenario(scenario, duration_s=duration_s).build(settings.params.wheelbase_m)
    n = int(round(duration_s * settings.physics_hz))
    engine = RideEngine(1, settings=settings, trace_steps=n)
    engine.load(0, inputs)
    a, b = settings.params.cog_to_front_axle_m, settings.params.cog_to_rear_axle_m
    command = np.empty((1, 4))
    for k in range(n):
        s = engine.state[0]
        rate_f = s[dyn.S_VFU] - (s[dyn.S_VZ] + a * s[dyn.S_VPITCH])
        rate_r = s[dyn.S_VRU] - (s[dyn.S_VZ] - b * s[dyn.S_VPITCH])
        c_f = law(k * settings.dt_s, s[dyn.S_HYDF], rate_f)
        c_r = law(k * settings.dt_s, s[dyn.S_HYDR], rate_r)
        command[0] = (c_f, c_f, c_r, c_r)
        engine.advance(command)
    assert engine.status[0] == 0
    tr = engine.trace_frame(0)
    assert len(tr) == n
    dt = settings.dt_s
    front = np.cumsum(tr["front_damper_force_n"].to_numpy() * tr["front_travel_rate_mps"].to_numpy() * dt)
    rear = np.cumsum(tr["rear_damper_force_n"].to_numpy() * tr["rear_travel_rate_mps"].to_numpy() * dt)
    return front, rear


LAWS = {
    # while the damper returns energy (force against the travel rate), soft: the stored force is
    # released slowly; while it absorbs, hard
    "soft_while_returning": lambda t, f, v: LOW if f * v < 0.0 else HIGH,
    "hard_while_returning": lambda t, f, v: HIGH if f * v < 0.0 else LOW,
    "square_26hz": lambda t, f, v: HIGH if (t * 26.0) % 1.0 < 0.5 else LOW,
}


@pytest.mark.parametrize("law", sorted(LAWS))
def test_hydraulic_damper_never_delivers_net_energy(law):
    front, rear = _absorbed_energy(LAWS[law])
    scale = max(np.max(np.abs(front)), np.max(np.abs(rear)), 1.0)
    assert front.min() >= -1e-12 * scale and rear.min() >= -1e-12 * scale, (front.min(), rear.min())
    assert front[-1] > 0.0 and rear[-1] > 0.0  # and it does damp


def test_series_stiffness_gives_the_delay_at_the_reference_damping():
    s = RideSettings(damper_delay_s=DELAY_S, delay_model="hydraulic")
    assert s.hydraulic_series_stiffness_n_per_m == pytest.approx(HYDRAULIC_REFERENCE_DAMPING_N_S_PER_M / DELAY_S)
    assert RideSettings(damper_delay_s=0.0, delay_model="hydraulic").hydraulic_series_stiffness_n_per_m == math.inf
    assert RideSettings(damper_delay_s=DELAY_S).hydraulic_series_stiffness_n_per_m == math.inf  # command model


@pytest.mark.parametrize("damping", [HYDRAULIC_REFERENCE_DAMPING_N_S_PER_M, 3 * HYDRAULIC_REFERENCE_DAMPING_N_S_PER_M])
def test_maxwell_update_relaxes_with_tau_c_over_k(damping):
    """Under a held travel rate the element force rises to ``C v`` as ``1 - exp(-t / tau)``,
    ``tau = C / k_s``: the configured delay at the reference damping, longer for a harder one."""
    dt, rate = 1e-4, 0.2
    k_s = HYDRAULIC_REFERENCE_DAMPING_N_S_PER_M / DELAY_S
    tau = damping / k_s
    force = 0.0
    for n in range(1, 301):
        force = dyn.maxwell_force(force, rate, damping, damping, k_s * dt)
        expected = damping * rate * (1.0 - math.exp(-n * dt / tau))
        assert force == pytest.approx(expected, rel=0.03 + 1e-12, abs=1e-9)
    # the compression or the rebound coefficient by the sign of the element's force
    k_dt = k_s * dt
    assert dyn.maxwell_force(0.0, rate, damping, 1.0, k_dt) == dyn.maxwell_force(0.0, rate, damping, damping, k_dt)
    assert dyn.maxwell_force(0.0, -rate, 1.0, damping, k_dt) == dyn.maxwell_force(0.0, -rate, damping, damping, k_dt)
    assert dyn.maxwell_force(0.0, -rate, 1.0, damping, k_dt) < 0.0


def test_hydraulic_at_zero_delay_is_the_plain_damper():
    scenario = ridegym.make_scenario("step", duration_s=0.5)
    base = np.array([2500.0, 3000.0, 2500.0, 3000.0])
    plain = ridegym.simulate(scenario, damping=base, record_trace=False).metrics
    hydraulic = ridegym.simulate(scenario, damping=base, delay_model="hydraulic", record_trace=False).metrics
    assert plain == hydraulic
