"""Brake programmes beyond the thesis's one trapezoid, as plain :class:`~ridegym.physics.scenarios.Scenario` objects.

Each constructor writes breakpoints into ``brake_points`` (and, when the speed is to fall under
braking, ``speed_points``) of a base scenario, by default the thesis's road 2 at 20 m/s
(``make_scenario("random_road")``); further keyword arguments are Scenario field overrides.

==================== ============================================================================
constructor          programme
==================== ============================================================================
pulsed_braking       ABS-like pulses between ``low_bar`` and ``peak_bar`` at ``pulse_hz``
panic_stop           fast onset (0.1 s) to a high pressure, held, then released
slow_onset_braking   a long, gentle build-up (2 s) to the peak, held, released
multi_phase_braking  several phases, each ramped over ``edge_s`` to its pressure and held
==================== ============================================================================

With ``deceleration_mps2_per_bar`` the speed falls as ``dv/dt = -k p(t)`` (floored at the
Scenario minimum of 1 m/s); :func:`brake_deceleration_mps2_per_bar` gives the model bike's
value (front brake force per bar over the total mass, no drag or rear brake). Without it the
speed stays constant, as in the thesis.
"""

from __future__ import annotations

import math

import numpy as np

from ridegym.physics.params import VehicleParams
from ridegym.physics.scenarios import MAX_POINTS, Scenario, make_scenario

__all__ = [
    "brake_deceleration_mps2_per_bar",
    "speed_under_braking",
    "pulsed_braking",
    "panic_stop",
    "slow_onset_braking",
    "multi_phase_braking",
]

MIN_SPEED_MPS = 1.0  # the Scenario minimum
SPEED_POINT_DT_S = 0.01  # spacing of the speed breakpoints written under braking [s]


def brake_deceleration_mps2_per_bar(params: VehicleParams | None = None) -> float:
    """The model bike's deceleration per bar of front brake pressure [m/s^2/bar] (thesis Eq 4-52's
    brake force over the total mass)."""
    p = params if params is not None else VehicleParams()
    return p.brake_force_per_bar_n / p.total_mass_kg


def speed_under_braking(
    brake_points: tuple[tuple[float, float], ...],
    initial_speed_mps: float,
    deceleration_mps2_per_bar: float,
    duration_s: float,
) -> tuple[tuple[float, float], ...]:
    """Speed breakpoints every 0.01 s for ``dv/dt = -k p(t)``, p linear between ``brake_points``
    (the integral exact at each breakpoint time), floored at 1 m/s."""
    if not (math.isfinite(deceleration_mps2_per_bar) and deceleration_mps2_per_bar >= 0.0):
        raise ValueError(f"deceleration_mps2_per_bar must be >= 0, got {deceleration_mps2_per_bar!r}")
    p = np.asarray(brake_points, dtype=np.float64)
    n = min(int(math.ceil(duration_s / SPEED_POINT_DT_S)) + 1, MAX_POINTS)
    t = np.union1d(np.linspace(0.0, duration_s, n), p[:, 0][p[:, 0] <= duration_s])
    bar = np.interp(t, p[:, 0], p[:, 1])
    lost = np.concatenate([[0.0], np.cumsum(0.5 * (bar[1:] + bar[:-1]) * np.diff(t))]) * deceleration_mps2_per_bar
    v = np.maximum(initial_speed_mps - lost, MIN_SPEED_MPS)
    if t.size > MAX_POINTS:  # thin evenly (keeps the ends)
        keep = np.unique(np.linspace(0, t.size - 1, MAX_POINTS).round().astype(int))
        t, v = t[keep], v[keep]
    return tuple(zip(t.tolist(), v.tolist()))


def _with_programme(brake_points: list[tuple[float, float]], name: str, base: Scenario | None,
                    deceleration_mps2_per_bar: float | None, overrides: dict) -> Scenario:
    scen = (base if base is not None else make_scenario("random_road")).replace(
        name=name, brake_points=tuple(brake_points), **overrides)
    if deceleration_mps2_per_bar is not None:
        assert scen.brake_points is not None and scen.duration_s is not None  # just given; resolved at construction
        speeds = speed_under_braking(scen.brake_points, scen.speed_mps, deceleration_mps2_per_bar, scen.duration_s)
        scen = scen.replace(speed_points=speeds)
    return scen


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be > 0, got {value!r}")


