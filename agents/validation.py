"""Validate the ride model against the thesis (the checks of docs/MODEL.md section 13); write the
table and figures.

Runs every check from scratch (nothing is hard-coded but the thesis's printed numbers). Each check
is a function ``check_*(run) -> rows`` appending its rows (check, thesis value, ridegym value,
verdict, note) to ``run.rows``; :func:`run_validation` runs them in order and :func:`main` writes,
atomically (temp file in the same folder, then a rename):

* ``<out_dir>/validation_table.md``: the table, plus the per-rise-time / per-pressure /
  per-angle / per-delay detail tables;
* ``<out_dir>/figures/*.png``: step response, brake dive, frequency response, free response and
  energy, the 2-DOF Table 4-1 study and the 5-DOF trends.

``out_dir`` is ``results/validate/`` by default; ``--docs`` writes ``docs/validation_table.md``,
``docs/figures/`` and the copy in ``docs/MODEL.md`` instead.

Verdicts: "reproduced" when our number meets the thesis value (or, for a check the thesis gives no
number for, the requirement docs/MODEL.md section 13 states), "not reproduced" otherwise, "n.a."
when there is nothing to compare.

Usage: ``ridegym validate`` (about 20-40 s on one core once numba's cache is warm).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import scipy.linalg  # noqa: E402
from ridegym.agents.outputs import docs_dir, output_dir  # noqa: E402
from ridegym.agents.provenance import provenance_line  # noqa: E402
from ridegym.lookup_tables import TABLE_DIR  # noqa: E402
from scipy.optimize import minimize_scalar  # noqa: E402
from scipy.signal import lsim  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

from ridegym import __version__, make_scenario, simulate, simulate_batch, study  # noqa: E402
from ridegym.core.files import atomic_write, atomic_write_text  # noqa: E402
from ridegym.physics import dynamics as dyn  # noqa: E402
from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M, RideEngine  # noqa: E402
from ridegym.physics.params import VehicleParams  # noqa: E402
from ridegym.physics.roads import RoadProfile  # noqa: E402
from ridegym.physics.scenarios import BANK_PEAKS_DEG, BRAKE_PEAKS_BAR, STEP_RISE_TIMES_S, Scenario, ScenarioInputs  # noqa: E402

__all__ = ["CHECKS", "ValidationConfig", "main", "run_validation", "validation_markdown", "write_figures"]


@dataclass(frozen=True)
class ValidationConfig:
    """Settings of one validation run."""

    physics_hz: float = 10_000.0
    """integration rate of every run [Hz] (check 8 also runs twice this)"""
    grid_points: int = 41
    """log-spaced damping values 200-30000 N s/m scanned before each 1-D optimisation (check 6)"""
    freq_points: int = 28
    """sine-road frequencies 0.5-40 Hz of the frequency response (check 2)"""
    show_progress: bool = True
    """print one line per finished check"""


@dataclass
class _Run:
    """State shared by the checks of one run: settings, the rows and detail tables written so far,
    and the data a later check or the figures reuse (``data``)."""

    args: ValidationConfig
    figdir: Path = Path("figures")
    rows: list[dict] = field(default_factory=list)
    details: list[str] = field(default_factory=list)
    data: dict = field(default_factory=dict)
    t_start: float = field(default_factory=time.perf_counter)

    def __post_init__(self) -> None:
        self.hz = float(self.args.physics_hz)
        self.dt = 1.0 / self.hz
        self.P = VehicleParams()
        self.BASE = BASE_DAMPING_N_S_PER_M.copy()  # 2500 / 3000 compression / rebound, front and rear (thesis 4.1)

    def add(self, check: str, thesis: str, ours: str, verdict: str, note: str) -> None:
        self.rows.append(dict(check=check, thesis=thesis, ours=ours, verdict=verdict, note=note))

    def progress(self, msg: str) -> None:
        if self.args.show_progress:
            print(f"[{time.perf_counter() - self.t_start:6.1f} s] {msg}", flush=True)


def save_figure(fig, path: Path) -> None:
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110, bbox_inches="tight"))
    plt.close(fig)


def thesis_study(name: str) -> list[Scenario]:
    """``study(name)``; if it raises TypeError, the same sweep built here (see the report)."""
    try:
        return study(name)
    except TypeError as exc:  # study() passes name= to make_scenario, whose first parameter is name
        print(f"  note: study({name!r}) raised TypeError ({exc}); building the same sweep here")
        if name == "braking_sweep":
            return [make_scenario("braking", brake_peak_bar=p).replace(name=f"brake_{p:g}bar") for p in BRAKE_PEAKS_BAR]
        if name == "step_sweep":
            return [make_scenario("step", step_rise_time_s=r).replace(name=f"step_{r:.2f}s") for r in STEP_RISE_TIMES_S]
        if name == "banking_sweep":
            return [make_scenario("banking", bank_peak_deg=b).replace(name=f"bank_{b:g}deg") for b in BANK_PEAKS_DEG]
        raise


def mass_damping_stiffness(p: VehicleParams, c_front: float, c_rear: float):
    """Linear M, C, K in q = [z, theta, z_fu, z_ru] (kernel conventions, zero bank, no stops)."""
    a, b = p.cog_to_front_axle_m, p.cog_to_rear_axle_m
    m = np.diag([p.sprung_mass_kg, p.pitch_inertia_kg_m2, p.front_unsprung_mass_kg, p.rear_unsprung_mass_kg])

    def corner_matrix(kf, kr, ktf, ktr):
        return np.array([
            [kf + kr, kf * a - kr * b, -kf, -kr],
            [kf * a - kr * b, kf * a * a + kr * b * b, -kf * a, kr * b],
            [-kf, -kf * a, kf + ktf, 0.0],
            [-kr, kr * b, 0.0, kr + ktr],
        ])

    k = corner_matrix(p.front_spring_n_per_m, p.rear_spring_n_per_m, p.front_tyre_stiffness_n_per_m,
                      p.rear_tyre_stiffness_n_per_m)
    c = corner_matrix(c_front, c_rear, p.front_tyre_damping_n_s_per_m, p.rear_tyre_damping_n_s_per_m)
    return m, c, k


def inputs_with_road(base: Scenario, p: VehicleParams, heights_of_x) -> ScenarioInputs:
    """``base`` built for ``p``, its road replaced by ``heights_of_x(x)`` on the same grid."""
    built = base.build(p.wheelbase_m)
    road = built.road
    x = road.start_m + road.dx_m * np.arange(road.heights_m.size)
    new = RoadProfile(road.start_m, road.dx_m, heights_of_x(x), "custom")
    return ScenarioInputs(road=new, series=built.series, duration_s=built.duration_s, scenario=base)


def fmt(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}f}"



def check_static_equilibrium(run: _Run) -> list[dict]:
    """1. static equilibrium: the engine's solved start state (``RideEngine.load``, by
    ``dynamics.static_offsets``) carries the weight on its tyres, read at the start itself (the
    loads the reset's observation reports), and nothing moves from it over 5 s."""
    BASE = run.BASE
    P = run.P
    add = run.add
    hz = run.hz
    progress = run.progress
    first = len(run.rows)
    weight = P.total_mass_kg * P.gravity_m_per_s2
    static_results = []
    for bank_deg in (0.0, 30.0):
        base = Scenario(name="rest", duration_s=5.0)
        built = base.build(P.wheelbase_m)
        series = built.series.copy()
        series[:, 1] = math.radians(bank_deg)  # bank held from t = 0 (thesis bank model: springs x cos)
        inputs = ScenarioInputs(road=built.road, series=series, duration_s=5.0, scenario=base)
        eng = RideEngine(1, P, hz, hz)
        eng.load(0, inputs, BASE)
        q0 = eng.state[0, dyn.S_Z:dyn.S_ZRU + 1].copy()
        # the tyre loads of the solved start, before any step (what a reset observes)
        loads_start = (float(eng.state[0, dyn.S_FTF]), float(eng.state[0, dyn.S_FTR]))
        eng.advance(substeps=int(round(5.0 * hz)))
        loads_end = (float(eng.state[0, dyn.S_FTF]), float(eng.state[0, dyn.S_FTR]))
        load_sum_start, load_sum_end = sum(loads_start), sum(loads_end)
        q1 = eng.state[0, dyn.S_Z:dyn.S_ZRU + 1]
        drift = float(np.max(np.abs(q1 - q0)))
        vel = float(np.max(np.abs(eng.state[0, dyn.S_VZ:dyn.S_VRU + 1])))
        static_results.append(dict(bank_deg=bank_deg, loads_start_n=loads_start, loads_end_n=loads_end,
                                   drift=drift, velocity=vel, q0=q0))
        ok = (abs(load_sum_start - weight) < 1e-6 * weight and abs(load_sum_end - weight) < 1e-6 * weight
              and drift < 1e-9 and vel < 1e-9)
        add(
            f"1{'ab'[int(bank_deg > 0)]} static equilibrium, {bank_deg:g} deg bank held",
            f"tyre loads sum to the weight {weight:.2f} N; no drift at rest",
            f"sum at the start {load_sum_start:.6f} N (error {load_sum_start - weight:+.1e} N), after 5 s "
            f"{load_sum_end:.6f} N (error {load_sum_end - weight:+.1e} N); max |q(5 s) - q(0)| = {drift:.1e} "
            f"m or rad, max |v| = {vel:.1e}",
            "reproduced" if ok else "not reproduced",
            "flat road, base damping, 5 s; start state from dynamics.static_offsets, its tyre loads read before the "
            "first step" + ("" if bank_deg == 0 else f" (body sinks z = {q0[0] * 1000:.2f} mm: springs scaled by cos(bank))"),
        )
    progress("1 static equilibrium")
    run.data.update(weight=weight, static_equilibrium=static_results)
    return run.rows[first:]


def check_natural_frequencies(run: _Run) -> list[dict]:
    """2. natural frequencies, modes, FRF."""
    BASE = run.BASE
    P = run.P
    add = run.add
    args = run.args
    dt = run.dt
    hz = run.hz
    progress = run.progress
    first = len(run.rows)
    M, _, K = mass_damping_stiffness(P, 0.0, 0.0)
    w2, phi = scipy.linalg.eigh(K, M)  # M-orthonormal mode shapes
    f_eig = np.sqrt(w2) / (2 * np.pi)
    dof_names = ("heave", "pitch", "front wheel", "rear wheel")
    share = phi**2 * np.diag(M)[:, None]  # kinetic-energy share of each DOF in each mode
    mode_names = []
    for k in range(4):
        j = int(np.argmax(share[:, k]))
        if j >= 2:
            mode_names.append(f"{dof_names[j]} hop")
        else:
            node = -phi[0, k] / phi[1, k]  # distance ahead of the CoG where the body does not move
            mode_names.append(f"{'bounce' if abs(node) > P.wheelbase_m / 2 else 'pitch'} (node {node:+.2f} m)")
    # free response, zero damping everywhere, each mode excited alone in its own slot
    p0 = P.replace(front_tyre_damping_n_s_per_m=0.0, rear_tyre_damping_n_s_per_m=0.0, bump_stop_damping_n_s_per_m=0.0)
    t_free = 3.0
    n_free = int(round(t_free * hz))
    rest = Scenario(name="free", duration_s=t_free).build(P.wheelbase_m)
    eng = RideEngine(4, p0, hz, hz, trace_steps=n_free)
    amp = np.zeros((4, 4))
    for k in range(4):
        lever = np.array([1.0, P.wheelbase_m, 1.0, 1.0])
        amp[:, k] = 1e-3 * phi[:, k] / np.max(np.abs(phi[:, k] * lever))  # 1 mm largest displacement
    for k in range(4):
        eng.load(k, rest, np.zeros(4))
        eng.state[k, dyn.S_Z:dyn.S_ZRU + 1] += amp[:, k]
    eng.advance(substeps=n_free)
    pos_cols = ["heave_m", "pitch_rad", "front_wheel_m", "rear_wheel_m"]
    f_sim = np.zeros(4)
    modal_traces = []
    for k in range(4):
        tr = eng.trace_frame(k)
        eta = tr[pos_cols].to_numpy() @ (M @ phi[:, k])
        s = np.signbit(eta)
        idx = np.flatnonzero(s[1:] != s[:-1])
        tz = tr["time_s"].to_numpy()[idx] + dt * eta[idx] / (eta[idx] - eta[idx + 1])
        f_sim[k] = (len(tz) - 1) / (2.0 * (tz[-1] - tz[0]))
        modal_traces.append((tr["time_s"].to_numpy(), eta / np.max(np.abs(eta))))
    rel = np.abs(f_sim / f_eig - 1.0)
    add(
        "2a natural frequencies and modes (eigen of M, K) vs free response",
        "not printed for the 5-DOF model (the quarter-car Eq 4-30 example prints 4.398 Hz)",
        "; ".join(f"{n}: {fe:.3f} Hz eigen / {fs:.3f} Hz sim" for n, fe, fs in zip(mode_names, f_eig, f_sim)),
        "reproduced" if rel.max() < 5e-3 else "not reproduced",
        f"max relative difference {rel.max():.1e}; zero damping, 1 mm initial displacement along each "
        f"M-orthonormal mode, frequency from the modal coordinate's zero crossings over {t_free:g} s; "
        f"Iyy = {P.pitch_inertia_kg_m2:g} kg m^2 (thesis default)",
    )
    # linear frequency response on sine roads (compression = rebound damping so the model is linear)
    c_lin = 0.5 * (BASE[0] + BASE[1])
    M, C, K = mass_damping_stiffness(P, c_lin, c_lin)
    freqs = np.geomspace(0.5, 40.0, args.freq_points)
    speed = 20.0
    road_amp = 0.3e-3
    t_frf = 6.0
    base = Scenario(name="sine", duration_s=t_frf, speed_mps=speed)
    eng = RideEngine(len(freqs), P, hz, hz)
    for i, f in enumerate(freqs):
        inputs = inputs_with_road(
            base, P, lambda x, f=f: np.where(x > 0.0, road_amp * np.sin(2 * np.pi * f * x / speed), 0.0)
        )
        eng.load(i, inputs, np.full(4, c_lin))
    every = 5
    n_chunks = int(round(t_frf * hz)) // every
    force = np.empty((n_chunks, len(freqs)))
    for j in range(n_chunks):
        eng.advance(substeps=every)
        force[j] = eng.state[:, dyn.S_FTF]
    t_force = (np.arange(n_chunks) + 1) * every * dt - dt  # force of the last substep of each chunk
    keep = t_force >= 3.0  # steady state
    mag_sim = np.zeros(len(freqs))
    for i, f in enumerate(freqs):
        w = 2 * np.pi * f
        X = np.c_[np.sin(w * t_force[keep]), np.cos(w * t_force[keep]), np.ones(keep.sum())]
        coef = np.linalg.lstsq(X, force[keep, i], rcond=None)[0]
        mag_sim[i] = math.hypot(coef[0], coef[1]) / road_amp
    lift_frf = max(float(eng.metrics(i)["front_liftoff_time_s"]) + float(eng.metrics(i)["rear_liftoff_time_s"])
                   for i in range(len(freqs)))
    f_dense = np.geomspace(0.3, 60.0, 600)
    mag_an_dense = np.zeros(f_dense.size)

    def analytic_front_tyre(f):
        w = 2 * np.pi * f
        ztf = P.front_tyre_stiffness_n_per_m + 1j * w * P.front_tyre_damping_n_s_per_m
        ztr = P.rear_tyre_stiffness_n_per_m + 1j * w * P.rear_tyre_damping_n_s_per_m
        uf, ur = 1.0, np.exp(-1j * w * P.wheelbase_m / speed)  # rear wheel follows L / v later
        q = np.linalg.solve(K - w * w * M + 1j * w * C, np.array([0, 0, ztf * uf, ztr * ur]))
        return abs(ztf * (uf - q[2]))

    mag_an = np.array([analytic_front_tyre(f) for f in freqs])
    mag_an_dense = np.array([analytic_front_tyre(f) for f in f_dense])
    frf_err = np.abs(mag_sim / mag_an - 1.0)
    add(
        "2b frequency response: front tyre dynamic load / road amplitude",
        "analytic linear transfer function (docs/MODEL.md section 13, check 2)",
        f"max relative error {frf_err.max():.2%} over {freqs[0]:.1f}-{freqs[-1]:.0f} Hz "
        f"(peak {mag_sim.max() / 1000:.0f} kN/m at {freqs[np.argmax(mag_sim)]:.1f} Hz)",
        "reproduced" if frf_err.max() < 0.02 and lift_frf == 0 else "not reproduced",
        f"sine roads {road_amp * 1000:g} mm at {speed:g} m/s, damping {c_lin:g} N s/m both ways (linear), "
        f"rear input delayed L/v; amplitude fitted over 3-{t_frf:g} s; no lift-off (max {lift_frf:g} s)",
    )
    progress("2 natural frequencies and frequency response")
    run.data.update(amp=amp, c_lin=c_lin, f_dense=f_dense, f_eig=f_eig, f_sim=f_sim, freqs=freqs, frf_err=frf_err,
                    mag_an_dense=mag_an_dense, mag_sim=mag_sim, modal_traces=modal_traces, mode_names=mode_names,
                    p0=p0, pos_cols=pos_cols, road_amp=road_amp, s=s, speed=speed, tr=tr)
    return run.rows[first:]


def check_eq_4_29_4_30(run: _Run) -> list[dict]:
    """3. thesis Eq 4-29 / 4-30."""
    add = run.add
    progress = run.progress
    first = len(run.rows)
    def ride_zeta_fn(ks, ku, cs, ms, mu):
        kr = 1.0 / (1.0 / ks + 1.0 / ku)  # series ride rate
        return cs / (2.0 * math.sqrt(kr * (ms + mu))), math.sqrt(kr / (ms + mu)) / (2 * math.pi), kr

    def quarter_car_eigen(ks, ku, cs, cu, ms, mu):
        """Body (lower-frequency) mode of the linear 2-DOF quarter car: (f_n [Hz], zeta) or None if overdamped."""
        A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-ks / ms, ks / ms, -cs / ms, cs / ms],
                      [ks / mu, -(ks + ku) / mu, cs / mu, -(cs + cu) / mu]])
        lam = np.linalg.eigvals(A)
        osc = sorted([x for x in lam if x.imag > 1e-9], key=abs)
        real = sorted([x.real for x in lam if abs(x.imag) <= 1e-9], key=abs)
        if len(osc) == 2:
            return abs(osc[0]) / (2 * np.pi), -osc[0].real / abs(osc[0]), osc[1]
        return None, real, osc[0] if osc else None

    z195, f195, kr195 = ride_zeta_fn(195_000, 400_000, 6000, 82.5, 18)
    z95, f95, kr95 = ride_zeta_fn(95_000, 400_000, 6000, 82.5, 18)
    add(
        "3a Eq 4-29/4-30 worked example as printed (Ks = 195 kN/m)",
        "zeta 1.08, f_n 4.398 Hz (series rate printed as 76 767.68 N/m)",
        f"zeta {z195:.3f}, f_n {f195:.3f} Hz (series rate {kr195:,.2f} N/m)",
        "reproduced" if abs(z195 - 1.08) < 0.005 and abs(f195 - 4.398) < 0.002 else "not reproduced",
        "the printed figures do not follow from the printed 195 kN/m spring",
    )
    add(
        "3b Eq 4-29/4-30 worked example with Ks = 95 kN/m",
        "zeta 1.08, f_n 4.398 Hz",
        f"zeta {z95:.3f}, f_n {f95:.3f} Hz (series rate {kr95:,.2f} N/m)",
        "reproduced" if abs(z95 - 1.08) < 0.005 and abs(f95 - 4.398) < 0.002 else "not reproduced",
        "95 kN/m in series with the 400 kN/m tyre gives the printed 76 767.68 N/m: the arithmetic used 95 kN/m",
    )
    for cs, claim in ((3000.0, "3000 N s/m: no ratio printed"), (6000.0, "6000 N s/m: ratio 1.08 stated")):
        z, f, _ = ride_zeta_fn(38_640, 400_000, cs, 82.5, 18)
        fe, ze, hop = quarter_car_eigen(38_640, 400_000, cs, 400.0, 82.5, 18)
        f_und = quarter_car_eigen(38_640, 400_000, 0.0, 0.0, 82.5, 18)[0]
        eig = (f"eigen body mode {fe:.3f} Hz, zeta {ze:.3f}" if fe is not None
               else "eigen body mode overdamped (real roots " + ", ".join(f"{r:.1f}" for r in ze) + " 1/s)")
        if cs == 6000:
            verdict = "reproduced" if abs(z - 1.08) < 0.02 else "not reproduced"
        else:
            verdict = "n.a."
        add(
            f"3{'cd'[int(cs > 3000)]} Eq 4-29/4-30, thesis 2-DOF (Kf 38 640, Ku 400 000, ms 82.5, mu 18), Cs {cs:g}",
            claim,
            f"Eq 4-29 zeta {z:.3f}, Eq 4-30 f_n {f:.3f} Hz; {eig}; wheel hop {abs(hop) / (2 * np.pi):.1f} Hz; "
            f"undamped body mode {f_und:.3f} Hz",
            verdict,
            "Eq 4-29/4-30 use the series rate on ms + mu, a rough estimate; the eigenvalues of the linear "
            "2-DOF model (Cu = 400 N s/m) are the exact figures",
        )
    progress("3 Eq 4-29/4-30")
    run.data.update(cs=cs)
    return run.rows[first:]


