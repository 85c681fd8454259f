"""Benchmark the physics kernel against a bare numba loop of the same model, and time simulate().

Prints (stdout only, no files):

1. substeps per second per core of ``RideEngine.advance`` (the production kernel) for N = 1 and
   N = 64 bikes on a 5 s ISO 8608 random road, as one call per episode and as 100 Hz control
   steps, beside a bare loop written here (same 4-DOF equations and road lookup; linear springs
   and dampers with the compression/rebound switch, tyre lift-off; no delay buffer, trace, bump
   stops, input series, valve lag, failure checks or accumulators beyond one sum), and the ratio
   (target >= 0.7);
2. ``ridegym.simulate('random_road', damping=...)`` (5 s at 10 kHz) with and without trace
   (target < 0.05 s), and where the time goes (scenario build / engine set-up / kernel /
   metrics / DataFrame).

Every figure is the best of ``--repeats`` runs after a warm-up (numba compilation excluded).
Usage: ``python scripts/bench_physics.py [--repeats 7] [--n-large 64]``.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from dataclasses import dataclass

import numba as nb
import numpy as np

import ridegym
from ridegym import VehicleParams, make_scenario, simulate
from ridegym.physics import dynamics as dyn
from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M, RideEngine
from ridegym.physics.roads import ROAD_DX_M


@dataclass
class Args:
    repeats: int = 9
    """timed repeats per figure; the best is reported"""
    n_large: int = 64
    """batch size of the large-batch measurement"""
    physics_hz: float = 10_000.0
    """integration rate [Hz]"""
    control_hz: float = 100.0
    """control rate of the per-step measurement [Hz]"""
    scenario: str = "random_road"
    """named scenario to run (5 s)"""


def parse_args() -> Args:
    from ridegym.core.field_flags import add_field_flags

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_field_flags(parser, Args)  # help: the string under each field
    return Args(**vars(parser.parse_args()))


# ----------------------------------------------------------------------------- the bare loop
@nb.njit(cache=True, inline="always", fastmath=dyn.FASTMATH)
def _road_lookup(road, i, start, dx, x):
    """Same lookup as the kernel: linear in distance, end heights held, slope of the segment."""
    n = road.shape[1]
    u = (x - start) / dx
    if u <= 0.0:
        return road[i, 0], 0.0
    j = int(u)
    if j >= n - 1:
        return road[i, n - 1], 0.0
    slope = (road[i, j + 1] - road[i, j]) / dx
    return road[i, j] + (u - j) * dx * slope, slope


@nb.njit(cache=True, fastmath=dyn.FASTMATH)  # the kernel's own compiler flags: a like-for-like floor
def bare_advance(state, command, params, road, road_start, road_dx, speed, dt, n_sub, out_sum):
    """The model's 4-DOF equations with nothing else: the speed of light for ``dyn.advance``."""
    ms, mfu, mru = params[dyn.P_MS], params[dyn.P_MFU], params[dyn.P_MRU]
    a, b, iyy, g = params[dyn.P_A], params[dyn.P_B], params[dyn.P_IYY], params[dyn.P_G]
    wheelbase = a + b
    kf, kr = params[dyn.P_KF], params[dyn.P_KR]
    ktf, ctf, ktr, ctr = params[dyn.P_KTF], params[dyn.P_CTF], params[dyn.P_KTR], params[dyn.P_CTR]
    sagf, sagr, dtf, dtr = params[dyn.P_SAGF], params[dyn.P_SAGR], params[dyn.P_DTF], params[dyn.P_DTR]
    for i in range(state.shape[0]):
        cfc, cfr, crc, crr = command[i, 0], command[i, 1], command[i, 2], command[i, 3]
        z, th, zfu, zru = state[i, dyn.S_Z], state[i, dyn.S_PITCH], state[i, dyn.S_ZFU], state[i, dyn.S_ZRU]
        vz, vth, vfu, vru = state[i, dyn.S_VZ], state[i, dyn.S_VPITCH], state[i, dyn.S_VFU], state[i, dyn.S_VRU]
        x = state[i, dyn.S_X]
        s = 0.0
        for _ in range(n_sub):
            uf, sf = _road_lookup(road, i, road_start[i], road_dx, x)
            ur, sr = _road_lookup(road, i, road_start[i], road_dx, x - wheelbase)
            travel_f = zfu - (z + a * th)
            travel_r = zru - (z - b * th)
            rate_f = vfu - (vz + a * vth)
            rate_r = vru - (vz - b * vth)
            fs_f = kf * (sagf + travel_f) + (cfc if rate_f > 0.0 else cfr) * rate_f
            fs_r = kr * (sagr + travel_r) + (crc if rate_r > 0.0 else crr) * rate_r
            ft_f = 0.0
            defl = dtf + uf - zfu
            if defl > 0.0:
                ft_f = ktf * defl + ctf * (sf * speed - vfu)
                if ft_f < 0.0:
                    ft_f = 0.0
            ft_r = 0.0
            defl = dtr + ur - zru
            if defl > 0.0:
                ft_r = ktr * defl + ctr * (sr * speed - vru)
                if ft_r < 0.0:
                    ft_r = 0.0
            az = (fs_f + fs_r - ms * g) / ms
            ath = (a * fs_f - b * fs_r) / iyy
            afu = (ft_f - fs_f) / mfu - g
            aru = (ft_r - fs_r) / mru - g
            s += ft_f
            vz += az * dt
            vth += ath * dt
            vfu += afu * dt
            vru += aru * dt
            z += vz * dt
            th += vth * dt
            zfu += vfu * dt
            zru += vru * dt
            x += speed * dt
        state[i, dyn.S_Z], state[i, dyn.S_PITCH], state[i, dyn.S_ZFU], state[i, dyn.S_ZRU] = z, th, zfu, zru
        state[i, dyn.S_VZ], state[i, dyn.S_VPITCH], state[i, dyn.S_VFU], state[i, dyn.S_VRU] = vz, vth, vfu, vru
        state[i, dyn.S_X] = x
        out_sum[i] = s


