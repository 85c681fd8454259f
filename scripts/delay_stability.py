"""Where the thesis's damper delay runs away: quarter-car root analysis against the kernel.

Prints, for delays 0-12 ms:

1. the analytic critical damping per corner (D-subdivision of the quasi-polynomial, with the
   Pade root-tracking cross-check) and the crossing frequency, for the static sprung share and
   for the body's apparent mass at the corner;
2. the same limit found by integration: the quarter car at 10 kHz, and the full 5-DOF kernel's
   small-amplitude limit (free decay after a 0.2 mm step grows or decays);
3. a direct check: the delayed quarter car integrated just below and above the critical damping;
4. the energy check: the net energy the damper absorbs over a free decay (negative = injected),
   on the quarter car and on the full kernel (a 2 mm step on a smooth road);
5. with ``--measured``: the kernel's runaway threshold on ``random_road``, per delay model
   (bisection on one corner's constant damping, the other at the thesis base), and how the
   3 ms rear runaway depends on the integration rate (10-80 kHz).

Usage::

    python scripts/delay_stability.py                       # 1-4 (about 20 s)
    python scripts/delay_stability.py --measured            # + 5 with the kernel's default delay model
    python scripts/delay_stability.py --measured --delay-model thesis command hydraulic
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from ridegym.agents.delay_stability import (
    CORNERS,
    critical_damping,
    critical_damping_pade,
    damper_energy_j,
    kernel_linear_threshold,
    max_root_real_part_hydraulic,
    measured_threshold,
    quarter_car,
    simulate_quarter_car,
    simulated_threshold,
)

DELAYS_MS = tuple(range(13))


def _fmt(c_n_s_per_m: float) -> str:
    return "none" if math.isinf(c_n_s_per_m) else ("base fails" if math.isnan(c_n_s_per_m) else f"{c_n_s_per_m / 1000:.3f}")


def analytic_table() -> dict[tuple[str, int], tuple[float, float]]:
    print("1. Quarter-car critical damping, thesis transport delay F = c sdot(t - tau), analytic")
    print("   (c_crit in N s/mm, crossing frequency in Hz; 'share': sprung mass m_t b/L front, m_t a/L rear;")
    print("   'apparent': 1/(1/m_t + a^2/Iyy) front, b rear, the body's mass as the wheel sees it at high frequency)")
    print(f"   {'tau ms':>6} | {'front share':>11} {'f Hz':>6} {'Pade':>8} {'apparent':>8} {'f Hz':>6}"
          f" | {'rear share':>10} {'f Hz':>6} {'Pade':>8} {'apparent':>8} {'f Hz':>6}")
    out = {}
    for tau_ms in DELAYS_MS:
        row = []
        for corner in CORNERS:
            qc = quarter_car(corner=corner)
            c, f = critical_damping(qc, tau_ms / 1000)
            cp, _ = critical_damping_pade(qc, tau_ms / 1000) if tau_ms else (math.inf, math.nan)
            ca, fa = critical_damping(quarter_car(corner=corner, sprung_mass="apparent"), tau_ms / 1000)
            out[(corner, tau_ms)] = (c, f)
            out[(corner + "_apparent", tau_ms)] = (ca, fa)
            row.append(f"{_fmt(c):>10} {f:6.1f} {_fmt(cp):>8} {_fmt(ca):>8} {fa:6.1f}")
        print(f"   {tau_ms:6d} | {row[0]} | {row[1]}")
    worst = max(max_root_real_part_hydraulic(quarter_car(corner=corner), float(c), tau_ms / 1000)
                for corner in CORNERS for tau_ms in DELAYS_MS[1:] for c in np.geomspace(100.0, 1e6, 40))
    print("   Other delay models, analytic: 'command' (the coefficient acts tau late, the force uses the present rate)")
    print("   leaves a constant damping unchanged: no critical damping. 'hydraulic' (tau F' + F = c sdot, a damper in")
    print(f"   series with a compliance) is passive: rightmost root over c = 0.1-1000 N s/mm, tau = 1-12 ms: {worst:.2f} 1/s")
    return out


def integration_table(table: dict) -> None:
    print("\n2. The same limit by integration (N s/mm): quarter car (apparent mass) by semi-implicit Euler at 10 kHz,")
    print("   and the full kernel (5-DOF, 10 kHz): free decay after a 0.2 mm step on a smooth road, the other corner")
    print("   at half its own critical damping (or base if lower); smallest damping whose oscillation grows")
    print(f"   {'tau ms':>6} | {'front apparent':>14} {'QC 10 kHz':>9} {'kernel':>8}"
          f" | {'rear apparent':>13} {'QC 10 kHz':>9} {'kernel':>8}")
    for tau_ms in DELAYS_MS:
        row = []
        for corner in CORNERS:
            ca = table[(corner + "_apparent", tau_ms)][0]
            qs = simulated_threshold(quarter_car(corner=corner, sprung_mass="apparent"), tau_ms / 1000)
            kl = kernel_linear_threshold(corner, tau_ms / 1000)
            row.append(f"{_fmt(ca):>8} {_fmt(qs):>9} {_fmt(kl):>8}")
        print(f"   {tau_ms:6d} | {row[0]:>34} | {row[1]:>33}", flush=True)


def _growth(travel: np.ndarray, dt_s: float) -> tuple[float, float]:
    """Amplitude ratio (last 0.1 s over 0.1-0.2 s) and frequency [Hz] from zero crossings."""
    n = int(round(0.1 / dt_s))
    late, early = np.abs(travel[-n:]).max(), np.abs(travel[n:2 * n]).max()
    seg = travel[-4 * n:]
    zc = np.flatnonzero(np.signbit(seg[:-1]) != np.signbit(seg[1:]))
    f = (zc.size - 1) / (2.0 * (zc[-1] - zc[0]) * dt_s) if zc.size > 2 else math.nan
    return late / early, f


def simulation_check(table: dict, tau_ms: int = 3, dt_s: float = 1e-4) -> None:
    print(f"\n3. Direct integration of the delayed quarter car (semi-implicit Euler, dt = {dt_s:g} s, tau = {tau_ms} ms,"
          " 1 mm initial travel, 1 s)")
    for corner in CORNERS:
        qc = quarter_car(corner=corner)
        c_crit, f_crit = table[(corner, tau_ms)]
        for factor in (0.97, 1.03):
            out = simulate_quarter_car(qc, factor * c_crit, tau_ms / 1000, dt_s=dt_s, duration_s=1.0)
            ratio, f = _growth(out["travel_m"], dt_s)
            print(f"   {corner:5s} c = {factor:.2f} c_crit = {factor * c_crit / 1000:.3f} N s/mm: amplitude x{ratio:.3g}"
                  f" over 0.8 s, oscillation {f:.1f} Hz (analytic crossing {f_crit:.1f} Hz)")


def energy_check(table: dict, tau_ms: int = 3) -> None:
    print(f"\n4. Energy the damper absorbs, integral of F_damper * sdot(t) (negative = injected), tau = {tau_ms} ms")
    dt = 1e-4
    for corner in CORNERS:
        qc = quarter_car(corner=corner)
        c_crit = table[(corner, tau_ms)][0]
        for c in (3000.0, 0.9 * c_crit, 1.1 * c_crit):
            out = simulate_quarter_car(qc, c, tau_ms / 1000, dt_s=dt, duration_s=0.25)
            e_delay = damper_energy_j(out["damper_force_n"], out["travel_rate_mps"], dt)
            out0 = simulate_quarter_car(qc, c, 0.0, dt_s=dt, duration_s=0.25)
            e0 = damper_energy_j(out0["damper_force_n"], out0["travel_rate_mps"], dt)
            print(f"   quarter car {corner:5s} c = {c / 1000:6.3f} N s/mm, 1 mm free decay over 0.25 s:"
                  f" {e_delay * 1000:+10.4g} mJ with the delay, {e0 * 1000:+.4g} mJ without")
    _kernel_energy(table, tau_ms)


def _kernel_energy(table: dict, tau_ms: int) -> None:
    from ridegym import simulate
    from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M
    from ridegym.physics.scenarios import Scenario

    scen = Scenario(name="free_decay", duration_s=1.5, step_height_m=0.002, step_rise_time_s=0.005, step_time_s=0.1)
    t0 = 0.1 + 1.4 / scen.speed_mps + 0.02  # after the rear wheel has climbed the step
    for corner in CORNERS:
        j = 0 if corner == "front" else 2
        c_crit = table[(corner, tau_ms)][0]
        for c in (0.9 * c_crit, 1.1 * c_crit):
            d = BASE_DAMPING_N_S_PER_M.copy()
            d[j] = d[j + 1] = c
            r = simulate(scen, damping=d, damper_delay_s=tau_ms / 1000)
            tr = r.trace
            after = tr["time_s"].to_numpy() >= t0
            e = damper_energy_j(tr[f"{corner}_damper_force_n"].to_numpy()[after],
                                tr[f"{corner}_travel_rate_mps"].to_numpy()[after], 1e-4)
            end = r.metrics["failure"] or "no failure"
            print(f"   kernel {corner:5s} c = {c / 1000:6.3f} N s/mm (other corner base), 2 mm step, free decay from"
                  f" {t0:.2f} s: {e * 1000:+.4g} mJ ({end} at {tr['time_s'].iloc[-1]:.3f} s)")


def measured_table(delay_models: list[str | None], table: dict) -> None:
    print("\n5. Kernel runaway threshold on random_road (smallest failing constant damping at one corner, the other")
    print("   at the thesis base 2.5/3.0 N s/mm; bisection to 0.025 N s/mm; N s/mm; 'base fails': the other corner's")
    print("   base damping alone ends the episode; 'none': no failure up to 30 N s/mm)")
    print(f"   {'model':>9} {'tau ms':>6} | {'front':>10} {'analytic':>9} | {'rear':>10} {'analytic':>9}"
          "   (analytic: the thesis form's critical damping; the other forms have none)")
    for model in delay_models:
        label = model if model is not None else "(default)"
        for tau_ms in DELAYS_MS:
            cells = []
            for corner in CORNERS:
                c = measured_threshold(corner, tau_ms / 1000, delay_model=model)
                analytic = table[(corner, tau_ms)][0] if model in (None, "thesis") else None
                cells.append(f"{_fmt(c):>10} {(_fmt(analytic) if analytic is not None else '-'):>9}")
            print(f"   {label:>9} {tau_ms:6d} | {cells[0]} | {cells[1]}", flush=True)


def rate_sensitivity(tau_ms: int = 3, model: str | None = None) -> None:
    from ridegym import simulate
    from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M

    print(f"\n6. random_road, rear damping c (front at base), tau = {tau_ms} ms, by integration rate: outcome, damper net")
    print("   energy over the episode (negative = injected), the share of time the rear tyre is unloaded and the")
    print("   rear travel rate's frequency over the last 0.2 s")
    kwargs = {} if model is None else {"delay_model": model}
    for c in (6300.0, 6500.0, 7000.0):
        for hz in (10_000, 20_000, 40_000, 80_000):
            d = BASE_DAMPING_N_S_PER_M.copy()
            d[2] = d[3] = c
            r = simulate("random_road", damping=d, damper_delay_s=tau_ms / 1000, physics_hz=hz, **kwargs)
            tr = r.trace
            e = damper_energy_j(tr["rear_damper_force_n"].to_numpy(), tr["rear_travel_rate_mps"].to_numpy(), 1.0 / hz)
            air = float(np.mean(tr["rear_tyre_force_n"].to_numpy() == 0.0))
            late = tr["rear_travel_rate_mps"].to_numpy()[-round(0.2 * hz):]
            zc = np.flatnonzero(np.signbit(late[:-1]) != np.signbit(late[1:]))
            f_late = (zc.size - 1) / (2.0 * (zc[-1] - zc[0]) / hz) if zc.size > 2 else math.nan
            end = f"{r.metrics['failure']} at {tr['time_s'].iloc[-1]:.2f} s" if r.metrics["failure"] else "no failure"
            print(f"   c = {c / 1000:.2f} N s/mm, {hz // 1000:2d} kHz: {end:28s} damper {e:+8.0f} J,"
                  f" rear unloaded {100 * air:4.1f} %, last 0.2 s at {f_late:.1f} Hz")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--measured", action="store_true", help="also run the kernel's runaway sweep on random_road")
    ap.add_argument("--delay-model", nargs="+", default=None,
                    help="delay models for the sweep (passed as simulate(delay_model=...)); None: not passed")
    args = ap.parse_args(argv)
    table = analytic_table()
    integration_table(table)
    simulation_check(table)
    energy_check(table)
    if args.measured:
        models = args.delay_model if args.delay_model else [None]
        measured_table(models, table)
        for model in models:
            rate_sensitivity(model=model)


if __name__ == "__main__":
    main()