def check_energy(run: _Run) -> list[dict]:
    """4. energy with zero damping."""
    P = run.P
    add = run.add
    dt = run.dt
    hz = run.hz
    progress = run.progress
    amp = run.data['amp']
    p0 = run.data['p0']
    pos_cols = run.data['pos_cols']
    first = len(run.rows)
    # all four modes at once (each at 2 mm largest displacement), zero damping everywhere
    t_energy = 5.0
    n_energy = int(round(t_energy * hz))
    eng = RideEngine(1, p0, hz, hz, trace_steps=n_energy)
    eng.load(0, Scenario(name="free", duration_s=t_energy).build(P.wheelbase_m), np.zeros(4))
    eng.state[0, dyn.S_Z:dyn.S_ZRU + 1] += 2.0 * amp.sum(axis=1)
    eng.advance(substeps=n_energy)
    tr = eng.trace_frame(0)
    q = tr[pos_cols].to_numpy()
    v = (q[2:] - q[:-2]) / (2 * dt)  # central difference: second order at the trace samples
    qm = q[1:-1]
    z, th, zfu, zru = qm.T
    g = P.gravity_m_per_s2
    a_, b_ = P.cog_to_front_axle_m, P.cog_to_rear_axle_m
    travel_f = zfu - (z + a_ * th)
    travel_r = zru - (z - b_ * th)
    defl_f = P.front_tyre_static_deflection_m + tr["road_front_m"].to_numpy()[1:-1] - zfu
    defl_r = P.rear_tyre_static_deflection_m + tr["road_rear_m"].to_numpy()[1:-1] - zru
    kinetic = 0.5 * (P.sprung_mass_kg * v[:, 0] ** 2 + P.pitch_inertia_kg_m2 * v[:, 1] ** 2
                     + P.front_unsprung_mass_kg * v[:, 2] ** 2 + P.rear_unsprung_mass_kg * v[:, 3] ** 2)
    potential = (0.5 * P.front_spring_n_per_m * (P.front_sag_m + travel_f) ** 2
                 + 0.5 * P.rear_spring_n_per_m * (P.rear_sag_m + travel_r) ** 2
                 + 0.5 * P.front_tyre_stiffness_n_per_m * np.maximum(defl_f, 0.0) ** 2
                 + 0.5 * P.rear_tyre_stiffness_n_per_m * np.maximum(defl_r, 0.0) ** 2
                 + g * (P.sprung_mass_kg * z + P.front_unsprung_mass_kg * zfu + P.rear_unsprung_mass_kg * zru))
    static_energy = (0.5 * P.front_spring_n_per_m * P.front_sag_m**2 + 0.5 * P.rear_spring_n_per_m * P.rear_sag_m**2
                     + 0.5 * P.front_tyre_stiffness_n_per_m * P.front_tyre_static_deflection_m**2
                     + 0.5 * P.rear_tyre_stiffness_n_per_m * P.rear_tyre_static_deflection_m**2)
    e_dyn = kinetic + potential - static_energy  # energy above static equilibrium [J]
    e0 = e_dyn[0]
    e_dev = (e_dyn - e0) / e0
    win = int(0.5 * hz)
    e_drift = (e_dyn[-win:].mean() - e_dyn[:win].mean()) / e0
    stops_or_lift = eng.metrics(0)
    add(
        "4 energy with zero damping",
        "conserved to integration accuracy (docs/MODEL.md section 13, check 4)",
        f"max |E - E0| / E0 = {np.abs(e_dev).max():.1e}; drift (last 0.5 s vs first 0.5 s) {e_drift:+.1e}",
        "reproduced" if np.abs(e_dev).max() < 1e-3 and abs(e_drift) < 1e-4 else "not reproduced",
        f"all four modes excited (E0 = {e0:.3f} J above static), {t_energy:g} s at {hz:g} Hz, semi-implicit Euler, "
        f"velocities by central differences; no lift-off or stop contact "
        f"({float(stops_or_lift['front_liftoff_time_s']) + float(stops_or_lift['front_bump_stop_time_s']):g} s)",
    )
    progress("4 energy")
    run.data.update(e0=e0, e_dev=e_dev, g=g, tr=tr)
    return run.rows[first:]