def pulsed_braking(
    peak_bar: float = 12.0,
    low_bar: float = 3.0,
    pulse_hz: float = 6.0,
    duty: float = 0.5,
    edge_s: float = 0.015,
    start_s: float = 0.2,
    braking_s: float = 2.5,
    *,
    name: str = "pulsed_braking",
    base: Scenario | None = None,
    deceleration_mps2_per_bar: float | None = None,
    **overrides: object,
) -> Scenario:
    """ABS-like pulsed braking: from ``start_s`` for ``braking_s``, the pressure cycles at
    ``pulse_hz`` between ``peak_bar`` (``duty`` of each period, edges of ``edge_s``) and
    ``low_bar``, for the whole pulses that fit; it rises from 0 over ``edge_s`` at the start and
    falls to 0 over ``edge_s`` at the end of the last pulse's high phase."""
    for field_name, value in (("pulse_hz", pulse_hz), ("edge_s", edge_s), ("braking_s", braking_s)):
        _positive(field_name, value)
    if not 0.0 < duty < 1.0:
        raise ValueError(f"duty must be in (0, 1), got {duty!r}")
    if not 0.0 <= low_bar <= peak_bar:
        raise ValueError(f"low_bar must be in [0, peak_bar], got {low_bar!r} (peak_bar {peak_bar!r})")
    period = 1.0 / pulse_hz
    high_s, low_s = duty * period, (1.0 - duty) * period
    if min(high_s, low_s) <= 2.0 * edge_s:
        raise ValueError(f"edge_s {edge_s!r} too long for pulses of {high_s:.4g} s high and {low_s:.4g} s low")
    points = [(start_s, 0.0)]
    n_pulses = int(math.floor(braking_s / period + 1e-9))
    if n_pulses < 1:
        raise ValueError(f"braking_s {braking_s!r} is shorter than one pulse period ({period:.4g} s)")
    for k in range(n_pulses):
        t = start_s + k * period
        points += [(t + edge_s, peak_bar), (t + high_s - edge_s, peak_bar)]
        if k < n_pulses - 1:  # down to the low pressure until the next pulse
            points += [(t + high_s, low_bar), (t + period, low_bar)]
        else:  # released after the last pulse
            points.append((t + high_s, 0.0))
    return _with_programme(points, name, base, deceleration_mps2_per_bar, overrides)


def _trapezoid(start_s: float, onset_s: float, peak_bar: float, hold_s: float, release_s: float) -> list:
    for field_name, value in (("onset_s", onset_s), ("release_s", release_s)):
        _positive(field_name, value)
    if not (math.isfinite(hold_s) and hold_s >= 0.0):
        raise ValueError(f"hold_s must be >= 0, got {hold_s!r}")
    points = [(start_s, 0.0), (start_s + onset_s, peak_bar)]
    if hold_s > 0.0:
        points.append((start_s + onset_s + hold_s, peak_bar))
    return points + [(points[-1][0] + release_s, 0.0)]


def panic_stop(
    peak_bar: float = 14.0,
    onset_s: float = 0.1,
    hold_s: float = 3.0,
    release_s: float = 0.3,
    start_s: float = 0.5,
    *,
    name: str = "panic_stop",
    base: Scenario | None = None,
    deceleration_mps2_per_bar: float | None = None,
    **overrides: object,
) -> Scenario:
    """A panic stop: the pressure jumps to ``peak_bar`` in ``onset_s`` (0.1 s, a grab at the
    lever), is held for ``hold_s``, and released over ``release_s``."""
    return _with_programme(_trapezoid(start_s, onset_s, peak_bar, hold_s, release_s), name, base,
                           deceleration_mps2_per_bar, overrides)


def slow_onset_braking(
    peak_bar: float = 10.0,
    onset_s: float = 2.0,
    hold_s: float = 1.0,
    release_s: float = 1.0,
    start_s: float = 0.2,
    *,
    name: str = "slow_onset_braking",
    base: Scenario | None = None,
    deceleration_mps2_per_bar: float | None = None,
    **overrides: object,
) -> Scenario:
    """A gentle build-up: the pressure rises to ``peak_bar`` over ``onset_s``, is held, released."""
    return _with_programme(_trapezoid(start_s, onset_s, peak_bar, hold_s, release_s), name, base,
                           deceleration_mps2_per_bar, overrides)


def multi_phase_braking(
    phases: tuple[tuple[float, float], ...] = ((1.0, 6.0), (1.0, 12.0), (1.0, 4.0)),
    edge_s: float = 0.1,
    start_s: float = 0.2,
    *,
    name: str = "multi_phase_braking",
    base: Scenario | None = None,
    deceleration_mps2_per_bar: float | None = None,
    **overrides: object,
) -> Scenario:
    """Several phases ``((hold_s, bar), ...)``: from ``start_s`` each ramps over ``edge_s`` from
    the previous pressure to its own and holds it for ``hold_s``; then a release over ``edge_s``."""
    _positive("edge_s", edge_s)
    if not phases:
        raise ValueError("phases must hold at least one (hold_s, bar) pair")
    points = [(start_s, 0.0)]
    t = start_s
    for k, (hold_s, bar) in enumerate(phases):
        if not (math.isfinite(hold_s) and hold_s >= 0.0):
            raise ValueError(f"phases[{k}]: hold_s must be >= 0, got {hold_s!r}")
        t += edge_s
        points.append((t, float(bar)))
        if hold_s > 0.0:
            t += hold_s
            points.append((t, float(bar)))
    points.append((t + edge_s, 0.0))
    return _with_programme(points, name, base, deceleration_mps2_per_bar, overrides)
