"""Redo the thesis's damping optimisation studies on ridegym's model -> docs/REPRODUCTION.md.

Studies (thesis section, table; scenario):

1. 5-DOF step sweep: front damper optimised for front grip per rise time (4.8.2, Table 4-4;
   ``study('step_sweep')``), and all four for average grip on road 2 + step (4.8.5, Table 4-9;
   ``study('road_step_sweep')``);
2. random roads 1-5 (4.8.4, Table 4-7; ``study('random_roads')``): each road's optimum, and each
   road's optimum run on every road;
3. braking sweep 0-14 bar, all four optimised for front grip (4.8.7.2, Table 4-17;
   ``study('braking_sweep')``);
4. banking sweep 0-50 deg, all four for average grip (4.8.8, Table 4-18; ``study('banking_sweep')``);
5. damper delay 0-12 ms at 10 kHz and 1 kHz physics, the thesis's fixed damping on road 6
   upright (4.9, Appendix C), plus ridegym's own road-6 optimum re-optimised at each delay;
6. bank x brake grids with 0 and 3 ms delay (4.8.9, 4.9.1, Appendices B and D): read from the
   regenerated tables ``lookup_tables/ridegym_*.csv`` (``ridegym lookup``).

Every trend is judged by a rule stated beside it and computed from the numbers (thesis numbers
from ``lookup_tables/``); a trend that does not reproduce is reported with the reason found.
Figures go to ``<out_dir>/figures/repro_*.png``. The baselines' grip table
(:func:`ridegym.agents.baselines.baseline_grip_table`) is appended. Runtime: a few minutes on 2 cores.

    ridegym reproduce                    # writes results/reproduce/REPRODUCTION.md
    ridegym reproduce --docs             # rewrites docs/REPRODUCTION.md and docs/figures/repro_*.png
    ridegym reproduce --no-baselines --workers 1
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import matplotlib  # noqa: E402
import numpy as np
import pandas as pd
from scipy.stats import spearmanr

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from ridegym.agents.baselines import baseline_grip_table, format_baseline_table  # noqa: E402
from ridegym.agents.optimise import PASSIVE_BOUNDS_N_S_PER_M, optimise_passive, passive_batch_width, run_provenance  # noqa: E402,E501
from ridegym.agents.outputs import docs_dir, output_dir  # noqa: E402
from ridegym.agents.parallel import BACKENDS, available_cpus  # noqa: E402
from ridegym.agents.provenance import provenance_line  # noqa: E402
from ridegym.lookup_tables import TABLE_DIR  # noqa: E402

from ridegym import VehicleParams, make_scenario, simulate_batch, study  # noqa: E402
from ridegym.controllers.lookup import REGENERATED_GRID_FILES, read_table_with_provenance  # noqa: E402
from ridegym.controllers.passive import THESIS_DAMPING_COLUMNS as DAMP  # noqa: E402
from ridegym.core.files import atomic_write_text  # noqa: E402
from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M, RideEngine  # noqa: E402

__all__ = ["main", "run_jobs", "study_jobs"]

DOC_NAME = "REPRODUCTION.md"
_FIG = {"dir": Path("results") / "reproduce" / "figures"}  # set by main() to <out_dir>/figures
NAMES = ("front compression", "front rebound", "rear compression", "rear rebound")
FLAT_PCT = 1.0  # a change under 1 % over the sweep counts as flat
RHO = 0.5  # |Spearman rho| above this is a monotonic trend
#: one row of the trend table: (what, thesis, ridegym, reproduced, note)
Trend = tuple[str, str, str, bool, str]

_ENGINES: dict[tuple, RideEngine] = {}


# ---------------------------------------------------------------------------- helpers
def thesis(name: str) -> pd.DataFrame:
    return pd.read_csv(TABLE_DIR / name)


def nsmm(c_n_s_per_m) -> list[float]:
    return [float(v) / 1000.0 for v in c_n_s_per_m]


def rho(x, y) -> float:
    """Spearman rank correlation (0 when either side is constant)."""
    if np.ptp(np.asarray(x, float)) == 0 or np.ptp(np.asarray(y, float)) == 0:
        return 0.0
    return float(spearmanr(x, y).statistic)


def change_pct(y) -> float:
    """Change from the first to the last point of a sweep [%]."""
    y = np.asarray(y, dtype=np.float64)
    return 100.0 * (y[-1] / y[0] - 1.0)


def direction(x, y) -> str:
    """'rises', 'falls' or 'flat' along x: flat when the end-to-end change is under FLAT_PCT,
    else by the sign of the change, provided the Spearman rank correlation agrees (|rho| > RHO);
    'mixed' otherwise."""
    c = change_pct(y)
    if abs(c) < FLAT_PCT:
        return "flat"
    r = rho(x, y)
    if c > 0 and r > RHO:
        return "rises"
    if c < 0 and r < -RHO:
        return "falls"
    return "mixed"


def verdict(ok: bool) -> str:
    return "**reproduced**" if ok else "**not reproduced**"


def md_table(frame: pd.DataFrame, digits: int = 3) -> str:
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in frame.iterrows():
        cells = []
        for c in cols:
            v = row[c]
            cells.append(f"{v:.{digits}f}" if isinstance(v, (float, np.floating)) else str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- jobs
def run_job(job: dict) -> dict:
    """One optimisation (worker side); engines are reused per (physics rate, delay)."""
    width = passive_batch_width(len(job["free"]) if job.get("free") else 4)
    key = (job.get("physics_hz", 10_000.0), job.get("delay_ms", 0.0), width)
    if key not in _ENGINES:
        # the thesis's studies, redone under its own delay model (docs/MODEL.md section 4)
        _ENGINES[key] = RideEngine(width, physics_hz=key[0], control_hz=key[0], damper_delay_s=key[1] / 1e3,
                                   delay_model="thesis")
    r = optimise_passive(job["scenario"], job["objective"], engine=_ENGINES[key],
                         free_dampers=job.get("free"), fixed_n_s_per_m=job.get("fixed"),
                         starts_n_s_per_m=job.get("starts"))
    return {"id": job["id"], "damping": r.damping_n_s_per_m, "metrics": r.metrics, "base_index": r.base_index,
            "index": r.index, "time_s": r.time_s, "evaluations": r.evaluations}


def _progress(k: int, n: int, result: dict, t0: float) -> dict:
    print(f"[{time.perf_counter() - t0:6.1f} s] optimisation {k + 1}/{n} done ({result['id']})", flush=True)
    return result


def run_jobs(jobs: list[dict], workers: int | None, backend: str = "process", address: str | None = None) -> dict[str, dict]:
    """Every optimisation through :func:`ridegym.agents.parallel.parallel_map` (results stream back)."""
    from ridegym.agents.parallel import parallel_map

    t0 = time.perf_counter()
    out = [_progress(k, len(jobs), r, t0) for k, (_, r) in
           enumerate(parallel_map(run_job, jobs, backend=backend, workers=workers, address=address, desc="optimisations"))]
    on = workers or "the Ray cluster's"
    print(f"{len(jobs)} optimisations in {time.perf_counter() - t0:.1f} s on {on} worker(s)", flush=True)
    return {r["id"]: r for r in out}


def fixed_runs(scenario, dampings: np.ndarray, physics_hz: float, delay_ms: float) -> list[dict]:
    """Metrics of fixed damping settings (one kernel call); any physics rate (the control rate,
    irrelevant for fixed damping, is kept within the engine's 10 kHz limit)."""
    engine = RideEngine(len(dampings), physics_hz=physics_hz, control_hz=min(physics_hz, 10_000.0),
                        damper_delay_s=delay_ms / 1e3, delay_model="thesis")
    return simulate_batch(scenario, dampings, engine=engine)


def figure(name: str):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    return fig, axes


def save(fig, name: str) -> str:
    figdir = _FIG["dir"]
    figdir.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    path = figdir / f"repro_{name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return f"figures/repro_{name}.png"


# ---------------------------------------------------------------------------- studies
def study_jobs() -> list[dict]:
    jobs = []
    for s in study("step_sweep"):
        jobs.append({"id": f"step:{s.step_rise_time_s}", "scenario": s, "objective": "front", "free": (0, 1)})
    for s in study("road_step_sweep"):
        jobs.append({"id": f"road_step:{s.step_rise_time_s}", "scenario": s, "objective": "average"})
    for s in study("random_roads")[:5]:
        jobs.append({"id": f"road:{s.road_seed}", "scenario": s, "objective": "average"})
    for s in study("braking_sweep"):
        jobs.append({"id": f"brake:{s.brake_peak_bar}", "scenario": s, "objective": "front"})
    for s in study("banking_sweep"):
        jobs.append({"id": f"bank:{s.bank_peak_deg}", "scenario": s, "objective": "average"})
    road6 = make_scenario("random_road", road_seed=6, name="road_6")
    for d in range(13):
        jobs.append({"id": f"delay:{d}", "scenario": road6, "objective": "average", "delay_ms": float(d)})
    return jobs


def section_step(res: dict) -> tuple[str, list[Trend]]:
    t44 = thesis("thesis_table_4_4.csv")
    t49 = thesis("thesis_table_4_9.csv")
    rise = [s.step_rise_time_s for s in study("step_sweep")]
    front = [res[f"step:{r}"] for r in rise]
    ours_front = [r["index"] for r in front]
    base_front = [r["base_index"] for r in front]
    gain = [100 * (a / b - 1) for a, b in zip(ours_front, base_front, strict=True)]
    rs = [res[f"road_step:{r}"] for r in rise]
    ours_avg = [r["index"] for r in rs]
    ratio_c = [r["damping"][2] / r["damping"][0] for r in rs]
    ratio_r = [r["damping"][3] / r["damping"][1] for r in rs]
    t49_ratio_c = (t49.rear_compression_nsmm / t49.front_compression_nsmm).to_numpy()
    # Table 4-9's 50 % row prints 49.60 for 4.960 (corrections.csv)
    t49_rr = t49.rear_rebound_nsmm.where(t49.rear_rebound_nsmm < 40, 4.960)
    t49_ratio_r = (t49_rr / t49.front_rebound_nsmm).to_numpy()
    speed = -np.asarray(rise)  # faster = shorter rise time
    trends: list[Trend] = []
    d_thesis = direction(speed, t44.front_grip_index)
    d_ours = direction(speed, ours_front)
    trends.append(("Table 4-4: front grip (front damper optimised) as speed rises", d_thesis, d_ours,
                   d_thesis == d_ours, "" if d_thesis == d_ours else "see the step discussion below"))
    all_gain = min(gain) >= -1e-9
    trends.append(("Figure 4-48/4-50: optimised front damping beats the base setting at every speed "
                   "(thesis: up to +65 %)", "yes (up to +65 %)", f"{'yes' if all_gain else 'no'} (+{min(gain):.1f} "
                   f"to +{max(gain):.1f} %)", all_gain, ""))
    d_thesis = direction(speed, t49.average_grip_index)
    d_ours = direction(speed, ours_avg)
    trends.append(("Table 4-9: average grip over road 2 + step (all four optimised) as speed rises", d_thesis,
                   d_ours, d_thesis == d_ours, ""))
    dt_c, do_c = direction(speed, t49_ratio_c), direction(speed, ratio_c)
    dt_r, do_r = direction(speed, t49_ratio_r), direction(speed, ratio_r)
    jumpy = (f"ridegym's road + step optimum moves between distant settings from one rise time to the next "
             f"(rear/front compression {min(ratio_c):.2f}-{max(ratio_c):.2f}, rebound {min(ratio_r):.2f}-"
             f"{max(ratio_r):.2f}; thesis {t49_ratio_c.min():.2f}-{t49_ratio_c.max():.2f} and "
             f"{t49_ratio_r.min():.2f}-{t49_ratio_r.max():.2f}): a flat optimum with several local maxima")
    trends.append(("Table 4-9: rear/front compression ratio as speed rises", dt_c, do_c, dt_c == do_c,
                   "" if dt_c == do_c else jumpy))
    trends.append(("Table 4-9: rear/front rebound ratio as speed rises", dt_r, do_r, dt_r == do_r,
                   "" if dt_r == do_r else jumpy))
    table = pd.DataFrame({
        "rise s": rise,
        "thesis front c/r N s/mm": [f"{a:.2f} / {b:.2f}" for a, b in zip(t44.front_compression_nsmm,
                                                                          t44.front_rebound_nsmm, strict=True)],
        "ours front c/r N s/mm": [f"{r['damping'][0] / 1e3:.2f} / {r['damping'][1] / 1e3:.2f}" for r in front],
        "thesis front grip": t44.front_grip_index.to_numpy(),
        "ours front grip": ours_front,
        "ours gain vs base %": gain,
        "thesis avg grip (4-9)": t49.average_grip_index.to_numpy(),
        "ours avg grip (road+step)": ours_avg,
        "thesis rear/front c (4-9)": t49_ratio_c,
        "ours rear/front c": ratio_c,
    })
    fig, (a, b) = figure("step")
    a.plot(rise, t44.front_grip_index, "k^-", label="thesis Table 4-4 (front optimised)")
    a.plot(rise, ours_front, "o-", label="ridegym, front optimised")
    a.plot(rise, base_front, "s:", label="ridegym, base 2.5/3.0")
    a.set(xlabel="step rise time [s] (shorter = faster)", ylabel="front grip index", title="5-DOF step sweep")
    a.invert_xaxis()
    a.legend(fontsize=8)
    b.plot(rise, t49_ratio_c, "k^-", label="thesis 4-9 rear/front comp")
    b.plot(rise, t49_ratio_r, "kv--", label="thesis 4-9 rear/front reb")
    b.plot(rise, ratio_c, "o-", label="ridegym rear/front comp")
    b.plot(rise, ratio_r, "s--", label="ridegym rear/front reb")
    b.set(xlabel="step rise time [s]", ylabel="damping ratio rear / front", title="road 2 + step, all four optimised")
    b.invert_xaxis()
    b.legend(fontsize=8)
    png = save(fig, "step_sweep")
    text = [
        "## 1. Step sweep (thesis 4.8.2 Table 4-4; 4.8.5 Table 4-9)",
        "",
        "Front compression and rebound optimised for the front grip index at each rise time of the 0.1 m "
        "step (rear at the base 2.5 / 3.0 N s/mm, as the thesis's front-only study), and all four optimised "
        "for the average grip index over road 2 with the step laid on it.",
        "",
        md_table(table),
        "",
        f"![step sweep]({png})",
    ]
    return "\n".join(text), trends


def section_roads(res: dict, physics_hz: float) -> tuple[str, list[Trend]]:
    t47 = thesis("thesis_table_4_7.csv")
    roads = study("random_roads")[:5]
    opt = [res[f"road:{s.road_seed}"] for s in roads]
    dampings = np.array([r["damping"] for r in opt])
    cross = np.zeros((5, 5))
    base_idx = []
    for i, s in enumerate(roads):
        ms = fixed_runs(s, np.vstack([dampings, BASE_DAMPING_N_S_PER_M]), physics_hz, 0.0)
        cross[i] = [m["average_grip_index"] for m in ms[:5]]
        base_idx.append(ms[5]["average_grip_index"])
    own = np.diag(cross)
    loss_road2 = 100 * (1 - cross[:, 1] / own)  # road 2's optimum on every road
    th_own, th_r2, th_base = [], [], []
    for k in range(1, 6):
        block = t47[t47.road == f"road_{k}"]
        th_own.append(float(block[block.damping_set == f"road_{k}_optimised"].average_grip_index.iloc[0]))
        th_r2.append(float(block[block.damping_set == "road_2_optimised"].average_grip_index.iloc[0]))
        th_base.append(float(block[block.damping_set == "base"].average_grip_index.iloc[0]))
    th_loss = 100 * (1 - np.array(th_r2) / np.array(th_own))
    gain = 100 * (own / np.array(base_idx) - 1)
    th_gain = 100 * (np.array(th_own) / np.array(th_base) - 1)
    rf_c = dampings[:, 2] / dampings[:, 0]
    rf_r = dampings[:, 3] / dampings[:, 1]
    cr_f = dampings[:, 0] / dampings[:, 1]
    th_opt = np.array([t47[(t47.road == f"road_{k}") & (t47.damping_set == f"road_{k}_optimised")][list(DAMP)]
                       .to_numpy(float)[0] for k in range(1, 6)])
    th_rf_c = th_opt[:, 2] / th_opt[:, 0]
    th_rf_r = th_opt[:, 3] / th_opt[:, 1]
    th_cr_f = th_opt[:, 0] / th_opt[:, 1]
    trends = [
        ("Table 4-7: the road's optimum beats the base setting on every road",
         f"yes (+{th_gain.min():.1f} to +{th_gain.max():.1f} %)", f"{'yes' if gain.min() > 0 else 'no'} "
         f"(+{gain.min():.1f} to +{gain.max():.1f} %)", bool(gain.min() > 0), ""),
        ("Table 4-7: rear damping softer than front (rear/front ratio < 1; thesis mean 0.775 ~ a/b = 0.75)",
         f"comp {th_rf_c.mean():.2f}, reb {th_rf_r.mean():.2f}", f"comp {rf_c.mean():.2f}, reb {rf_r.mean():.2f}",
         bool(rf_c.mean() < 1 and rf_r.mean() < 1), ""),
        ("Table 4-7: front compression / rebound ratio about 1 (within 0.8-1.25)",
         f"{th_cr_f.min():.2f}-{th_cr_f.max():.2f}", f"{cr_f.min():.2f}-{cr_f.max():.2f}",
         bool(np.all((cr_f > 0.8) & (cr_f < 1.25))),
         "" if np.all((cr_f > 0.8) & (cr_f < 1.25)) else
         f"front compression above rebound on {int(np.sum(cr_f > 1.0))} of 5 roads; the optimum is flat along "
         f"compression vs rebound: road 2's set loses at most {loss_road2.max():.2f} % on the other roads"),
        ("Table 4-7: road 2's optimum transfers (loss vs each road's own optimum < 1 %)",
         f"max {th_loss.max():.2f} %", f"max {loss_road2.max():.2f} %", bool(loss_road2.max() < 1.0), ""),
    ]
    table = pd.DataFrame({
        "road": [f"road_{k}" for k in range(1, 6)],
        "ours optimum N s/mm": [" / ".join(f"{v:.2f}" for v in nsmm(d)) for d in dampings],
        "thesis optimum N s/mm": [" / ".join(f"{v:.2f}" for v in row) for row in th_opt],
        "ours base": base_idx, "ours own optimum": own, "ours road 2's set": cross[:, 1],
        "thesis base": th_base, "thesis own optimum": th_own, "thesis road 2's set": th_r2,
    })
    fig, (a, b) = figure("roads")
    x = np.arange(1, 6)
    a.bar(x - 0.2, gain, 0.4, label="ridegym")
    a.bar(x + 0.2, th_gain, 0.4, label="thesis Table 4-7")
    a.set(xlabel="road", ylabel="optimum vs base [%]", title="gain of each road's optimum")
    a.legend()
    b.plot(x, rf_c, "o-", label="ridegym rear/front comp")
    b.plot(x, rf_r, "s-", label="ridegym rear/front reb")
    b.plot(x, th_rf_c, "k^--", label="thesis rear/front comp")
    b.plot(x, th_rf_r, "kv--", label="thesis rear/front reb")
    b.axhline(0.75, color="grey", lw=0.8, ls=":")
    b.set(xlabel="road", ylabel="ratio", title="rear / front damping of the optima")
    b.legend(fontsize=8)
    png = save(fig, "random_roads")
    text = [
        "## 2. Random roads (thesis 4.8.4, Table 4-7)",
        "",
        "All four coefficients optimised for the average grip index on each of ridegym's roads 1-5 "
        "(ISO 8608 class B, seeds 1-5, 20 m/s, 5 s; the thesis's roads are figures only, so the roads "
        "are not the same), then each road's optimum run on every road. Damping order: front comp / front "
        "reb / rear comp / rear reb.",
        "",
        md_table(table),
        "",
        f"![random roads]({png})",
    ]
    return "\n".join(text), trends


def section_braking(res: dict) -> tuple[str, list[Trend]]:
    t417 = thesis("thesis_table_4_17.csv")
    peaks = [s.brake_peak_bar for s in study("braking_sweep")]
    rows = [res[f"brake:{p}"] for p in peaks]
    front = [r["metrics"]["front_grip_index"] for r in rows]
    rear = [r["metrics"]["rear_grip_index"] for r in rows]
    avg = [r["metrics"]["average_grip_index"] for r in rows]
    d = np.array([r["damping"] for r in rows])
    # the grip index is 1 / RMS(F - mean F) over the run, so the slow brake load transfer itself
    # (F_bf h / L, following the brake programme) counts as "dynamic" load
    params = VehicleParams()
    transfer_rms = []
    for sc in study("braking_sweep"):
        t = np.arange(0.0, sc.duration_s, 1e-4)
        transfer_rms.append(float(np.std(sc.brake_pressure_bar(t) * params.brake_load_transfer_per_bar_n)))
    rms_front = [1000.0 / g for g in front]
    explained = [math.hypot(rms_front[0], tr) for tr in transfer_rms]
    front_note = (f"the quasi-static brake load transfer alone has an RMS of {transfer_rms[-1]:.0f} N about its mean "
                  f"at 14 bar; added in quadrature to the 0 bar front RMS ({rms_front[0]:.0f} N) it predicts "
                  f"{explained[-1]:.0f} N, ridegym has {rms_front[-1]:.0f} N: ridegym's fall is the index counting "
                  "the load transfer; the thesis's flat front index suggests its tyre force did not carry it")
    lift = [r["metrics"]["rear_liftoff_time_s"] for r in rows]
    rear_note = (f"the rear unloads by the transfer and lifts more as pressure rises ({lift[0]:.2f} s airborne at "
                 f"0 bar, {lift[-1]:.2f} s at 14 bar); an airborne tyre's force is 0, constant, so the rear RMS "
                 "stops growing")
    trends: list[Trend] = []
    for label, th, ours, note in (("front grip (front-optimised)", t417.front_grip_index, front, front_note),
                                  ("rear grip", t417.rear_grip_index, rear, rear_note),
                                  ("average grip", t417.average_grip_index, avg, "")):
        dt, do = direction(peaks, th), direction(peaks, ours)
        trends.append((f"Table 4-17: {label} vs brake pressure", f"{dt} ({change_pct(th.to_numpy()):+.1f} %)",
                       f"{do} ({change_pct(ours):+.1f} %)", dt == do, "" if dt == do else note))
    floor = PASSIVE_BOUNDS_N_S_PER_M[0]
    th_floor = float(t417.rear_rebound_nsmm.min())
    th_from = float(t417.brake_pressure_bar[t417.rear_rebound_nsmm <= th_floor + 1e-9].min())
    at_floor = d[:, 3] <= floor * 1.05
    ours_from = float(np.asarray(peaks)[at_floor].min()) if at_floor.any() else None
    high = np.asarray(peaks) >= 10
    trends.append(("Table 4-17: the front-grip optimum drives the rear rebound to the floor of the search range "
                   "at high pressure (10-14 bar)", f"yes: {th_floor:.1f} N s/mm from {th_from:g} bar",
                   f"{'yes' if at_floor[high].all() else 'no'}: {floor / 1e3:.1f} N s/mm"
                   + (f" from {ours_from:g} bar" if ours_from is not None else ""),
                   bool(at_floor[high].all()), ""))
    for k in (0, 1):
        th_dev = 100 * np.max(np.abs(t417[DAMP[k]] / t417[DAMP[k]].iloc[0] - 1))
        our_dev = 100 * np.max(np.abs(d[:, k] / d[0, k] - 1))
        worst = int(np.argmax(np.abs(d[:, k] / d[0, k] - 1)))
        trends.append((f"Table 4-17: optimal {NAMES[k]} stays within 10 % of its 0 bar value", f"max {th_dev:.1f} %",
                       f"max {our_dev:.1f} %", bool(our_dev <= 10.0), "" if our_dev <= 10.0 else
                       f"{d[0, k] / 1e3:.2f} N s/mm at 0 bar, {d[worst, k] / 1e3:.2f} at {peaks[worst]:g} bar; "
                       f"front grip there is within {100 * (1 - min(front) / max(front)):.1f} % of the 0 bar "
                       "value over the whole sweep, so the optimum is flat in this coefficient"))
    table = pd.DataFrame({
        "bar": peaks,
        "ours N s/mm": [" / ".join(f"{v:.2f}" for v in nsmm(x)) for x in d],
        "thesis N s/mm": [" / ".join(f"{v:.2f}" for v in row) for row in t417[list(DAMP)].to_numpy(float)],
        "ours front": front, "thesis front": t417.front_grip_index.to_numpy(),
        "ours rear": rear, "thesis rear": t417.rear_grip_index.to_numpy(),
        "ours avg": avg, "thesis avg": t417.average_grip_index.to_numpy(),
    })
    fig, (a, b) = figure("braking")
    a.plot(peaks, front, "o-", label="ridegym front")
    a.plot(peaks, rear, "s-", label="ridegym rear")
    a.plot(peaks, t417.front_grip_index, "k^--", label="thesis 4-17 front")
    a.plot(peaks, t417.rear_grip_index, "kv--", label="thesis 4-17 rear")
    a.set(xlabel="brake peak [bar]", ylabel="grip index", title="all four optimised for front grip")
    a.legend(fontsize=8)
    for k, name in enumerate(NAMES):
        b.plot(peaks, d[:, k] / 1e3, "o-", label=f"ridegym {name}")
        b.plot(peaks, t417[DAMP[k]], "--", color=f"C{k}", alpha=0.6)
    b.set(xlabel="brake peak [bar]", ylabel="damping [N s/mm]", title="optima (dashed: thesis Table 4-17)")
    b.legend(fontsize=7)
    png = save(fig, "braking")
    text = ["## 3. Braking sweep (thesis 4.8.7.2, Table 4-17)", "",
            "Road 2, brake ramp 0.75 s / hold 1.25 s / release 1.5 s (3.5 s), all four coefficients optimised "
            "for the front grip index at each peak pressure.", "", md_table(table), "", f"![braking]({png})"]
    return "\n".join(text), trends


def section_banking(res: dict) -> tuple[str, list[Trend]]:
    t418 = thesis("thesis_table_4_18.csv")
    peaks = [s.bank_peak_deg for s in study("banking_sweep")]
    rows = [res[f"bank:{p}"] for p in peaks]
    avg = [r["index"] for r in rows]
    d = np.array([r["damping"] for r in rows])
    dt, do = direction(peaks, t418.average_grip_index), direction(peaks, avg)
    trends = [("Table 4-18: optimised average grip vs bank angle", f"{dt} ({change_pct(t418.average_grip_index):+.1f} %)",
               f"{do} ({change_pct(avg):+.1f} %)", dt == do, "")]
    for k, name in enumerate(NAMES):
        dt, do = direction(peaks, t418[DAMP[k]]), direction(peaks, d[:, k])
        trends.append((f"Table 4-18: optimal {name} vs bank angle (thesis: all decrease)", dt,
                       f"{do} ({d[0, k] / 1e3:.2f} to {d[-1, k] / 1e3:.2f})", dt == do, ""))
    table = pd.DataFrame({
        "bank deg": peaks,
        "ours N s/mm": [" / ".join(f"{v:.3f}" for v in nsmm(x)) for x in d],
        "thesis N s/mm": [" / ".join(f"{v:.3f}" for v in row) for row in t418[list(DAMP)].to_numpy(float)],
        "ours avg grip": avg, "thesis avg grip": t418.average_grip_index.to_numpy(),
    })
    fig, (a, b) = figure("banking")
    a.plot(peaks, np.array(avg) / avg[0], "o-", label="ridegym (optimised per angle)")
    a.plot(peaks, t418.average_grip_index / t418.average_grip_index.iloc[0], "k^--", label="thesis Table 4-18")
    a.set(xlabel="bank peak [deg]", ylabel="average grip / upright", title="banking sweep")
    a.legend()
    for k, name in enumerate(NAMES):
        b.plot(peaks, d[:, k] / d[0, k], "o-", label=f"ridegym {name}")
        b.plot(peaks, t418[DAMP[k]] / t418[DAMP[k]].iloc[0], "--", color=f"C{k}", alpha=0.6)
    b.set(xlabel="bank peak [deg]", ylabel="damping / upright", title="optima (dashed: thesis)")
    b.legend(fontsize=7)
    png = save(fig, "banking")
    text = ["## 4. Banking sweep (thesis 4.8.8, Table 4-18)", "",
            "Road 2, raised-cosine bank to the peak at 2.5 s and back (5 s), all four optimised for the average "
            "grip index. The bank enters through the thesis's cos(bank) on the spring and tyre rates "
            "(docs/MODEL.md section 6).", "", md_table(table), "", f"![banking]({png})"]
    return "\n".join(text), trends


def section_delay(res: dict) -> tuple[str, list[Trend]]:  # noqa: C901
    tc = thesis("thesis_appendix_c_delay_sweep.csv")
    thesis_damping = tc[list(DAMP)].to_numpy(float)[1] * 1000.0  # 6.834 / 6.397 / 5.334 / 4.926 (row 0 prints 6.8343642)
    road6 = make_scenario("random_road", road_seed=6, name="road_6")
    delays = list(range(13))
    own0 = res["delay:0"]["damping"]
    fixed: dict[float, dict[str, list]] = {}
    for hz in (10_000.0, 1_000.0):
        fixed[hz] = {"thesis": [], "own": [], "fail_thesis": []}
        for d in delays:
            ms = fixed_runs(road6, np.vstack([thesis_damping, own0]), hz, float(d))
            fixed[hz]["thesis"].append(ms[0]["average_grip_index"] if not ms[0]["failure"] else np.nan)
            fixed[hz]["fail_thesis"].append(ms[0]["failure"])
            fixed[hz]["own"].append(ms[1]["average_grip_index"] if not ms[1]["failure"] else np.nan)
    reopt = [res[f"delay:{d}"]["index"] for d in delays]
    th10 = tc[tc.physics_hz == 10_000].average_grip_index.to_numpy()
    th1 = tc[tc.physics_hz == 1_000].average_grip_index.to_numpy()
    best_th = int(np.argmax(th10))
    own10 = np.array(fixed[10_000.0]["own"])
    best_own = int(np.nanargmax(own10))
    best_reopt = int(np.argmax(reopt))
    runaway = [d for d, f in zip(delays, fixed[10_000.0]["fail_thesis"], strict=True) if f]
    # is the runaway of the thesis's damping physical? the same run at 20 and 40 kHz
    physical = None
    if runaway:
        physical = all(fixed_runs(road6, thesis_damping[None, :], hz, float(runaway[0]))[0]["failure"]
                       for hz in (20_000.0, 40_000.0))
    th_gap = np.abs(th1 - th10) / th10 * 100
    ours_gap = np.abs(np.array(fixed[1_000.0]["own"]) - own10) / own10 * 100
    trends = [
        ("App. C: the best delay at 10 kHz, fixed damping, is about 3 ms (2-4 ms)",
         f"{delays[best_th]} ms (ties 2-3 ms)", f"{delays[best_own]} ms (ridegym's fixed optimum), "
         f"{delays[best_reopt]} ms (re-optimised per delay)", 2 <= delays[best_own] <= 4, ""),
        ("App. C: the thesis's damping (6.834 / 6.397 / 5.334 / 4.926) completes every delay 0-12 ms",
         "yes", "yes" if not runaway else f"no: runs away from {runaway[0]} ms ({fixed[10_000.0]['fail_thesis'][runaway[0]]})",
         not runaway, "" if not runaway else
         (f"also at 20 and 40 kHz ({'physical' if physical else 'not at 20/40 kHz: numerical'}): a delayed damper "
          "of that strength feeds the ~26 Hz wheel hop; ridegym's softer optimum completes to "
          f"{max((d for d, v in zip(delays, own10, strict=True) if np.isfinite(v)), default=0)} ms")),
        ("App. C / 4.9: 1 kHz physics departs from 10 kHz beyond 3 ms (thesis: 1 kHz judged badly inaccurate there)",
         f"max gap {th_gap.max():.0f} % (at 12 ms)", f"max gap {np.nanmax(ours_gap):.1f} %",
         bool(np.nanmax(ours_gap) > 5.0), ""),
    ]
    table = pd.DataFrame({
        "delay ms": delays,
        "thesis 10 kHz": th10, "thesis 1 kHz": th1,
        "ours thesis damping 10 kHz": fixed[10_000.0]["thesis"],
        "ours thesis damping 1 kHz": fixed[1_000.0]["thesis"],
        "ours fixed optimum 10 kHz": own10, "ours fixed optimum 1 kHz": fixed[1_000.0]["own"],
        "ours re-optimised 10 kHz": reopt,
    })
    fig, (a, b) = figure("delay")
    a.plot(delays, th10 / th10[0], "k^-", label="thesis App. C, 10 kHz")
    a.plot(delays, th1 / th1[0], "kv--", label="thesis App. C, 1 kHz")
    a.plot(delays, own10 / own10[0], "o-", label="ridegym fixed optimum, 10 kHz")
    a.plot(delays, np.array(fixed[1_000.0]["own"]) / fixed[1_000.0]["own"][0], "s--", label="ridegym fixed optimum, 1 kHz")
    a.plot(delays, np.array(reopt) / reopt[0], "d:", label="ridegym re-optimised per delay")
    a.set(xlabel="damper delay [ms]", ylabel="average grip / 0 ms", title="road 6, upright")
    a.legend(fontsize=7)
    b.plot(delays, fixed[10_000.0]["thesis"], "o-", label="thesis damping, 10 kHz (gaps: run away)")
    b.plot(delays, fixed[1_000.0]["thesis"], "s--", label="thesis damping, 1 kHz")
    b.set(xlabel="damper delay [ms]", ylabel="average grip index", title="the thesis's fixed damping on ridegym")
    b.legend(fontsize=7)
    png = save(fig, "delay")
    text = ["## 5. Damper delay (thesis 4.9, Appendix C)", "",
            "Road 6 (ridegym seed 6), upright, no braking, delay 0-12 ms of the damper force (the damper sees the "
            "travel rate that long ago), at 10 kHz and 1 kHz physics: the thesis's fixed damping (Table 4-18 "
            "upright), ridegym's own road-6 optimum held fixed, and the optimum re-found at each delay (10 kHz). "
            "Empty cells: the run ended early (velocity runaway).", "", md_table(table), "", f"![delay]({png})"]
    return "\n".join(text), trends


def section_grids() -> tuple[str, list[Trend]]:
    paths = {d: TABLE_DIR / f for d, f in REGENERATED_GRID_FILES.items()}
    if not all(p.is_file() for p in paths.values()):
        return ("## 6. Bank x brake grids (Appendices B and D)\n\nNot available: run "
                "`ridegym lookup --write` first.", [])
    grids = {d: read_table_with_provenance(p)[0] for d, p in paths.items()}
    tb, td = thesis("thesis_appendix_b_no_delay.csv"), thesis("thesis_appendix_d_delay_3ms.csv")
    heavy = make_scenario("trail_braking", brake_peak_bar=14.0)
    t = np.arange(0.0, heavy.duration_s, 1e-4)
    transfer_rms = float(np.std(heavy.brake_pressure_bar(t) * VehicleParams().brake_load_transfer_per_bar_n))
    trends: list[Trend] = []
    for label, ours, th in (("App. B (0 ms)", grids[0], tb), ("App. D (3 ms)", grids[3], td)):
        for column, what in (("average_grip_index", "average grip"), ("front_grip_index", "front grip")):
            at0 = ours[ours.brake_pressure_bar == 0].sort_values("bank_angle_deg")
            th0 = th[th.brake_pressure_bar == 0].sort_values("bank_angle_deg")
            dt, do = direction(th0.bank_angle_deg, th0[column]), direction(at0.bank_angle_deg, at0[column])
            trends.append((f"{label}: {what} vs bank angle at 0 bar", dt, do, dt == do, ""))
        for column, what in (("average_grip_index", "average grip"), ("front_grip_index", "front grip")):
            t_dirs = [direction(g.brake_pressure_bar, g[column]) for _, g in th.groupby("bank_angle_deg")]
            o_dirs = [direction(g.brake_pressure_bar, g[column]) for _, g in ours.groupby("bank_angle_deg")]
            same = sum(a == b for a, b in zip(t_dirs, o_dirs, strict=True))
            note = f"{same}/6 bank angles agree"
            if same < len(t_dirs):
                note += (f"; the brake load transfer's own RMS at 14 bar ({transfer_rms:.0f} N) is counted as "
                         "dynamic load by the index (section 3)")
            trends.append((f"{label}: {what} vs brake pressure, per bank angle", ", ".join(sorted(set(t_dirs))),
                           ", ".join(sorted(set(o_dirs))), same == len(t_dirs), note))
    g0, g3 = grids[0].set_index(["bank_angle_deg", "brake_pressure_bar"]), grids[3].set_index(
        ["bank_angle_deg", "brake_pressure_bar"])
    gain = 100 * (g3.average_grip_index / g0.average_grip_index - 1)
    th_gain = 100 * (td.set_index(["bank_angle_deg", "brake_pressure_bar"]).average_grip_index
                     / tb.set_index(["bank_angle_deg", "brake_pressure_bar"]).average_grip_index - 1)
    trends.append(("4.9.1: 3 ms delay raises the optimised average grip in every cell (thesis: about +13.5 % at "
                   "maximum bank, road 6 vs road 2)", f"{th_gain.min():+.1f} to {th_gain.max():+.1f} %",
                   f"{gain.min():+.1f} to {gain.max():+.1f} % (same road)", bool(gain.min() > 0), ""))
    sel = [(0, 0), (0, 14), (50, 0), (50, 14), (30, 7)]
    table = pd.DataFrame([{
        "bank deg": b, "bar": p,
        "ours 0 ms": " / ".join(f"{v:.2f}" for v in g0.loc[(b, p), list(DAMP)]),
        "ours 3 ms": " / ".join(f"{v:.2f}" for v in g3.loc[(b, p), list(DAMP)]),
        "ours avg 0 ms": g0.loc[(b, p), "average_grip_index"], "ours avg 3 ms": g3.loc[(b, p), "average_grip_index"],
        "thesis avg App. B": float(tb[(tb.bank_angle_deg == b) & (tb.brake_pressure_bar == p)].average_grip_index.iloc[0]),
        "thesis avg App. D": float(td[(td.bank_angle_deg == b) & (td.brake_pressure_bar == p)].average_grip_index.iloc[0]),
    } for b, p in sel])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, (label, ours, th) in zip(axes, (("0 ms", grids[0], tb), ("3 ms", grids[3], td)), strict=True):
        for k, (b, g) in enumerate(ours.groupby("bank_angle_deg")):
            ax.plot(g.brake_pressure_bar, g.average_grip_index / ours.average_grip_index.iloc[0], "o-", color=f"C{k}",
                    label=f"ridegym {b:g} deg", ms=3)
            t = th[th.bank_angle_deg == b]
            ax.plot(t.brake_pressure_bar, t.average_grip_index / th.average_grip_index.iloc[0], "--", color=f"C{k}",
                    alpha=0.6)
        ax.set(xlabel="brake peak [bar]", ylabel="average grip / (0 deg, 0 bar)",
               title=f"optimised per cell, {label} (dashed: thesis)")
        ax.legend(fontsize=7, ncol=2)
    png = save(fig, "bank_brake")
    prov = read_table_with_provenance(paths[0])[1]
    text = ["## 6. Bank x brake grids (thesis 4.8.9, 4.9.1, Appendices B and D)", "",
            "ridegym's regenerated tables (`lookup_tables/ridegym_no_delay.csv`, `ridegym_delay_3ms.csv`): every "
            "cell optimised directly on the `trail_braking` scenario (road 2, brake trailing into the bank) for the "
            "average grip index; the thesis built its cells as the bank optimum plus the braking changes of Table "
            f"4-19 and reports them on road 2 (App. B) and road 6 (App. D). Tables made {prov.get('date_utc')} "
            f"at commit {prov.get('git_commit')}. Damping order: front comp / reb, rear comp / reb [N s/mm].", "",
            md_table(table), "", f"![bank x brake]({png})"]
    return "\n".join(text), trends


def trend_table(trends: list[Trend]) -> str:
    frame = pd.DataFrame([{"trend (rule)": t[0], "thesis": t[1], "ridegym": t[2], "verdict": verdict(t[3]),
                           "note": t[4]} for t in trends])
    return md_table(frame)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ridegym reproduce", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes / Ray tasks in flight (None: what the backend offers: this "
                             "process's CPUs; on a Ray cluster, the cluster's)")
    parser.add_argument("--backend", default="process", choices=BACKENDS,
                        help="ridegym.agents.parallel backend of the optimisations")
    parser.add_argument("--address", default=None,
                        help="Ray only: your head's HOST:PORT (or ray://HOST:PORT); default: a private local Ray")
    parser.add_argument("--no-baselines", action="store_true", help="skip the baselines' grip table")
    parser.add_argument("--out-dir", default=None, help="output folder; None: results/reproduce/")
    parser.add_argument("--docs", action="store_true",
                        help="rewrite docs/REPRODUCTION.md and docs/figures/repro_*.png instead")
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        parser.error("--workers must be >= 1")
    if args.workers is None and args.backend != "ray":
        args.workers = available_cpus()
    try:
        out_dir = docs_dir() if args.docs else output_dir("reproduce", out_dir=args.out_dir)
    except ValueError as exc:
        parser.error(str(exc))
    _FIG["dir"] = out_dir / "figures"
    out_path = out_dir / DOC_NAME
    from ridegym.agents.behaviour_probe import refresh_for

    refresh_for(out_path)  # a --docs run: the probe its provenance line records
    on = args.workers or "the Ray cluster's"
    print(f"reproduce: {len(study_jobs())} optimisations on {on} worker(s), then the delay, grid and "
          "baseline sections (a few minutes)", flush=True)
    t0 = time.perf_counter()
    res = run_jobs(study_jobs(), args.workers, args.backend, args.address)
    s1, tr1 = section_step(res)
    s2, tr2 = section_roads(res, 10_000.0)
    s3, tr3 = section_braking(res)
    s4, tr4 = section_banking(res)
    s5, tr5 = section_delay(res)
    s6, tr6 = section_grids()
    print(f"[{time.perf_counter() - t0:6.1f} s] sections written", flush=True)
    trends = tr1 + tr2 + tr3 + tr4 + tr5 + tr6
    n_ok = sum(t[3] for t in trends)
    baseline_md = ""
    if not args.no_baselines:
        print(f"[{time.perf_counter() - t0:6.1f} s] baselines' grip table", flush=True)
        table = baseline_grip_table()
        baseline_md = "\n".join([
            "## 7. Baselines on ridegym's model",
            "",
            "Average grip index relative to the thesis base setting (2.5 / 3.0 N s/mm) on the same scenario and "
            "damper delay (`ridegym.agents.baselines.baseline_grip_table`; passive and lookup controllers at 1 kHz "
            "control, semi-active laws at 1 kHz and 100 Hz; tables and optima matched to the delay). Absolute values: "
            "`format_baseline_table(table, 'average_grip_index')`.",
            "",
            format_baseline_table(table),
            "",
            "Runs that ended early: " + ("; ".join(
                f"{b} @{hz:g} Hz, {d:g} ms delay: {', '.join(g.scenario)} ({', '.join(sorted(set(g.failure)))})"
                for (b, hz, d), g in table[table.failure != ""].groupby(["baseline", "control_hz", "damper_delay_ms"]))
                or "none") + ".",
        ])
    prov = run_provenance(workers=args.workers)
    head = [
        "# Reproduction of the thesis's optimisation studies on ridegym's model",
        "",
        f"Generated by `ridegym reproduce` ({prov['date_utc']}, ridegym {prov['ridegym_version']}, commit "
        f"{prov['git_commit']}, {time.perf_counter() - t0:.0f} s). Passive damping optimised with "
        "`ridegym.agents.optimise.optimise_passive` (0.2-30 N s/mm, Sobol screening + L-BFGS-B in log damping, "
        "deterministic), 10 kHz physics unless stated. Thesis numbers from `lookup_tables/` (as printed).",
        "",
        "**How trends are judged.** Along a sweep a quantity *rises* or *falls* when its end-to-end change is at "
        f"least {FLAT_PCT:g} % and the Spearman rank correlation with the swept variable agrees in sign with "
        f"|rho| > {RHO}; under {FLAT_PCT:g} % it is *flat*; otherwise *mixed*. A trend is reproduced when ridegym's "
        "direction equals the thesis's (or the stated rule holds). Absolute index values are not compared: the "
        "thesis's roads are known only as figures and its Excel model differs in detail "
        "(see docs/MODEL.md), so only directions and ratios carry over.",
        "",
        provenance_line(),
        "",
        f"## Summary: {n_ok} of {len(trends)} trends reproduced",
        "",
        trend_table(trends),
        "",
        context(res),
        "",
    ]
    body = "\n\n".join([s1, s2, s3, s4, s5, s6] + ([baseline_md] if baseline_md else []))
    atomic_write_text(out_path, "\n".join(head) + "\n" + body + "\n")
    print(f"wrote {out_path}: {n_ok}/{len(trends)} trends reproduced, {time.perf_counter() - t0:.0f} s")
    return 0


def context(res: dict) -> str:
    """What differs between the two models, from the runs (not assumed)."""
    t47 = thesis("thesis_table_4_7.csv")
    ours = np.array([res[f"road:{k}"]["damping"] for k in range(1, 6)]) / 1000.0
    th = np.vstack([t47[(t47.road == f"road_{k}") & (t47.damping_set == f"road_{k}_optimised")][list(DAMP)]
                    .to_numpy(float) for k in range(1, 6)])
    base = BASE_DAMPING_N_S_PER_M / 1000.0
    return (f"On the random roads ridegym's optima have a median of {np.median(ours):.2f} N s/mm (range "
            f"{ours.min():.2f}-{ours.max():.2f}), below the base setting ({base.min():g}-{base.max():g}); the "
            f"thesis's have a median of {np.median(th):.2f} N s/mm ({th.min():.2f}-{th.max():.2f}), above it. "
            "Trends that depend on where the optimum lies can differ for that reason alone; the reasons found "
            "for each trend that does not reproduce are in the note column.")


if __name__ == "__main__":
    raise SystemExit(main())