def check_brake_dive(run: _Run) -> list[dict]:
    """5. brake dive."""
    BASE = run.BASE
    P = run.P
    add = run.add
    hz = run.hz
    progress = run.progress
    g = run.data['g']
    weight = run.data['weight']
    first = len(run.rows)
    pressures = np.arange(0.0, 15.0, 1.0)
    dive = []
    dive_traces = {}
    for pb in pressures:
        sc = Scenario(name=f"dive_{pb:g}", duration_s=3.5, brake_peak_bar=float(pb))  # smooth road, thesis trapezoid
        res = simulate(sc, damping=BASE, params=P, physics_hz=hz)
        trd = res.trace
        assert trd is not None  # recorded (record_trace=True)
        hold = (trd["time_s"] >= 1.0) & (trd["time_s"] <= 2.0)
        travel_hold = float(trd["front_travel_m"][hold].mean()) if hold.any() else float("nan")
        dive.append(dict(
            brake_pressure_bar=pb,
            front_travel_hold_mm=travel_hold * 1000,
            front_travel_max_mm=float(trd["front_travel_m"].max()) * 1000,
            rear_liftoff_s=res.metrics["rear_liftoff_time_s"],
            failure=res.metrics["failure"],
            ended_s=res.metrics["duration_s"],
            travel_at_end_mm=float(trd["front_travel_m"].iloc[-1]) * 1000,
        ))
        if pb in (6.0, 10.0, 12.0):
            dive_traces[pb] = trd
    dive = pd.DataFrame(dive)
    per_bar_qs = P.brake_load_transfer_per_bar_n / P.front_spring_n_per_m * 1000  # mm/bar, quasi-static
    lift_bar = P.rear_static_tyre_load_n / P.brake_load_transfer_per_bar_n

    def slope_at(pb):
        d = dive.set_index("brake_pressure_bar")
        if d.loc[pb - 1, "failure"] == "" and pb + 1 in d.index and d.loc[pb + 1, "failure"] == "":
            return (d.loc[pb + 1, "front_travel_hold_mm"] - d.loc[pb - 1, "front_travel_hold_mm"]) / 2.0
        return float("nan")

    s6 = slope_at(6.0)
    d12 = dive.set_index("brake_pressure_bar").loc[12.0]
    first_fail = dive.loc[dive["failure"] != "", "brake_pressure_bar"]
    first_fail = float(first_fail.min()) if len(first_fail) else None
    need_force = 0.005 * P.front_spring_n_per_m * P.wheelbase_m / P.cog_height_m  # N/bar for 5 mm/bar
    add(
        "5a brake dive: front travel per bar",
        "about 5 mm/bar (4.8.6.4)",
        f"{s6:.2f} mm/bar at 6 bar (slope); secant "
        f"{dive.set_index('brake_pressure_bar').loc[6.0, 'front_travel_hold_mm'] / 6:.2f} mm/bar; quasi-static "
        f"F_bf h / (L Kf) = {per_bar_qs:.2f} mm/bar",
        "reproduced" if abs(s6 - 5.0) < 1.0 else "not reproduced",
        f"corrected Eq 4-52 gives {P.brake_force_per_bar_n:.1f} N/bar (2 discs x 2 faces, R = "
        f"{P.front_tyre_rolling_radius_m:.3f} m), load transfer {P.brake_load_transfer_per_bar_n:.1f} N/bar on "
        f"Kfseff {P.front_spring_n_per_m:,.0f} N/m; 5 mm/bar would need {need_force:,.0f} N/bar of brake force "
        f"({need_force * 12 / (P.total_mass_kg * g):.1f} g at 12 bar): no brake gain with this spring and "
        "geometry can give it. Parameters not tuned.",
    )
    if d12["failure"]:
        ours12 = (f"run ends at {d12['ended_s']:.2f} s ({d12['failure']}): {d12['travel_at_end_mm']:.1f} mm of front "
                  f"travel then; slope at 12 bar not defined")
    else:
        ours12 = f"{d12['front_travel_hold_mm']:.1f} mm; slope {slope_at(12.0):.2f} mm/bar"
    add(
        "5b brake dive at 12 bar",
        "105-110 mm logged at Knock Hill; the thesis model reaches the 100 mm bump stop",
        ours12,
        "reproduced" if (not d12["failure"] and 100 <= d12["front_travel_hold_mm"] <= 115) else "not reproduced",
        f"reaching 105 mm would need {0.105 * P.front_spring_n_per_m:,.0f} N of load transfer, "
        f"{0.105 * P.front_spring_n_per_m / weight:.1f} x the bike's weight; the rear tyre unloads at {lift_bar:.1f} bar "
        f"(static rear load {P.rear_static_tyre_load_n:.0f} N = transfer)"
        + (f": beyond it the rear wheel lifts (stoppie) and the run ends 0.5 s later; first failing peak "
           f"{first_fail:g} bar" if first_fail is not None else ", beyond the 14 bar studied")
        + "; smooth road, base damping, mean over 1-2 s of the hold",
    )
    # the logged-dive preset (docs/MODEL.md section 11): one parameter fitted to this anchor
    from ridegym.agents.calibration import LOGGED_FORK_TRAVEL_M, hold_fork_travel_m

    preset = VehicleParams.preset("knock_hill_2013")
    travel = {bar: hold_fork_travel_m(preset, bar) * 1000 for bar in (6.0, 12.0)}
    thesis_travel = {bar: hold_fork_travel_m(VehicleParams.preset("thesis"), bar) * 1000 for bar in (6.0, 12.0)}
    lo, hi = (1000 * x for x in LOGGED_FORK_TRAVEL_M)
    add(
        "5c brake dive at 12 bar, knock_hill_2013 preset (fork travel from full extension)",
        "105-110 mm logged at Knock Hill (4.5, Figure 4-42)",
        f"{travel[12.0]:.1f} mm at 12 bar, {travel[6.0]:.1f} mm at 6 bar (thesis parameters: {thesis_travel[12.0]:.1f} "
        f"and {thesis_travel[6.0]:.1f} mm)",
        "reproduced" if lo <= travel[12.0] <= hi else "not reproduced",
        f"fitted, one parameter: both fork springs x {preset.fork_spring_left_n_per_m / P.fork_spring_left_n_per_m:.4f} "
        f"({preset.fork_spring_left_n_per_m + preset.fork_spring_right_n_per_m:,.0f} N/m along the fork, wheel rate "
        f"{preset.front_spring_n_per_m:,.0f} N/m), with the caster projection and the pro-dive force on; the "
        "braking scenario (road 2), base damping, mean over the 0.75-2.0 s hold; `python -m ridegym.agents.calibration`",
    )
    progress("5 brake dive")
    run.data.update(dive=dive, dive_traces=dive_traces, lift_bar=lift_bar, per_bar_qs=per_bar_qs)
    return run.rows[first:]


