"""Root analysis of the thesis's damper delay on a quarter car, and the measured runaway sweep.

The thesis (section 4.9) feeds the damper the travel rate of ``tau`` seconds ago:
``F_c = c * sdot(t - tau)``. Per corner, take the quarter car of the rigid-body model's static
share of the sprung mass (``m_t b / L`` front, ``m_t a / L`` rear, MODEL.md section 2) on the
corner's spring, damper and tyre. Positions up-positive, travel ``s = z_u - z_s`` compression
positive (MODEL.md section 1)::

    m_s z_s''  =  k s + c s'(t - tau)
    m_u z_u''  = -k s - c s'(t - tau) - k_t z_u - c_t z_u'

Its characteristic quasi-polynomial, with ``A(s) = s^2 M + s C_t + K`` the delay-free part and
the damper's rank-one matrix ``u u^T`` (``u = [1, -1]``), is::

    Delta(s) = det A(s) + c s e^(-s tau) P(s),    P(s) = u^T adj(A(s)) u = (m_s + m_u) s^2 + c_t s + k_t

Delta is affine in ``c``, so on the imaginary axis (``s = j w``) the boundary of stability is
``c(w) = -det A(jw) / (jw e^(-jw tau) P(jw))``: a root crosses the axis at ``w`` exactly when this
``c(w)`` is real and positive (D-subdivision). Small ``c`` is stable (the delay-free quarter car
with tyre damping is), so the smallest such ``c`` is the critical damping. :func:`critical_damping`
scans ``w`` for those points; :func:`max_root_real_part_pade` is the independent check (roots of the
polynomial with ``e^(-s tau)`` replaced by a high-order Pade approximant); :func:`simulate_quarter_car`
integrates the delay equation directly (the same semi-implicit Euler and ring buffer as the kernel).

:func:`measured_threshold` is the kernel's side: the smallest constant damping at one corner (the
other at the thesis base) at which ``ridegym.simulate`` fails, by bisection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import factorial

import numpy as np

from ridegym.core.checks import is_number
from ridegym.physics.params import VehicleParams

__all__ = [
    "QuarterCar",
    "quarter_car",
    "characteristic",
    "boundary_damping",
    "critical_damping",
    "max_root_real_part_pade",
    "max_root_real_part_hydraulic",
    "critical_damping_pade",
    "simulate_quarter_car",
    "damper_energy_j",
    "measured_threshold",
    "kernel_linear_threshold",
    "simulated_threshold",
    "CORNERS",
    "SPRUNG_MASS_MODELS",
]

CORNERS = ("front", "rear")


@dataclass(frozen=True)
class QuarterCar:
    """A two-mass quarter car [SI]: sprung share, wheel, spring, tyre spring and tyre damper."""

    sprung_mass_kg: float
    unsprung_mass_kg: float
    spring_n_per_m: float
    tyre_stiffness_n_per_m: float
    tyre_damping_n_s_per_m: float

    def __post_init__(self) -> None:
        for name in ("sprung_mass_kg", "unsprung_mass_kg", "spring_n_per_m", "tyre_stiffness_n_per_m"):
            value = getattr(self, name)
            if not (is_number(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        c_t = self.tyre_damping_n_s_per_m
        if not (is_number(c_t) and c_t >= 0):
            raise ValueError(f"tyre_damping_n_s_per_m must be a finite number >= 0, got {c_t!r}")


SPRUNG_MASS_MODELS = ("static_share", "apparent")


def quarter_car(params: VehicleParams | None = None, corner: str = "front", sprung_mass: str = "static_share") -> QuarterCar:
    """The quarter car of ``corner`` (``"front"`` or ``"rear"``) of ``params``.

    ``sprung_mass``: ``"static_share"``, the static split of the rigid body, ``m_t b / L`` front
    and ``m_t a / L`` rear (the thesis's point masses, Eq 4-48 and 4-49); or ``"apparent"``, the
    body's apparent mass at the corner, ``1 / (1 / m_t + a^2 / I_yy)`` front (``b`` rear): what
    the wheel pushes against at frequencies far above the body modes, where the other corner's
    spring barely holds the body (with the thesis's ``I_yy = 193`` it is 123 kg front, 105 kg rear,
    against 91 and 69 kg of static share). Spring: the wheel rate (both fork legs, front).
    """
    p = params if params is not None else VehicleParams()
    if sprung_mass not in SPRUNG_MASS_MODELS:
        raise ValueError(f"sprung_mass must be one of {SPRUNG_MASS_MODELS}, got {sprung_mass!r}")
    if corner not in CORNERS:
        raise ValueError(f"corner must be one of {CORNERS}, got {corner!r}")
    front = corner == "front"
    arm = p.cog_to_front_axle_m if front else p.cog_to_rear_axle_m
    if sprung_mass == "static_share":
        m_s = p.sprung_mass_kg * (p.wheelbase_m - arm) / p.wheelbase_m
    else:
        m_s = 1.0 / (1.0 / p.sprung_mass_kg + arm * arm / p.pitch_inertia_kg_m2)
    if front:
        return QuarterCar(m_s, p.front_unsprung_mass_kg, p.front_spring_n_per_m,
                          p.front_tyre_stiffness_n_per_m, p.front_tyre_damping_n_s_per_m)
    return QuarterCar(m_s, p.rear_unsprung_mass_kg, p.rear_spring_n_per_m,
                      p.rear_tyre_stiffness_n_per_m, p.rear_tyre_damping_n_s_per_m)


def _check_delay(delay_s: float) -> float:
    if not (is_number(delay_s) and delay_s >= 0):
        raise ValueError(f"delay_s must be a finite number >= 0 s, got {delay_s!r}")
    return float(delay_s)


def _det_a(qc: QuarterCar, s: np.ndarray) -> np.ndarray:
    """det(s^2 M + s C_t + K) of the delay-free quarter car without its suspension damper."""
    k, kt, ct = qc.spring_n_per_m, qc.tyre_stiffness_n_per_m, qc.tyre_damping_n_s_per_m
    return (qc.sprung_mass_kg * s * s + k) * (qc.unsprung_mass_kg * s * s + ct * s + k + kt) - k * k


def _p(qc: QuarterCar, s: np.ndarray) -> np.ndarray:
    """u^T adj(A(s)) u, the factor of the damper term."""
    return (qc.sprung_mass_kg + qc.unsprung_mass_kg) * s * s + qc.tyre_damping_n_s_per_m * s + qc.tyre_stiffness_n_per_m


def characteristic(qc: QuarterCar, s: complex | np.ndarray, damping_n_s_per_m: float, delay_s: float) -> np.ndarray:
    """Delta(s) = det A(s) + c s e^(-s tau) P(s); its zeros are the quarter car's roots."""
    s = np.asarray(s, dtype=np.complex128)
    return _det_a(qc, s) + damping_n_s_per_m * s * np.exp(-s * _check_delay(delay_s)) * _p(qc, s)


def boundary_damping(qc: QuarterCar, omega_rad_s: np.ndarray, delay_s: float) -> np.ndarray:
    """The complex ``c(w)`` for which ``jw`` is a root: a stability boundary where it is real > 0."""
    s = 1j * np.asarray(omega_rad_s, dtype=np.float64)
    return -_det_a(qc, s) / (s * np.exp(-s * _check_delay(delay_s)) * _p(qc, s))


def critical_damping(
    qc: QuarterCar, delay_s: float, f_max_hz: float | None = None, df_hz: float = 0.02,
) -> tuple[float, float]:
    """Smallest damping [N s/m] at which a root crosses into the right half plane, and the
    crossing frequency [Hz]; ``(inf, nan)`` when no damping destabilises (``delay_s = 0``).

    Scans ``c(w)`` of :func:`boundary_damping` on a ``df_hz`` grid up to ``f_max_hz`` (default
    ``max(500, 3 / delay_s)`` Hz: the first crossing lies near ``1 / (4 tau)``, above the wheel hop),
    refines each sign change of ``Im c`` by Brent's method and keeps the real positive ones.
    """
    from scipy.optimize import brentq

    tau = _check_delay(delay_s)
    if tau == 0.0:
        # c(w) = -det A / (jw P): Im c = 0 needs Re(det A conj(P)) = 0, which for a passive
        # quarter car (c_t >= 0) only happens with c <= 0; no positive damping destabilises it
        return math.inf, math.nan
    f_max = f_max_hz if f_max_hz is not None else max(500.0, 3.0 / tau)
    f = np.arange(df_hz, f_max, df_hz)
    w = 2.0 * np.pi * f
    im = boundary_damping(qc, w, tau).imag
    best = (math.inf, math.nan)
    for i in np.flatnonzero(np.signbit(im[:-1]) != np.signbit(im[1:])):
        w0 = brentq(lambda x: float(boundary_damping(qc, np.array([x]), tau)[0].imag), w[i], w[i + 1], xtol=1e-10)
        c0 = float(boundary_damping(qc, np.array([w0]), tau)[0].real)
        if 0.0 < c0 < best[0]:
            best = (c0, w0 / (2.0 * np.pi))
    return best


def _pade_exp(delay_s: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator (ascending powers of s) of the [order/order] Pade approximant
    of ``e^(-s tau)``."""
    n = order
    coef = np.array([factorial(2 * n - k) * factorial(n) / (factorial(2 * n) * factorial(k) * factorial(n - k))
                     for k in range(n + 1)])
    powers = delay_s ** np.arange(n + 1)
    return coef * powers * (-1.0) ** np.arange(n + 1), coef * powers


def max_root_real_part_pade(qc: QuarterCar, damping_n_s_per_m: float, delay_s: float, order: int = 12) -> float:
    """Largest real part [1/s] of the roots of Delta with ``e^(-s tau)`` replaced by its
    [order/order] Pade approximant: ``det A(s) Q(s) + c s P(s) N(s) = 0``."""
    from numpy.polynomial import polynomial as npoly

    tau = _check_delay(delay_s)
    ms, mu, k, kt, ct = (qc.sprung_mass_kg, qc.unsprung_mass_kg, qc.spring_n_per_m,
                         qc.tyre_stiffness_n_per_m, qc.tyre_damping_n_s_per_m)
    det_a = npoly.polysub(npoly.polymul([k, 0.0, ms], [k + kt, ct, mu]), [k * k])
    p = np.array([kt, ct, ms + mu])
    if tau == 0.0:
        num, den = np.array([1.0]), np.array([1.0])
    else:
        num, den = _pade_exp(tau, order)
    poly = npoly.polyadd(npoly.polymul(det_a, den), damping_n_s_per_m * npoly.polymul([0.0, 1.0], npoly.polymul(p, num)))
    # scale the variable (s = w0 x) so the companion matrix is well conditioned
    w0 = math.sqrt(kt / mu)
    scaled = poly * w0 ** np.arange(poly.size)
    roots = npoly.polyroots(scaled / scaled[-1]) * w0
    return float(np.max(roots.real))


def max_root_real_part_hydraulic(qc: QuarterCar, damping_n_s_per_m: float, lag_s: float) -> float:
    """Largest real part [1/s] of the quarter car's roots with the passive hydraulic lag: the
    damper force relaxes to ``c sdot`` with time constant ``lag_s`` (``tau F' + F = c sdot``, a
    damper in series with the compliance ``k = c / tau``), so ``det A(s) (1 + s tau) + c s P(s) = 0``.

    A spring, a damper and masses in any arrangement are passive, so this is negative for every
    ``c > 0`` and ``tau >= 0``: the hydraulic form has no critical damping (tests check it). The
    kernel's hydraulic model fixes the series stiffness ``k_s`` instead (docs/MODEL.md section 4):
    a constant ``c`` there is this model with ``tau = c / k_s``.
    """
    from numpy.polynomial import polynomial as npoly

    tau = _check_delay(lag_s)
    ms, mu, k, kt, ct = (qc.sprung_mass_kg, qc.unsprung_mass_kg, qc.spring_n_per_m,
                         qc.tyre_stiffness_n_per_m, qc.tyre_damping_n_s_per_m)
    det_a = npoly.polysub(npoly.polymul([k, 0.0, ms], [k + kt, ct, mu]), [k * k])
    poly = npoly.polyadd(npoly.polymul(det_a, [1.0, tau]), damping_n_s_per_m * npoly.polymul([0.0, 1.0], [kt, ct, ms + mu]))
    w0 = math.sqrt(kt / mu)
    scaled = poly * w0 ** np.arange(poly.size)
    roots = npoly.polyroots(scaled / scaled[-1]) * w0
    return float(np.max(roots.real))


def critical_damping_pade(
    qc: QuarterCar, delay_s: float, c_max_n_s_per_m: float = 200_000.0, order: int = 12, rel_tol: float = 1e-6,
) -> tuple[float, float]:
    """Critical damping [N s/m] and crossing frequency [Hz] from Pade root tracking: the first
    ``c`` on a logarithmic grid whose rightmost root has a positive real part, refined by
    bisection; ``(inf, nan)`` if none up to ``c_max_n_s_per_m``."""
    grid = np.geomspace(10.0, c_max_n_s_per_m, 200)
    lo = 0.0
    for c in grid:
        if max_root_real_part_pade(qc, float(c), delay_s, order) > 0.0:
            hi = float(c)
            break
        lo = float(c)
    else:
        return math.inf, math.nan
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        if max_root_real_part_pade(qc, mid, delay_s, order) > 0.0:
            hi = mid
        else:
            lo = mid
    return hi, _crossing_frequency_pade(qc, hi, delay_s, order)


def _crossing_frequency_pade(qc: QuarterCar, damping: float, delay_s: float, order: int) -> float:
    from numpy.polynomial import polynomial as npoly

    ms, mu, k, kt, ct = (qc.sprung_mass_kg, qc.unsprung_mass_kg, qc.spring_n_per_m,
                         qc.tyre_stiffness_n_per_m, qc.tyre_damping_n_s_per_m)
    det_a = npoly.polysub(npoly.polymul([k, 0.0, ms], [k + kt, ct, mu]), [k * k])
    num, den = _pade_exp(delay_s, order)
    poly = npoly.polyadd(npoly.polymul(det_a, den), damping * npoly.polymul([0.0, 1.0], npoly.polymul([kt, ct, ms + mu], num)))
    w0 = math.sqrt(kt / mu)
    scaled = poly * w0 ** np.arange(poly.size)
    roots = npoly.polyroots(scaled / scaled[-1]) * w0
    return float(abs(roots[np.argmax(roots.real)].imag) / (2.0 * np.pi))


def simulate_quarter_car(
    qc: QuarterCar, damping_n_s_per_m: float, delay_s: float, dt_s: float = 1e-4, duration_s: float = 1.0,
    initial_travel_m: float = 1e-3,
) -> dict[str, np.ndarray]:
    """Free response of the delayed quarter car, semi-implicit Euler at ``dt_s`` (as the kernel).

    Starts at rest with the wheel displaced ``initial_travel_m`` towards the body (the delay
    buffer holds zero rate, as the kernel's). Returns arrays ``time_s``, ``travel_m``,
    ``travel_rate_mps``, ``delayed_rate_mps`` and ``damper_force_n`` (all per step).
    """
    tau = _check_delay(delay_s)
    n_delay = int(round(tau / dt_s))
    if abs(n_delay * dt_s - tau) > 1e-9:
        raise ValueError(f"delay_s ({tau}) must be a whole number of steps dt_s ({dt_s})")
    n = int(round(duration_s / dt_s))
    ms, mu, k, kt, ct = (qc.sprung_mass_kg, qc.unsprung_mass_kg, qc.spring_n_per_m,
                         qc.tyre_stiffness_n_per_m, qc.tyre_damping_n_s_per_m)
    c = float(damping_n_s_per_m)
    zs, zu, vs, vu = 0.0, float(initial_travel_m), 0.0, 0.0
    buf = [0.0] * n_delay
    pos = 0
    out = {key: np.empty(n) for key in ("time_s", "travel_m", "travel_rate_mps", "delayed_rate_mps", "damper_force_n")}
    for i in range(n):
        travel, rate = zu - zs, vu - vs
        if n_delay:
            rate_d = buf[pos]
            buf[pos] = rate
            pos = (pos + 1) % n_delay
        else:
            rate_d = rate
        f_damper = c * rate_d
        f_susp = k * travel + f_damper
        a_s = f_susp / ms
        a_u = (-f_susp - kt * zu - ct * vu) / mu
        out["time_s"][i] = i * dt_s
        out["travel_m"][i] = travel
        out["travel_rate_mps"][i] = rate
        out["delayed_rate_mps"][i] = rate_d
        out["damper_force_n"][i] = f_damper
        vs += a_s * dt_s
        vu += a_u * dt_s
        zs += vs * dt_s
        zu += vu * dt_s
    return out


def damper_energy_j(damper_force_n: np.ndarray, travel_rate_mps: np.ndarray, dt_s: float) -> float:
    """Net energy the damper absorbs [J]: the integral of force times present travel rate.

    With the thesis delay the force is ``c sdot(t - tau)``, so this is ``c sdot(t - tau) sdot(t)``
    integrated; a passive damper absorbs (> 0); a negative value is energy injected.
    """
    f = np.asarray(damper_force_n, dtype=np.float64)
    v = np.asarray(travel_rate_mps, dtype=np.float64)
    if f.shape != v.shape:
        raise ValueError(f"damper_force_n and travel_rate_mps differ in shape: {f.shape} vs {v.shape}")
    return float(np.sum(f * v) * dt_s)


def _fails(scenario: str, damping: np.ndarray, delay_s: float, delay_model: str | None, physics_hz: float) -> bool:
    from ridegym.envs.simulate import simulate

    result = simulate(scenario, damping=damping, damper_delay_s=delay_s, physics_hz=physics_hz,
                      record_trace=False, delay_model=delay_model)
    return result.metrics["failure"] != ""


def measured_threshold(
    corner: str, delay_s: float, delay_model: str | None = None, scenario: str = "random_road",
    c_lo_n_s_per_m: float = 200.0, c_hi_n_s_per_m: float = 30_000.0, tol_n_s_per_m: float = 25.0,
    physics_hz: float = 10_000,
) -> float:
    """Smallest constant damping [N s/m] (compression = rebound at ``corner``; the other corner at
    the thesis base 2 500 / 3 000 N s/m) at which ``ridegym.simulate(scenario)`` fails, by
    bisection to ``tol_n_s_per_m``; ``inf`` if ``c_hi_n_s_per_m`` does not fail.

    ``delay_model`` is passed to ``simulate`` only when given (``None``: the kernel's default,
    the thesis's transport delay). Assumes failure is monotone in ``c`` over the bracket (checked
    at its ends only). ``nan`` if ``c_lo_n_s_per_m`` already fails: the episode then fails whatever
    this corner does (at long thesis delays the other corner's base damping runs away itself).
    """
    from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M

    if corner not in CORNERS:
        raise ValueError(f"corner must be one of {CORNERS}, got {corner!r}")
    j = 0 if corner == "front" else 2

    def damping(c: float) -> np.ndarray:
        d = BASE_DAMPING_N_S_PER_M.copy()
        d[j] = d[j + 1] = c
        return d

    lo, hi = float(c_lo_n_s_per_m), float(c_hi_n_s_per_m)
    if _fails(scenario, damping(lo), delay_s, delay_model, physics_hz):
        return math.nan
    if not _fails(scenario, damping(hi), delay_s, delay_model, physics_hz):
        return math.inf
    while hi - lo > tol_n_s_per_m:
        mid = 0.5 * (lo + hi)
        if _fails(scenario, damping(mid), delay_s, delay_model, physics_hz):
            hi = mid
        else:
            lo = mid
    return hi


def _grows(corner: str, damping: np.ndarray, delay_s: float, delay_model: str | None, physics_hz: float,
           band_hz: tuple[float, float]) -> bool:
    """Free decay after a 0.2 mm step on a smooth road: does ``corner``'s travel rate oscillation grow?"""
    from ridegym.envs.simulate import simulate
    from ridegym.physics.scenarios import Scenario

    scen = Scenario(name="free_decay", duration_s=1.2, step_height_m=0.0002, step_rise_time_s=0.005, step_time_s=0.1)
    result = simulate(scen, damping=damping, damper_delay_s=delay_s, physics_hz=physics_hz, delay_model=delay_model)
    if result.metrics["failure"] != "":
        return True
    trace = result.trace
    assert trace is not None  # recorded (record_trace=True)
    return _late_growth(trace["time_s"].to_numpy(), trace[f"{corner}_travel_rate_mps"].to_numpy(), band_hz)


def _late_growth(t_s: np.ndarray, rate: np.ndarray, band_hz: tuple[float, float], window_s: float = 0.25) -> bool:
    """True if the RMS of ``rate`` band-passed to ``band_hz`` over the last ``window_s`` exceeds
    that of the window before it.

    The band (4th-order Butterworth, zero phase) brackets the analytic crossing frequency: the
    body modes (3-5 Hz), which beat against each other when lightly damped, are removed, and
    what is left late in the record is the mode that crosses. A record that has decayed to
    below 1e-6 of its peak has not grown.
    """
    from scipy import signal

    dt = float(t_s[1] - t_s[0])
    sos = signal.butter(4, band_hz, btype="bandpass", fs=1.0 / dt, output="sos")
    r = signal.sosfiltfilt(sos, rate)
    end = t_s[-1] - 0.05  # clear of the zero-phase filter's end effects
    late = r[(t_s >= end - window_s) & (t_s < end)]
    before = r[(t_s >= end - 2 * window_s) & (t_s < end - window_s)]
    late_ms, before_ms = np.mean(late * late), np.mean(before * before)
    if late_ms < 1e-12 * np.max(r * r):
        return False
    return bool(late_ms > before_ms)


def kernel_linear_threshold(
    corner: str, delay_s: float, delay_model: str | None = None, other_fraction: float = 0.5,
    c_hi_n_s_per_m: float = 30_000.0, rel_tol: float = 0.005, physics_hz: float = 10_000,
) -> float:
    """The kernel's small-amplitude stability limit [N s/m] at ``corner``: the smallest constant
    damping (compression = rebound) at which the free decay after a 0.2 mm step grows instead of
    decaying (or fails), by bisection to ``rel_tol``; ``inf`` if ``c_hi_n_s_per_m`` decays.

    The other corner is held at ``other_fraction`` of its own quarter-car critical damping (or
    the thesis base if that is lower), so it stays stable at every delay and the figure is this
    corner's alone: the full 5-DOF kernel's counterpart of :func:`critical_damping`.
    """
    from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M

    if corner not in CORNERS:
        raise ValueError(f"corner must be one of {CORNERS}, got {corner!r}")
    j = 0 if corner == "front" else 2
    other = "rear" if corner == "front" else "front"
    k = 2 - j
    c_other, _ = critical_damping(quarter_car(corner=other), delay_s)
    c_own, f_own = critical_damping(quarter_car(corner=corner), delay_s)
    band = (0.7 * f_own, 1.4 * f_own) if math.isfinite(f_own) else (15.0, 400.0)
    base = BASE_DAMPING_N_S_PER_M.copy()
    base[k:k + 2] = np.minimum(base[k:k + 2], other_fraction * c_other)

    def damping(c: float) -> np.ndarray:
        d = base.copy()
        d[j] = d[j + 1] = c
        return d

    lo = 0.5 * c_own if math.isfinite(c_own) else 1000.0
    hi = float(c_hi_n_s_per_m)
    if _grows(corner, damping(lo), delay_s, delay_model, physics_hz, band):
        return math.nan
    if not _grows(corner, damping(hi), delay_s, delay_model, physics_hz, band):
        return math.inf
    while hi - lo > rel_tol * hi:
        mid = math.sqrt(lo * hi)
        if _grows(corner, damping(mid), delay_s, delay_model, physics_hz, band):
            hi = mid
        else:
            lo = mid
    return hi


def simulated_threshold(qc: QuarterCar, delay_s: float, dt_s: float = 1e-4, rel_tol: float = 0.002) -> float:
    """The quarter car's limit [N s/m] when integrated by :func:`simulate_quarter_car` at ``dt_s``:
    the smallest damping whose 1 s free response grows (bisection about the analytic value).
    Its difference from :func:`critical_damping` is the integration's, nothing else."""
    c_crit, f_crit = critical_damping(qc, delay_s)
    if math.isinf(c_crit):
        return math.inf

    def grows(c: float) -> bool:
        out = simulate_quarter_car(qc, c, delay_s, dt_s=dt_s, duration_s=1.0)
        return _late_growth(out["time_s"], out["travel_rate_mps"], (0.7 * f_crit, 1.4 * f_crit))

    lo, hi = 0.8 * c_crit, 1.25 * c_crit
    if grows(lo) or not grows(hi):
        raise ValueError(f"the simulated limit lies outside [0.8, 1.25] x the analytic {c_crit:.1f} N s/m")
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        if grows(mid):
            hi = mid
        else:
            lo = mid
    return hi