# the same loop compiled without the kernel's fastmath flags (plain @njit), for reference
bare_advance_plain = nb.njit(cache=False)(bare_advance.py_func)  # cache=False: same name as bare_advance


def best_of(repeats: int, setup, run) -> float:
    """Best wall time of ``run()`` over ``repeats`` calls, ``setup()`` untimed before each."""
    best = math.inf
    for _ in range(repeats):
        setup()
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best


if __name__ == "__main__":
    args = parse_args()
    params = VehicleParams()
    scen = make_scenario(args.scenario)
    inputs = scen.build(params.wheelbase_m)
    n_total = int(round(scen.duration_s * args.physics_hz))
    damping = BASE_DAMPING_N_S_PER_M
    print(f"ridegym {ridegym.__version__}, numba {nb.__version__}, numpy {np.__version__}, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs; kernel single-threaded")
    print(f"scenario {args.scenario!r}: {scen.duration_s:g} s at {args.physics_hz:g} Hz = {n_total} substeps per bike; "
          f"best of {args.repeats}\n")

    # ------------------------------------------------------------------ kernel vs bare loop
    rows = []
    for n in (1, args.n_large):
        engine = RideEngine(n, params, args.physics_hz, args.control_hz)
        n_steps = n_total // engine.substeps

        def load(engine=engine, n=n):
            for i in range(n):
                engine.load(i, inputs, damping)

        def one_call(engine=engine):
            engine.advance(substeps=n_total)

        def control_steps(engine=engine, n_steps=n_steps):
            for _ in range(n_steps):
                engine.advance()

        # the bare loop reads the same road arrays and the same packed parameters
        bare_state = np.zeros((n, dyn.STATE_SIZE))
        bare_sum = np.zeros(n)
        command = np.tile(damping, (n, 1))

        def bare_setup(engine=engine, load=load, bare_state=bare_state):
            load()
            bare_state[:] = engine.state

        def bare_one_call(engine=engine, bare_state=bare_state, command=command, bare_sum=bare_sum):
            bare_advance(bare_state, command, engine.packed, engine.road, engine.road_start, ROAD_DX_M,
                         scen.speed_mps, engine.dt_s, n_total, bare_sum)

        def bare_plain_call(engine=engine, bare_state=bare_state, command=command, bare_sum=bare_sum):
            bare_advance_plain(bare_state, command, engine.packed, engine.road, engine.road_start, ROAD_DX_M,
                               scen.speed_mps, engine.dt_s, n_total, bare_sum)

        load()
        one_call()  # warm-up (compiles or loads the cache)
        kernel_final = engine.state.copy()
        bare_setup()
        bare_one_call()
        # the bare loop must integrate the same trajectory as the kernel (no stop is reached on this road)
        check = np.max(np.abs(bare_state[:, dyn.S_Z:dyn.S_VRU + 1] - kernel_final[:, dyn.S_Z:dyn.S_VRU + 1]))
        bare_setup()
        bare_plain_call()  # warm-up of the plain variant
        # interleaved, so that load from other processes hits all three alike
        t_kernel = t_control = t_bare = t_plain = math.inf
        for _ in range(args.repeats):
            t_kernel = min(t_kernel, best_of(1, load, one_call))
            t_bare = min(t_bare, best_of(1, bare_setup, bare_one_call))
            t_plain = min(t_plain, best_of(1, bare_setup, bare_plain_call))
            t_control = min(t_control, best_of(1, load, control_steps))
        rows.append((n, n * n_total / t_kernel, n * n_total / t_control, n * n_total / t_bare, check,
                     engine.status.max(), n * n_total / t_plain))

    print("Kernel throughput (substeps per second per core); bare loop with the kernel's fastmath flags,")
    print("and, in the last two columns, the same bare loop as plain @njit")
    print(f"{'N':>4} {'kernel, 1 call':>16} {'kernel, ' + format(args.control_hz, 'g') + ' Hz steps':>22} "
          f"{'bare loop':>14} {'ratio 1 call':>13} {'ratio steps':>12} {'max |state diff|':>17} "
          f"{'bare plain':>12} {'ratio plain':>12}")
    for n, k1, kc, kb, check, status, kp in rows:
        print(f"{n:>4} {k1 / 1e6:>13.2f} M {kc / 1e6:>19.2f} M {kb / 1e6:>11.2f} M {k1 / kb:>13.2f} {kc / kb:>12.2f} "
              f"{check:>17.1e} {kp / 1e6:>9.2f} M {k1 / kp:>12.2f}" + ("" if status == 0 else "  (a kernel slot failed!)"))
    worst = min(min(r[1], r[2]) / r[3] for r in rows)
    print(f"target: kernel >= 0.7 x bare loop -> {'met' if worst >= 0.7 else 'NOT met'} (worst ratio {worst:.2f})\n")

    # ------------------------------------------------------------------ simulate()
    simulate(args.scenario, damping=damping, record_trace=True)  # warm-up
    simulate(args.scenario, damping=damping, record_trace=False)
    t_sim = {}
    for trace in (False, True):
        t_sim[trace] = best_of(args.repeats, lambda: None,
                               lambda trace=trace: simulate(args.scenario, damping=damping, record_trace=trace))

    def breakdown(trace: bool) -> dict[str, float]:
        """simulate()'s steps one by one (same calls as ridegym/envs/simulate.py)."""
        out = {}
        t0 = time.perf_counter()
        sc = ridegym.make_scenario(args.scenario)
        out["resolve scenario"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        eng = RideEngine(1, params, args.physics_hz, args.control_hz, trace_steps=n_total if trace else 0)
        out["engine set-up (arrays" + (", trace buffer)" if trace else ")")] = time.perf_counter() - t0
        t0 = time.perf_counter()
        inp = sc.build(params.wheelbase_m)
        out["scenario build (road, series)"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        eng.load(0, inp, damping)
        out["load (static offsets)"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        eng.advance(np.asarray(damping)[None, :], substeps=n_total)
        out["kernel"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        eng.metrics(0)
        out["metrics"] = time.perf_counter() - t0
        if trace:
            t0 = time.perf_counter()
            eng.trace_frame(0)
            out["trace DataFrame"] = time.perf_counter() - t0
        return out

    print(f"simulate({args.scenario!r}, damping=...), {scen.duration_s:g} s at {args.physics_hz:g} Hz")
    print(f"{'':34} {'no trace':>10} {'with trace':>11}")
    parts = {}
    for trace in (False, True):
        runs = [breakdown(trace) for _ in range(args.repeats)]
        parts[trace] = {k: min(r[k] for r in runs) for k in runs[0]}
    keys = list(dict.fromkeys(list(parts[True]) + list(parts[False])))
    for k in keys:
        cells = [parts[tr].get(k) for tr in (False, True)]
        if k.startswith("engine set-up") and k not in parts[False]:
            cells[0] = parts[False].get("engine set-up (arrays)")
        if k == "engine set-up (arrays)":
            continue
        print(f"  {k:32} " + " ".join(f"{c * 1000:>9.2f} ms" if c is not None else f"{'-':>12}" for c in cells))
    print(f"  {'sum of the parts':32} {sum(parts[False].values()) * 1000:>9.2f} ms {sum(parts[True].values()) * 1000:>9.2f} ms")
    print(f"  {'simulate() total':32} {t_sim[False] * 1000:>9.2f} ms {t_sim[True] * 1000:>9.2f} ms")
    print(f"target: < 50 ms -> no trace {'met' if t_sim[False] < 0.05 else 'NOT met'}, "
          f"with trace {'met' if t_sim[True] < 0.05 else 'NOT met'}")