def check_table_4_1(run: _Run) -> list[dict]:
    """6. Table 4-1 (2-DOF step)."""
    add = run.add
    args = run.args
    details = run.details
    dt = run.dt
    hz = run.hz
    progress = run.progress
    first = len(run.rows)
    t41 = pd.read_csv(TABLE_DIR / "thesis_table_4_1.csv")
    two_dof: dict[str, Any] = dict(
        sprung_mass_kg=165.0, cog_to_front_axle_m=0.7, cog_to_rear_axle_m=0.7, pitch_inertia_model="point_masses",
        fork_spring_left_n_per_m=19_320.0, fork_spring_right_n_per_m=19_320.0,
        front_tyre_stiffness_n_per_m=400_000.0, front_tyre_damping_n_s_per_m=400.0, front_unsprung_mass_kg=18.0,
        # the thesis's 2-DOF (Eq 4-4) has no travel stops: put them out of reach
        front_compression_limit_m=0.3, front_rebound_limit_m=0.3, rear_compression_limit_m=0.3, rear_rebound_limit_m=0.3,
    )
    # "linear": the thesis's 2-DOF tyre never leaves the road; a larger g only preloads the tyre (the dynamics
    # about static equilibrium do not depend on g), so the kernel's max(0, F) never acts
    variants = {
        "linear": VehicleParams(**two_dof, gravity_m_per_s2=500.0),
        "lift-off": VehicleParams(**two_dof),
    }
    grid = np.geomspace(200.0, 30_000.0, args.grid_points)
    opt: dict[str, list[dict]] = {name: [] for name in variants}
    brent_worse = 0
    for name, pv in variants.items():
        eng = RideEngine(grid.size, pv, hz, hz)
        for rt in t41["rise_time_s"]:
            sc = make_scenario("step", step_rise_time_s=float(rt))

            def grip(c, sc=sc, pv=pv):
                m = simulate(sc, damping=[c] * 4, params=pv, physics_hz=hz, record_trace=False).metrics
                return (m["front_grip_index"] if not m["failure"] else 0.0), m

            ms = simulate_batch(sc, np.repeat(grid[:, None], 4, axis=1), params=pv, engine=eng)
            g_grid = np.array([m["front_grip_index"] if not m["failure"] else 0.0 for m in ms])
            i = int(np.argmax(g_grid))
            lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
            r = minimize_scalar(lambda c: -grip(c)[0], bounds=(lo, hi), method="bounded", options=dict(xatol=1.0))
            c_best, g_best = (r.x, -r.fun) if -r.fun >= g_grid[i] else (grid[i], g_grid[i])
            if name == "linear":  # the plain bounded search over the whole range, as a cross-check
                r_full = minimize_scalar(lambda c: -grip(c)[0], bounds=(200.0, 30_000.0), method="bounded",
                                         options=dict(xatol=1.0))
                brent_worse += int(-r_full.fun < g_best - 1e-3)
            g3000, m3000 = grip(3000.0)
            fail3000 = m3000["failure"]
            g6109, _ = grip(6109.0)
            opt[name].append(dict(rise_time_s=float(rt), best_damping_nspm=c_best, best_grip=g_best, grip_3000=g3000,
                                  grip_6109=g6109, liftoff_3000_s=m3000["front_liftoff_time_s"], failure_3000=fail3000,
                                  failures_in_grid=int(sum(bool(m["failure"]) for m in ms))))
    lin = pd.DataFrame(opt["linear"])
    lof = pd.DataFrame(opt["lift-off"])
    # independent cross-check of the emulation: thesis Eq 4-4 solved with scipy.signal.lsim
    ms_, mu_, ks_, ku_, cu_ = 82.5, 18.0, 38_640.0, 400_000.0, 400.0

    def lsim_grip(cs, rt, duration=5.0, t0=make_scenario("step").step_time_s):
        A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-ks_ / ms_, ks_ / ms_, -cs / ms_, cs / ms_],
                      [ks_ / mu_, -(ks_ + ku_) / mu_, cs / mu_, -(cs + cu_) / mu_]])
        B = np.array([[0, 0], [0, 0], [0, 0], [ku_ / mu_, cu_ / mu_]])
        t = np.arange(int(round(duration * hz))) * dt
        u = 0.1 * np.clip((t - t0) / rt, 0, 1)
        ud = np.where((t >= t0) & (t < t0 + rt), 0.1 / rt, 0.0)
        _, y, _ = lsim((A, B, np.eye(4), np.zeros((4, 2))), np.c_[u, ud], t)
        ft = ku_ * (u - y[:, 1]) + cu_ * (ud - y[:, 3])
        return 1000.0 / np.sqrt(np.mean((ft - ft.mean()) ** 2))

    cross = [(rt, lsim_grip(3000.0, rt), float(lin.loc[lin["rise_time_s"] == rt, "grip_3000"].iloc[0])) for rt in (0.2, 0.04)]
    cross_err = max(abs(k / l - 1) for _, l, k in cross)
    add(
        "6a 2-DOF emulation: kernel vs thesis Eq 4-4 solved independently",
        "n.a. (consistency of the emulation)",
        "; ".join(f"{rt:g} s: kernel {k:.4f} / lsim {l:.4f}" for rt, l, k in cross),
        "reproduced" if cross_err < 5e-3 else "not reproduced",
        f"front grip index at 3000 N s/m; max relative difference {cross_err:.1e}. Emulation: point masses, a = b "
        "= 0.7 m, 165 kg (82.5 kg on the front), Kf 2 x 19 320, tyre 400 000 / 400, 18 kg, stops out of reach",
    )
    rt_arr = lin["rise_time_s"].to_numpy()
    rho_lin = spearmanr(rt_arr, lin["best_damping_nspm"]).statistic
    rho_lof = spearmanr(rt_arr, lof["best_damping_nspm"]).statistic
    c02, c004 = lin["best_damping_nspm"].iloc[0], lin["best_damping_nspm"].iloc[-1]
    th02, th004 = t41["speed_optimised_damping_nsmm"].iloc[0] * 1000, t41["speed_optimised_damping_nsmm"].iloc[-1] * 1000
    add(
        "6b Table 4-1 trend: best constant damping vs rise time",
        f"falls: {th02 / 1000:.3f} N s/mm at 0.20 s to {th004 / 1000:.3f} at 0.04 s",
        f"{c02 / 1000:.3f} N s/mm at 0.20 s to {c004 / 1000:.3f} at 0.04 s (Spearman rho vs rise time "
        f"{rho_lin:+.2f}); with tyre lift-off {lof['best_damping_nspm'].iloc[0] / 1000:.3f} to "
        f"{lof['best_damping_nspm'].iloc[-1] / 1000:.3f} (rho {rho_lof:+.2f})",
        "reproduced" if c004 < c02 and rho_lin > 0.5 else "not reproduced",
        "direction only: the optimum falls as the rise time shortens. Per-rise-time values in the detail table",
    )
    ratio_opt = c02 / th02
    add(
        "6c Table 4-1 values: best damping",
        f"{th02 / 1000:.3f} N s/mm at 0.20 s; {th004 / 1000:.3f} at 0.04 s",
        f"{c02 / 1000:.3f} and {c004 / 1000:.3f} N s/mm ({ratio_opt:.2f} and {c004 / th004:.2f} x thesis)",
        "reproduced" if abs(ratio_opt - 1) < 0.25 and abs(c004 / th004 - 1) < 0.25 else "not reproduced",
        f"grid of {grid.size} values 200-30 000 N s/m then scipy bounded search between neighbours; the plain "
        f"bounded search over 200-30 000 found a worse local optimum at {brent_worse} of {len(rt_arr)} rise times",
    )
    g3_02, g3_004 = lin["grip_3000"].iloc[0], lin["grip_3000"].iloc[-1]
    tg3_02, tg3_004 = t41["baseline_grip_index"].iloc[0], t41["baseline_grip_index"].iloc[-1]
    add(
        "6d Table 4-1 values: grip index at 3000 N s/m",
        f"{tg3_02:.3f} at 0.20 s, {tg3_004:.3f} at 0.04 s",
        f"{g3_02:.3f} and {g3_004:.3f} (linear tyre); with lift-off {lof['grip_3000'].iloc[0]:.3f} and "
        + (f"run fails at 0.04 s ({lof['failure_3000'].iloc[-1]})" if lof["failure_3000"].iloc[-1]
           else f"{lof['grip_3000'].iloc[-1]:.3f}"),
        "reproduced" if abs(g3_02 / tg3_02 - 1) < 0.1 and abs(g3_004 / tg3_004 - 1) < 0.1 else "not reproduced",
        f"ours is {g3_02 / tg3_02:.2f} / {g3_004 / tg3_004:.2f} of the thesis; both fall with shorter rise time "
        f"(thesis x{tg3_02 / tg3_004:.2f}, ours x{g3_02 / g3_004:.2f}). 5 s runs, index of the contact force",
    )
    details.append("### Check 6: 2-DOF step (Table 4-1) per rise time\n")
    details.append("Damping in N s/mm; grip = front grip index of the `step` scenario (5 s, 0.1 m). "
                   "'linear' keeps the tyre on the road like the thesis's Eq 4-4; 'lift-off' is the ridegym tyre "
                   "(cannot pull). Runs that end early score 0 in the optimisation (shown as 0.000).\n")
    details.append("| rise time s | thesis best | ours best (linear) | ours best (lift-off) | thesis grip @3000 "
                   "| ours grip @3000 (linear) | ours grip @3000 (lift-off) | thesis grip @6109 | ours grip @6109 (linear) "
                   "| thesis best grip | ours best grip (linear) |")
    details.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for k, row in t41.iterrows():
        details.append(
            f"| {row.rise_time_s:.2f} | {row.speed_optimised_damping_nsmm:.3f} | {lin.best_damping_nspm[k] / 1000:.3f} | "
            f"{lof.best_damping_nspm[k] / 1000:.3f} | {row.baseline_grip_index:.3f} | {lin.grip_3000[k]:.3f} | "
            f"{lof.grip_3000[k]:.3f} | {row.initial_optimised_grip_index:.3f} | {lin.grip_6109[k]:.3f} | "
            f"{row.speed_optimised_grip_index:.3f} | {lin.best_grip[k]:.3f} |"
        )
    details.append("")
    progress("6 Table 4-1")
    run.data.update(lin=lin, lof=lof, t41=t41)
    return run.rows[first:]


def check_5dof_trends(run: _Run) -> list[dict]:
    """7. 5-DOF trends."""
    BASE = run.BASE
    P = run.P
    add = run.add
    details = run.details
    hz = run.hz
    progress = run.progress
    g = run.data['g']
    lift_bar = run.data['lift_bar']
    first = len(run.rows)
    brake_rows = []
    for sc in thesis_study("braking_sweep"):
        m = simulate(sc, damping=BASE, params=P, physics_hz=hz, record_trace=False).metrics
        brake_rows.append(dict(brake_pressure_bar=sc.brake_peak_bar, front=m["front_grip_index"], rear=m["rear_grip_index"],
                               average=m["average_grip_index"], failure=m["failure"], ended_s=m["duration_s"],
                               rear_liftoff_s=m["rear_liftoff_time_s"]))
    brake = pd.DataFrame(brake_rows)
    bank_rows = []
    for sc in thesis_study("banking_sweep"):
        m = simulate(sc, damping=BASE, params=P, physics_hz=hz, record_trace=False).metrics
        bank_rows.append(dict(bank_angle_deg=sc.bank_peak_deg, front=m["front_grip_index"], rear=m["rear_grip_index"],
                              average=m["average_grip_index"], failure=m["failure"]))
    bank = pd.DataFrame(bank_rows)
    delay_rows = []
    bank50 = make_scenario("banking", bank_peak_deg=50.0)
    for rate, step_ms in ((hz, 0.5), (1000.0, 1.0)):
        for d_ms in np.arange(0.0, 12.0 + 1e-9, step_ms):
            # the thesis's delay study: its own delay model (the command model leaves a constant
            # damping unchanged by any delay, docs/MODEL.md section 4)
            m = simulate_batch(bank50, BASE[None, :], params=P, physics_hz=rate, damper_delay_s=d_ms / 1000.0,
                               delay_model="thesis")[0]
            delay_rows.append(dict(physics_hz=rate, delay_ms=d_ms, front=m["front_grip_index"], rear=m["rear_grip_index"],
                                   average=m["average_grip_index"], failure=m["failure"]))
    delay = pd.DataFrame(delay_rows)
    # thesis numbers
    t47 = pd.read_csv(TABLE_DIR / "thesis_table_4_7.csv")
    t0bar = t47[(t47.road == "road_2") & (t47.damping_set == "base")].iloc[0]
    tb = [(0.0, t0bar.front_grip_index, t0bar.rear_grip_index, t0bar.average_grip_index)]
    for pb, tab in ((6, "4_11"), (8, "4_12"), (10, "4_13"), (12, "4_14")):
        t = pd.read_csv(TABLE_DIR / f"thesis_table_{tab}.csv")
        r = t[t.damping_set == "base"].iloc[0]
        tb.append((float(pb), r.front_grip_index, r.rear_grip_index, r.average_grip_index))
    thesis_brake = pd.DataFrame(tb, columns=["brake_pressure_bar", "front", "rear", "average"])
    t418 = pd.read_csv(TABLE_DIR / "thesis_table_4_18.csv")
    tc = pd.read_csv(TABLE_DIR / "thesis_appendix_c_delay_sweep.csv")
    tc10 = tc[tc.physics_hz == 10000]
    tc1 = tc[tc.physics_hz == 1000]

    done = brake[brake.failure == ""]
    fails = brake[brake.failure != ""]
    last_ok = float(done.brake_pressure_bar.max())

    def change_over_12_bar(pb, y):
        """Relative change of a linear fit over 0-12 bar."""
        k, c = np.polyfit(pb, y, 1)
        return 12.0 * k / c

    def direction_of(change):
        return "flat" if abs(change) < 0.01 else ("falls" if change < 0 else "rises")

    for col, tag in (("average", "7a"), ("front", "7b"), ("rear", "7c")):
        ours_c = change_over_12_bar(done.brake_pressure_bar, done[col])
        th_c = change_over_12_bar(thesis_brake.brake_pressure_bar, thesis_brake[col])
        direction, th_dir = direction_of(ours_c), direction_of(th_c)
        if col == "average":
            note = ("study 'braking_sweep' (road 2, 3.5 s), 2500/3000 N s/m; thesis rows: Table 4-7 road 2 base "
                    "(0 bar), Tables 4-11 to 4-14 base rows (6-12 bar); direction judged, |change| < 1 % = flat")
        elif col == "front":
            note = f"ours falls {ours_c / th_c:.1f}x as much as the thesis's" if th_c else ""
        else:
            note = (f"rear lift-off {done.rear_liftoff_s.iloc[0]:.2f} s at 0 bar, {done.rear_liftoff_s.iloc[-1]:.2f} s "
                    f"at {last_ok:g} bar: the rear index is the RMS of the force in N, which an unloaded tyre varies less")
        add(
            f"{tag} braking: {col} grip vs brake pressure",
            f"{th_dir}: {thesis_brake[col].iloc[0]:.3f} (0 bar) to {thesis_brake[col].iloc[-1]:.3f} (12 bar), fit "
            f"{th_c:+.1%} over 12 bar",
            f"{direction}: {done[col].iloc[0]:.3f} (0 bar) to {done[col].iloc[-1]:.3f} ({last_ok:g} bar), fit "
            f"{ours_c:+.1%} over 12 bar",
            "reproduced" if direction == th_dir else "not reproduced",
            note,
        )
    add(
        "7d braking: every peak pressure 0-14 bar completes",
        "yes (the thesis's Excel tyre can pull, so the rear never leaves the road)",
        (f"no: {len(fails)} of {len(brake)} runs end early ({fails.failure.iloc[0]}) from "
         f"{fails.brake_pressure_bar.min():g} bar, after {fails.ended_s.min():.2f}-{fails.ended_s.max():.2f} s")
        if len(fails) else "yes",
        "reproduced" if len(fails) == 0 else "not reproduced",
        f"static rear load {P.rear_static_tyre_load_n:.0f} N vs load transfer {P.brake_load_transfer_per_bar_n:.1f} "
        f"N/bar: the rear tyre unloads at {lift_bar:.1f} bar on a smooth road, earlier on road 2",
    )
    b0, b50 = bank.average.iloc[0], bank.average.iloc[-1]
    tb0, tb50 = t418.average_grip_index.iloc[0], t418.average_grip_index.iloc[-1]
    mono = bool(np.all(np.diff(bank.average) > 0))
    add(
        "7e banking (road 2): average grip vs bank angle",
        f"rises: {tb0:.3f} (0 deg) to {tb50:.3f} (50 deg), x{tb50 / tb0:.3f} (Table 4-18, re-optimised per angle)",
        f"{b0:.3f} to {b50:.3f}, x{b50 / b0:.3f}, {'monotonic' if mono else 'not monotonic'} (base damping)",
        "reproduced" if mono and b50 > b0 else "not reproduced",
        "study 'banking_sweep'; follows from the thesis's cos(bank) on the spring terms (softer springs and tyres "
        "when leant), not from tyre physics",
    )
    d10 = delay[delay.physics_hz == hz].reset_index(drop=True)
    d1 = delay[delay.physics_hz == 1000.0].reset_index(drop=True)
    ok10 = d10[d10.failure == ""]
    peak10 = ok10.loc[ok10.average.idxmax()]
    gain10 = peak10.average / d10.average.iloc[0] - 1
    ok1 = d1[d1.failure == ""]
    peak1 = ok1.loc[ok1.average.idxmax()]
    tpk = tc10.loc[tc10.average_grip_index.idxmax()]
    tpk_ms = tc10.delay_ms[np.isclose(tc10.average_grip_index, tpk.average_grip_index)]
    tpk_ms = f"{tpk_ms.min():g}-{tpk_ms.max():g}" if len(tpk_ms) > 1 else f"{tpk_ms.iloc[0]:g}"
    t420_50 = pd.read_csv(TABLE_DIR / "thesis_table_4_20.csv").average_grip_index.iloc[-1]
    unstable = d10[d10.failure != ""]
    collapsed = d10[(d10.failure == "") & (d10.average < 0.8 * d10.average.iloc[0])]
    add(
        "7f damper delay (banking 50 deg, base damping, the thesis's delay model): optimum delay",
        f"3 ms (App. C, 10 kHz, road 6, 0 deg, optimised damping: {tc10.average_grip_index.iloc[0]:.3f} at 0 ms, "
        f"{tpk.average_grip_index:.3f} at {tpk_ms} ms, {tc10.average_grip_index.iloc[-1]:.3f} at 12 ms)",
        f"{peak10.delay_ms:g} ms at {hz / 1000:g} kHz ({d10.average.iloc[0]:.3f} to {peak10.average:.3f}, "
        f"{gain10:+.1%}); {peak1.delay_ms:g} ms at 1 kHz",
        "reproduced" if abs(peak10.delay_ms - 3.0) <= 1.0 else "not reproduced",
        (f"beyond the peak the delayed damper feeds energy into a mode near 1/(4 delay) (docs/MODEL.md section 10): "
         f"index below 80 % of 0 ms from "
         f"{collapsed.delay_ms.min() if len(collapsed) else float('nan'):g} ms, runs end "
         f"({unstable.failure.iloc[0] if len(unstable) else 'none'}) from "
         f"{unstable.delay_ms.min() if len(unstable) else float('nan'):g} ms; the thesis's index falls only "
         f"{1 - tc10.average_grip_index.iloc[-1] / tc10.average_grip_index.iloc[0]:.1%} by 12 ms. Its '13.5 %' "
         f"headline compares road 6 with 3 ms (Table 4-20, {t420_50:.3f} at 50 deg) against road 2 without delay "
         f"(Table 4-18, {t418.average_grip_index.iloc[-1]:.3f}): {t420_50 / t418.average_grip_index.iloc[-1] - 1:+.1%}, "
         f"mostly the change of road; on one road 3 ms adds "
         f"{tc10.average_grip_index.iloc[3] / tc10.average_grip_index.iloc[0] - 1:+.2%} (App. C)"),
    )
    step_rows = []
    for sc in thesis_study("step_sweep"):
        m = simulate(sc, damping=BASE, params=P, physics_hz=hz, record_trace=False).metrics
        step_rows.append(dict(rise_time_s=sc.step_rise_time_s, front=m["front_grip_index"], rear=m["rear_grip_index"],
                              failure=m["failure"], ended_s=m["duration_s"], front_liftoff_s=m["front_liftoff_time_s"]))
    steps = pd.DataFrame(step_rows)
    sfail = steps[steps.failure != ""]
    add(
        "7g 5-DOF step sweep (0.20-0.04 s, base damping) completes",
        "yes (Table 4-4 has all 17 rise times)",
        (f"no: rise {', '.join(f'{r:g}' for r in sfail.rise_time_s)} s end at "
         f"{', '.join(f'{e:.2f}' for e in sfail.ended_s)} s ({sfail.failure.iloc[0]})") if len(sfail) else "yes",
        "reproduced" if len(sfail) == 0 else "not reproduced",
        f"a 0.1 m ramp climbed at {0.1 / steps.rise_time_s.min():.1f} m/s throws the bike: the front wheel flies for "
        f"about 2 v / g = {2 * 0.1 / steps.rise_time_s.min() / g:.2f} s, against the kernel's "
        f"{dyn.MAX_AIRBORNE_S:g} s airborne limit (dynamics.MAX_AIRBORNE_S); longest front lift-off in the sweep "
        f"{steps.front_liftoff_s.max():.3f} s (rise {steps.rise_time_s[steps.front_liftoff_s.idxmax()]:g} s)",
    )
    details.append("### Check 7: 5-DOF trends (base damping 2500/3000 N s/m)\n")
    details.append("| brake peak bar | front | rear | average | run | thesis front | thesis rear | thesis average |")
    details.append("|---|---|---|---|---|---|---|---|")
    tbi = thesis_brake.set_index("brake_pressure_bar")
    for _, r in brake.iterrows():
        th = tbi.loc[r.brake_pressure_bar] if r.brake_pressure_bar in tbi.index else None
        details.append(
            f"| {r.brake_pressure_bar:g} | {r.front:.3f} | {r.rear:.3f} | {r.average:.3f} | "
            f"{r.failure + f' at {r.ended_s:.2f} s' if r.failure else 'complete'} | "
            + (f"{th.front:.3f} | {th.rear:.3f} | {th.average:.3f} |" if th is not None else " | | |")
        )
    details.append("\nThesis braking values: base damping, Table 4-7 (0 bar) and Tables 4-11 to 4-14. Indexes of runs "
                   "that end early cover only the time before the failure.\n")
    details.append("| bank peak deg | front | rear | average | thesis average (Table 4-18, optimised) |")
    details.append("|---|---|---|---|---|")
    for (_, r), (_, t) in zip(bank.iterrows(), t418.iterrows()):
        details.append(f"| {r.bank_angle_deg:g} | {r.front:.3f} | {r.rear:.3f} | {r.average:.3f} | {t.average_grip_index:.3f} |")
    details.append("")
    details.append(f"| delay ms | average grip {hz / 1000:g} kHz | run | average grip 1 kHz | run | thesis App. C 10 kHz "
                   "| thesis App. C 1 kHz |")
    details.append("|---|---|---|---|---|---|---|")
    for _, r in d10.iterrows():
        r1 = d1[np.isclose(d1.delay_ms, r.delay_ms)]
        t10 = tc10[np.isclose(tc10.delay_ms, r.delay_ms)]
        t1 = tc1[np.isclose(tc1.delay_ms, r.delay_ms)]
        details.append(
            f"| {r.delay_ms:g} | {r.average:.3f} | {r.failure or 'complete'} | "
            + (f"{r1.average.iloc[0]:.3f} | {r1.failure.iloc[0] or 'complete'} | " if len(r1) else " | | ")
            + (f"{t10.average_grip_index.iloc[0]:.3f} | {t1.average_grip_index.iloc[0]:.3f} |" if len(t10) else " | |")
        )
    details.append("")
    progress("7 5-DOF trends")
    run.data.update(bank=bank, brake=brake, d1=d1, d10=d10, t418=t418, tc1=tc1, tc10=tc10, thesis_brake=thesis_brake)
    return run.rows[first:]


def check_convergence(run: _Run) -> list[dict]:
    """8. convergence."""
    BASE = run.BASE
    P = run.P
    add = run.add
    hz = run.hz
    progress = run.progress
    first = len(run.rows)
    conv = []
    keys = ("front_grip_index", "rear_grip_index", "average_grip_index", "rms_heave_accel_mps2", "rms_pitch_accel_degps2")
    for name in ("random_road", "step"):
        m1 = simulate(name, damping=BASE, params=P, physics_hz=hz, record_trace=False).metrics
        m2 = simulate(name, damping=BASE, params=P, physics_hz=2 * hz, record_trace=False).metrics
        m0 = simulate(name, damping=BASE, params=P, physics_hz=1000.0, record_trace=False).metrics
        changes = {k: m2[k] / m1[k] - 1 for k in keys}
        worst = max(changes, key=lambda k: abs(changes[k]))
        conv.append((name, m1, m2, m0))
        add(
            f"8{'ab'[len(conv) - 1]} convergence, {name}: {hz / 1000:g} vs {2 * hz / 1000:g} kHz",
            "well under 1 % (docs/MODEL.md section 13, check 8)",
            f"grip front {m1['front_grip_index']:.4f} / {m2['front_grip_index']:.4f}, rear {m1['rear_grip_index']:.4f} / "
            f"{m2['rear_grip_index']:.4f}; largest change {changes[worst]:+.3%} ({worst})",
            "reproduced" if max(abs(c) for c in changes.values()) < 0.01 else "not reproduced",
            f"base damping; at 1 kHz the average grip differs by {m0['average_grip_index'] / m1['average_grip_index'] - 1:+.2%}"
            " from 10 kHz",
        )
    progress("8 convergence")
    return run.rows[first:]


def write_figures(run: _Run) -> list[dict]:
    """The validation figures into ``<out_dir>/figures``."""
    BASE = run.BASE
    P = run.P
    figdir = run.figdir
    hz = run.hz
    progress = run.progress
    bank = run.data['bank']
    brake = run.data['brake']
    c_lin = run.data['c_lin']
    d1 = run.data['d1']
    d10 = run.data['d10']
    dive = run.data['dive']
    dive_traces = run.data['dive_traces']
    e0 = run.data['e0']
    e_dev = run.data['e_dev']
    f_dense = run.data['f_dense']
    f_eig = run.data['f_eig']
    f_sim = run.data['f_sim']
    freqs = run.data['freqs']
    frf_err = run.data['frf_err']
    lift_bar = run.data['lift_bar']
    lin = run.data['lin']
    lof = run.data['lof']
    mag_an_dense = run.data['mag_an_dense']
    mag_sim = run.data['mag_sim']
    modal_traces = run.data['modal_traces']
    mode_names = run.data['mode_names']
    per_bar_qs = run.data['per_bar_qs']
    road_amp = run.data['road_amp']
    speed = run.data['speed']
    t41 = run.data['t41']
    t418 = run.data['t418']
    tc1 = run.data['tc1']
    tc10 = run.data['tc10']
    thesis_brake = run.data['thesis_brake']
    tr = run.data['tr']
    # step response
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for row, rt in enumerate((0.2, 0.04)):
        res = simulate(make_scenario("step", step_rise_time_s=rt), damping=BASE, params=P, physics_hz=hz)
        assert res.trace is not None  # recorded (record_trace=True)
        trs = res.trace[res.trace.time_s <= 1.5]
        ax = axes[row, 0]
        ax.plot(trs.time_s, trs.road_front_m * 1000, "k:", lw=1, label="road under front wheel")
        ax.plot(trs.time_s, trs.front_travel_m * 1000, label="front travel (compression +)")
        ax.plot(trs.time_s, trs.rear_travel_m * 1000, label="rear travel")
        ax.axhline(P.front_compression_limit_m * 1000, color="grey", lw=0.6, ls="--")
        ax.axhline(-P.front_rebound_limit_m * 1000, color="grey", lw=0.6, ls="--")
        ax.set_ylabel("mm")
        ax.set_title(f"0.1 m step, rise {rt:g} s ({speed * rt:g} m ramp at 20 m/s): travel")
        ax.legend(fontsize=7, loc="upper right")
        ax = axes[row, 1]
        ax.plot(trs.time_s, trs.front_tyre_force_n, label="front tyre")
        ax.plot(trs.time_s, trs.rear_tyre_force_n, label="rear tyre")
        ax.axhline(P.front_static_tyre_load_n, color="C0", lw=0.6, ls="--")
        ax.axhline(P.rear_static_tyre_load_n, color="C1", lw=0.6, ls="--")
        ax.set_ylabel("N")
        ended = f"; run ends at {res.metrics['duration_s']:.2f} s: {res.metrics['failure']}" if res.metrics["failure"] else ""
        ax.set_title(f"tyre contact forces (grip front {res.metrics['front_grip_index']:.2f}, "
                     f"rear {res.metrics['rear_grip_index']:.2f}){ended}", fontsize=9 if ended else None)
        ax.legend(fontsize=7, loc="upper right")
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    fig.suptitle("Step response, default ZX-10R parameters, base damping 2.5/3.0 N s/mm (dashed: limits, static loads)")
    save_figure(fig, figdir / "step_response.png")

    # brake dive
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    ax = axes[0]
    okm = dive.failure == ""
    ax.plot(dive.brake_pressure_bar[okm], dive.front_travel_hold_mm[okm], "o-", label="ridegym: mean over the hold (1-2 s)")
    if (~okm).any():
        ax.plot(dive.brake_pressure_bar[~okm], dive.travel_at_end_mm[~okm], "rx", ms=8,
                label="ridegym: run ended (rear wheel airborne), travel at the end")
    pp = np.linspace(0, 14, 50)
    ax.plot(pp, per_bar_qs * pp, "C0:", lw=1, label=f"quasi-static F_bf h / (L Kf) = {per_bar_qs:.2f} mm/bar")
    ax.plot(pp, 5.0 * pp, "k--", lw=1, label="thesis: ~5 mm/bar")
    ax.fill_between([11.7, 12.3], 105, 110, color="orange", alpha=0.6, label="logged 105-110 mm at 12 bar")
    ax.axhline(P.front_compression_limit_m * 1000, color="grey", lw=0.6, ls="--", label="100 mm compression limit")
    if lift_bar < 16:
        ax.axvline(lift_bar, color="r", lw=0.6, ls=":", label=f"rear tyre unloads ({lift_bar:.1f} bar)")
    else:
        ax.text(0.3, 60, f"rear tyre unloads at {lift_bar:.1f} bar", fontsize=8, color="r")
    ax.set_xlabel("peak brake line pressure [bar]")
    ax.set_ylabel("front suspension travel [mm]")
    ax.set_title("Brake dive, smooth road, base damping")
    ax.legend(fontsize=7)
    ax = axes[1]
    for pb, trd in dive_traces.items():
        ax.plot(trd.time_s, trd.front_travel_m * 1000, label=f"{pb:g} bar: front travel")
    ax2 = ax.twinx()
    for trd in dive_traces.values():
        ax2.plot(trd.time_s, trd.brake_pressure_bar, ls=":", lw=1)
    ax2.set_ylabel("brake pressure [bar] (dotted)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("front travel [mm]")
    ax.set_title("Front travel during the 0.75 / 1.25 / 1.5 s brake programme")
    ax.legend(fontsize=7, loc="upper right")
    save_figure(fig, figdir / "brake_dive.png")

    # frequency response
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.loglog(f_dense, mag_an_dense / 1000, label="analytic linear transfer function")
    ax.loglog(freqs, mag_sim / 1000, "o", ms=4, label=f"simulated sine roads ({road_amp * 1000:g} mm, {speed:g} m/s)")
    for k, (fe, n) in enumerate(zip(f_eig, mode_names)):
        ax.axvline(fe, color="grey", lw=0.5, ls=":")
        ax.text(fe * (0.97 if k != 3 else 1.03), mag_an_dense.min() / 1000, f"{n.split(' (')[0]} {fe:.1f} Hz",
                rotation=90, fontsize=7, va="bottom", ha="right" if k != 3 else "left")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("front tyre dynamic load / road amplitude [kN/m]")
    ax.set_title(f"Frequency response, damping {c_lin:g} N s/m both directions (max error {frf_err.max():.2%})")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", lw=0.3)
    save_figure(fig, figdir / "frequency_response.png")

    # free response and energy
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    ax = axes[0]
    for (tt, eta), n, fe, fs in zip(modal_traces, mode_names, f_eig, f_sim):
        sel = tt <= 1.0
        ax.plot(tt[sel], eta[sel], lw=0.8, label=f"{n}: {fe:.2f} Hz eigen, {fs:.2f} Hz sim")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("modal coordinate (normalised)")
    ax.set_title("Free response, zero damping, one mode per run")
    ax.legend(fontsize=7, loc="lower right")
    ax = axes[1]
    ax.plot(tr.time_s.to_numpy()[1:-1], e_dev * 1e6, lw=0.5)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("(E - E0) / E0 [ppm]")
    ax.set_title(f"Energy, zero damping, all modes (E0 = {e0:.3f} J)")
    save_figure(fig, figdir / "free_response_energy.png")

    # Table 4-1
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    ax = axes[0]
    ax.plot(t41.rise_time_s, t41.speed_optimised_damping_nsmm, "k^-", label="thesis Table 4-1 (speed optimised)")
    ax.plot(lin.rise_time_s, lin.best_damping_nspm / 1000, "o-", label="ridegym 2-DOF emulation, tyre kept on road")
    ax.plot(lof.rise_time_s, lof.best_damping_nspm / 1000, "s--", label="ridegym, tyre lift-off")
    ax.invert_xaxis()
    ax.set_xlabel("step rise time [s] (shorter = faster)")
    ax.set_ylabel("best constant damping [N s/mm]")
    ax.set_title("2-DOF step: best damping vs rise time")
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.plot(t41.rise_time_s, t41.baseline_grip_index, "k^-", label="thesis, 3 N s/mm")
    ax.plot(t41.rise_time_s, t41.speed_optimised_grip_index, "k^:", label="thesis, speed optimised")
    ax.plot(lin.rise_time_s, lin.grip_3000, "o-", label="ridegym linear, 3 N s/mm")
    ax.plot(lin.rise_time_s, lin.best_grip, "o:", label="ridegym linear, optimised")
    ax.plot(lof.rise_time_s, lof.grip_3000, "s--", label="ridegym lift-off, 3 N s/mm")
    ax.invert_xaxis()
    ax.set_xlabel("step rise time [s]")
    ax.set_ylabel("front grip index")
    ax.set_title("2-DOF step: grip index")
    ax.legend(fontsize=8)
    save_figure(fig, figdir / "table_4_1_2dof_step.png")

    # 5-DOF trends
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.3))
    ax = axes[0]
    dm = brake.failure == ""
    for col, c in (("front", "C0"), ("rear", "C1"), ("average", "C2")):
        ax.plot(brake.brake_pressure_bar[dm], brake[col][dm], "o-", color=c, ms=3, label=f"ridegym {col}")
        ax.plot(brake.brake_pressure_bar[~dm], brake[col][~dm], "x", color=c, ms=6)
        ax.plot(thesis_brake.brake_pressure_bar, thesis_brake[col], "^--", color=c, ms=4, lw=0.8, label=f"thesis {col}")
    if (~dm).any():
        ax.axvspan(brake.brake_pressure_bar[~dm].min() - 0.5, 14.5, color="r", alpha=0.08,
                   label="ridegym runs end early (x)")
    ax.set_xlabel("peak brake pressure [bar]")
    ax.set_ylabel("grip index")
    ax.set_title("Braking, road 2, base damping")
    ax.legend(fontsize=6, ncol=2, loc="center right")
    ax = axes[1]
    for col, c in (("front", "C0"), ("rear", "C1"), ("average", "C2")):
        ax.plot(bank.bank_angle_deg, bank[col], "o-", color=c, ms=3, label=f"ridegym {col} (base damping)")
        ax.plot(t418.bank_angle_deg, t418[f"{col}_grip_index"], "^--", color=c, ms=4, lw=0.8,
                label=f"thesis {col} (Table 4-18, optimised)")
    ax.set_xlabel("peak bank angle [deg]")
    ax.set_ylabel("grip index")
    ax.set_title("Banking, road 2")
    ax.legend(fontsize=6)
    ax = axes[2]
    for dd, lab, mk in ((d10, f"ridegym {hz / 1000:g} kHz", "o-"), (d1, "ridegym 1 kHz", "s-")):
        good = dd.failure == ""
        ax.plot(dd.delay_ms[good], dd.average[good] / dd.average.iloc[0], mk, ms=3, label=lab)
        ax.plot(dd.delay_ms[~good], dd.average[~good] / dd.average.iloc[0], "x", color="r", ms=5)
    ax.plot(tc10.delay_ms, tc10.average_grip_index / tc10.average_grip_index.iloc[0], "k^--", ms=4, lw=0.8,
            label="thesis App. C 10 kHz (road 6, 0 deg)")
    ax.plot(tc1.delay_ms, tc1.average_grip_index / tc1.average_grip_index.iloc[0], "kv:", ms=4, lw=0.8,
            label="thesis App. C 1 kHz")
    ax.axvline(3.0, color="grey", lw=0.6, ls=":")
    ax.set_xlabel("damper delay [ms]")
    ax.set_ylabel("average grip / value at 0 ms")
    ax.set_title("Damper delay, banking 50 deg, base damping (x: run ended)")
    ax.legend(fontsize=6)
    save_figure(fig, figdir / "trends_5dof.png")
    progress("figures")
    return []


CHECKS: tuple[Callable[[_Run], list[dict]], ...] = (
    check_static_equilibrium,
    check_natural_frequencies,
    check_eq_4_29_4_30,
    check_energy,
    check_brake_dive,
    check_table_4_1,
    check_5dof_trends,
    check_convergence,
)
"""Every check, in the order of docs/MODEL.md section 13 (later checks reuse earlier results)."""


def run_validation(config: ValidationConfig = ValidationConfig(), figdir: str | Path | None = None) -> _Run:
    """Run every check of :data:`CHECKS` (and the figures when ``figdir`` is given)."""
    run = _Run(config, figdir=Path(figdir) if figdir is not None else Path("figures"))
    # warm-up: compile (or load from cache) the kernel before anything is timed or compared
    simulate("step", damping=run.BASE, record_trace=False)
    for check in CHECKS:
        check(run)
    if figdir is not None:
        write_figures(run)
    return run


def _cell(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def validation_markdown(run: _Run, command: str = "ridegym validate") -> str:
    """The validation table and its detail tables as Markdown, with the provenance line."""
    header = ("check", "thesis value", "ridegym value", "verdict", "note")
    md = [
        "# Validation table",
        "",
        f"Generated by `{command}` (ridegym {__version__}, {run.hz:g} Hz physics, {time.strftime('%Y-%m-%d')}). "
        "Checks of docs/MODEL.md section 13. \"reproduced\": our number meets the thesis value or, where the "
        "thesis gives none, the stated requirement; \"n.a.\": nothing to compare. Figures in `figures/`.",
        "",
        provenance_line(),
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for r in run.rows:
        md.append("| " + " | ".join(_cell(r[k]) for k in ("check", "thesis", "ours", "verdict", "note")) + " |")
    md += ["", "## Detail", ""] + run.details
    return "\n".join(md) + "\n"


def _update_model_md(model_md: Path, text: str) -> None:
    """Replace the copy of the table in MODEL.md between its markers, so the two never drift apart."""
    begin, end = "<!-- validation:begin (written by scripts/validate_model.py) -->", "<!-- validation:end -->"
    if model_md.exists():
        doc = model_md.read_text(encoding="utf-8")
        if begin in doc and end in doc:
            body = text.split("\n", 2)[2] if text.startswith("# ") else text  # without the file's own title
            doc = doc[: doc.index(begin) + len(begin)] + "\n" + body.strip() + "\n" + doc[doc.index(end):]
            atomic_write_text(model_md, doc)


def main(argv: list[str] | None = None) -> int:
    """``ridegym validate``: run the checks, write the table and figures, print the verdicts."""
    parser = argparse.ArgumentParser(prog="ridegym validate", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    d = ValidationConfig()
    parser.add_argument("--physics-hz", type=float, default=d.physics_hz, help="integration rate [Hz]")
    parser.add_argument("--grid-points", type=int, default=d.grid_points, help="damping grid of check 6")
    parser.add_argument("--freq-points", type=int, default=d.freq_points, help="frequencies of check 2")
    parser.add_argument("--show-progress", action=argparse.BooleanOptionalAction, default=d.show_progress,
                        help="one line per finished check")
    parser.add_argument("--out-dir", default=None, help="output folder; None: results/validate/")
    parser.add_argument("--docs", action="store_true",
                        help="write docs/validation_table.md, docs/figures/ and the copy in docs/MODEL.md instead")
    args = parser.parse_args(argv)
    if args.physics_hz <= 0 or args.grid_points < 3 or args.freq_points < 2:
        parser.error("--physics-hz must be > 0, --grid-points >= 3, --freq-points >= 2")
    try:
        out = docs_dir() if args.docs else output_dir("validate", out_dir=args.out_dir)
    except ValueError as exc:
        parser.error(str(exc))
    config = ValidationConfig(physics_hz=args.physics_hz, grid_points=args.grid_points,
                              freq_points=args.freq_points, show_progress=args.show_progress)
    run = run_validation(config, figdir=out / "figures")
    if args.docs:
        from ridegym.agents.behaviour_probe import refresh_for

        refresh_for(out)
    text = validation_markdown(run)
    atomic_write_text(out / "validation_table.md", text)
    if args.docs:
        _update_model_md(out / "MODEL.md", text)
    print()
    print("=" * 100)
    print("Validation table: each check against the thesis (docs/MODEL.md section 13)")
    for r in run.rows:
        print(f"{r['check']}\n  thesis : {r['thesis']}\n  ridegym: {r['ours']}\n  verdict: {r['verdict'].upper()}\n"
              f"  note   : {r['note']}")
    print("=" * 100)
    counts = pd.Series([r["verdict"] for r in run.rows]).value_counts().to_dict()
    print(f"verdicts: {counts}; wrote {out / 'validation_table.md'} and {len(list((out / 'figures').glob('*.png')))} "
          f"figures in {out / 'figures'} in {time.perf_counter() - run.t_start:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
