"""The physics kernel: one numba function that advances a batch of bikes.

Model (docs/MODEL.md has the equations with thesis numbers): a rigid sprung body (heave ``z``
at the CoG, pitch ``theta`` nose-up positive) on two unsprung masses (``z_fu``, ``z_ru``), the
body's axle points at ``z + a theta`` and ``z - b theta`` (thesis Eq 4-46 to 4-51, docs/MODEL.md
section 2). Positions are measured from static equilibrium at zero bank; springs carry their static
preload. Suspension travel is compression positive: ``travel = z_u - z_s``.

Per substep (semi-implicit Euler, fixed ``dt``):

* inputs: brake [bar], bank [rad], speed [m/s] interpolated from the scenario series; road
  height and slope at the front contact (``x``) and the rear one (``x - L``);
* suspension force = spring + damper + bump stop (``_spring_force``, ``_damper_force``, ``_stop_force``). The spring is
  ``K (sag + travel) k_bank``, held at >= 0 by its seat with ``spring_model="seated"``; the damper
  is ``C v`` with ``C`` the compression or rebound coefficient by the sign of ``v`` (MODEL.md
  section 2), under one of three delay models (MODEL.md section 10): ``"thesis"`` (``v`` the travel
  rate ``damper_delay`` earlier, thesis 4.9), ``"command"`` (``C`` the coefficient commanded
  ``damper_delay`` earlier, ``v`` the present rate) or ``"hydraulic"`` (a Maxwell element: the
  valve's ``C`` in series with a fixed stiffness ``k_s``, :func:`maxwell_force`, passive for any
  command);
* tyre force = ``max(0, K_t defl k_bank + C_t defl_rate)`` while in contact, else 0
  (:func:`_tyre_force`);
* brake load transfer ``F_bf h / L`` down at the front, up at the rear (Eq 4-48, 4-49), and
  optionally the pro-dive force ``F_bf tan(caster)`` along the fork;
* bank: ``k_bank = cos(bank)`` on the spring terms (thesis) or load factor ``1 / cos(bank)`` on
  gravity with the road projected by ``cos(bank)`` (``bank_model="load_factor"``);
* optional first-order valve lag on the commanded coefficients;
* with the ``"capacity"`` grip measure, the force capacity each tyre keeps: its load relaxed in
  travelled distance (:func:`relaxation_factor`) through the load-sensitive friction
  (:func:`capacity_ratio`). It feeds the episode sums and the reward alone, never the motion: the
  vertical load acts on the wheel at once, what lags is the horizontal force the tyre builds.

All arrays are batched over environments (first axis). Nothing here imports gymnasium.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ridegym.physics.actions import action_to_damping_scalar  # the one action map (not under fastmath: bit-exact)
from ridegym.physics.laws import L_ALPHA, L_CODE, L_FORM, L_GAIN_F, L_HI, L_LO, L_OFF_F, LAW_GROUNDHOOK, LAW_HYBRID, LAW_SKYHOOK
from ridegym.physics.params import VehicleParams

__all__ = [
    "law_corner_damping_rows",
    "STATE_SIZE",
    "ACC_SIZE",
    "BLOCK_SIZE",
    "TRACE_COLUMNS",
    "FAILURE_REASONS",
    "pack_params",
    "advance",
    "control_step",
    "control_step_threaded",
    "static_residual",
    "write_start_readings",
    "write_observations",
    "static_offsets",
    "DELAY_MODELS",
    "maxwell_force",
    "GRIP_MEASURES",
    "friction_ratio",
    "capacity_ratio",
    "relaxation_factor",
]

# LLVM may fuse multiply-adds and ignore the sign of zero; NaN and inf keep their IEEE meaning,
# which the failure detection relies on (no "nnan" / "ninf")
FASTMATH = {"contract", "nsz", "arcp"}

# ----------------------------------------------------------------------------- state layout
S_Z, S_PITCH, S_ZFU, S_ZRU = 0, 1, 2, 3  # [m], [rad], [m], [m] from static equilibrium
S_VZ, S_VPITCH, S_VFU, S_VRU = 4, 5, 6, 7  # [m/s], [rad/s], [m/s], [m/s]
S_X, S_T = 8, 9  # front contact distance [m], time [s]
S_CFC, S_CFR, S_CRC, S_CRR = 10, 11, 12, 13  # applied damping (after valve lag) [N s/m]
S_AZ, S_APITCH = 14, 15  # last heave [m/s^2] and pitch [rad/s^2] accelerations
S_FTF, S_FTR = 16, 17  # last tyre contact forces [N]
S_UF, S_UR = 18, 19  # last road heights under the wheels [m]
S_AIRF, S_AIRR = 20, 21  # continuous time in the air [s]
S_STEP = 22  # substeps taken this episode
S_BRAKE, S_BANK, S_SPEED = 23, 24, 25  # inputs at the current time
S_HYDF, S_HYDR = 26, 27  # forces of the hydraulic model's Maxwell elements [N] (its series springs' state)
S_RELF, S_RELR = 28, 29  # relaxed tyre loads of the grip capacity measure [N] (MODEL.md section 3)
STATE_SIZE = 30

# damper delay models (MODEL.md section 10); the kernel takes the index
DELAY_MODELS = ("thesis", "command", "hydraulic")
DELAY_THESIS, DELAY_COMMAND, DELAY_HYDRAULIC = 0, 1, 2

# grip measures (MODEL.md section 8): what the episode sums and the reward's grip terms measure
GRIP_THESIS, GRIP_CAPACITY = 0, 1
GRIP_CODES = {"thesis": GRIP_THESIS, "capacity": GRIP_CAPACITY}  # the timing row's code of each measure
GRIP_MEASURES = tuple(GRIP_CODES)
# the capacity measure's distribution: a histogram of the capacity ratio per wheel, CAP_BINS bins
# of CAP_BIN_WIDTH from 0 (the last bin holds everything above), for its worst-1 % figure
CAP_BINS = 400
CAP_BIN_WIDTH = 0.005
# load-sensitive friction: mu(Fz) / mu0 never falls below this fraction (the law stays positive)
MU_FLOOR_FRACTION = 0.1

# ----------------------------------------------------------------------------- timing layout
T_ROAD_DX, T_SERIES_DT, T_DT, T_VALVE_ALPHA, T_DELAY_MODE, T_HYD_KDT, T_WK_EVERY, T_GRIP = range(8)
TIMING_SIZE = 8

# ----------------------------------------------------------------------------- params layout
(
    P_MS, P_MFU, P_MRU, P_A, P_B, P_H, P_IYY, P_G,
    P_KF, P_KR, P_KTF, P_CTF, P_KTR, P_CTR,
    P_SAGF, P_SAGR, P_DTF, P_DTR, P_WF, P_WR,
    P_LFC, P_LFR, P_LRC, P_LRR, P_KBS, P_CBS,
    P_BRAKE, P_BANKMODEL, P_DAMPSCALE,
    P_MAX_TRAVEL, P_MAX_PITCH, P_MAX_RATE, P_MAX_AIR, P_MAX_PITCH_RATE,
    P_SEATED, P_PRODIVE, P_FORKCOS, P_RELAX, P_KMU,
) = range(39)
PARAMS_SIZE = 39

# runaway limits: beyond them the episode ends with a reason (never a NaN)
MAX_TRAVEL_M = 0.35  # |suspension travel| [m]: the stops hold well inside this
MAX_PITCH_RAD = 0.5  # |pitch| [rad]
MAX_RATE_M_PER_S = 25.0  # |any vertical velocity| [m/s]
MAX_PITCH_RATE_RAD_PER_S = 20.0  # |pitch rate| [rad/s]
MAX_AIRBORNE_S = 1.0  # continuous lift-off of one wheel [s]: beyond it the bike has left the road
ACCEL_RANGE_MPS2 = 50 * 9.81  # accelerometer full scale in the observation [m/s^2]
TYRE_FORCE_RANGE_N = 100_000.0  # tyre-force full scale in the 'full' observation [N]

# ----------------------------------------------------------------------------- accumulators
(
    A_N, A_SF1, A_SF2, A_SR1, A_SR2, A_SAZ1, A_SAZ2, A_SAP1, A_SAP2,
    A_LIFTF, A_LIFTR, A_BUMPF, A_BUMPR, A_MAXCF, A_MAXRF, A_MAXCR, A_MAXRR,
    A_WK1, A_WK2, A_WKN, A_CAPF, A_CAPR,
) = range(22)
# the capacity histograms (front, then rear) follow the sums
A_CAPHF = 22
A_CAPHR = A_CAPHF + CAP_BINS
ACC_SIZE = A_CAPHR + CAP_BINS
# comfort filter state per slot: box sum, box count, then two states per second-order section
WK_BOX, WK_COUNT, WK_Z = 0, 1, 2
B_N, B_DLCF, B_DLCR, B_AZ2 = range(4)
BLOCK_SIZE = 4

FAILURE_REASONS = {
    0: "",
    1: "non-finite state",
    2: "suspension travel runaway",
    3: "pitch runaway",
    4: "velocity runaway",
    5: "front wheel airborne too long",
    6: "rear wheel airborne too long",
}

TRACE_COLUMNS = (
    "time_s", "road_front_m", "road_rear_m", "brake_pressure_bar", "bank_angle_deg", "speed_mps",
    "heave_m", "pitch_rad", "front_wheel_m", "rear_wheel_m",
    "front_travel_m", "rear_travel_m", "front_travel_rate_mps", "rear_travel_rate_mps",
    "front_tyre_force_n", "rear_tyre_force_n", "front_damper_force_n", "rear_damper_force_n",
    "front_bump_stop_force_n", "rear_bump_stop_force_n",
    "heave_accel_mps2", "pitch_accel_degps2",
    "front_compression_damping_nspm", "front_rebound_damping_nspm",
    "rear_compression_damping_nspm", "rear_rebound_damping_nspm",
    "front_spring_force_n", "rear_spring_force_n", "front_fork_travel_m",
)
TRACE_SIZE = len(TRACE_COLUMNS)


def pack_params(p: VehicleParams) -> np.ndarray:
    """Flatten ``p`` and its derived quantities into the kernel's parameter vector."""
    out = np.zeros(PARAMS_SIZE)
    out[P_MS], out[P_MFU], out[P_MRU] = p.sprung_mass_kg, p.front_unsprung_mass_kg, p.rear_unsprung_mass_kg
    out[P_A], out[P_B], out[P_H] = p.cog_to_front_axle_m, p.cog_to_rear_axle_m, p.cog_height_m
    out[P_IYY], out[P_G] = p.pitch_inertia_kg_m2, p.gravity_m_per_s2
    out[P_KF], out[P_KR] = p.front_spring_n_per_m, p.rear_spring_n_per_m
    out[P_KTF], out[P_CTF] = p.front_tyre_stiffness_n_per_m, p.front_tyre_damping_n_s_per_m
    out[P_KTR], out[P_CTR] = p.rear_tyre_stiffness_n_per_m, p.rear_tyre_damping_n_s_per_m
    out[P_SAGF], out[P_SAGR] = p.front_sag_m, p.rear_sag_m
    out[P_DTF], out[P_DTR] = p.front_tyre_static_deflection_m, p.rear_tyre_static_deflection_m
    out[P_WF], out[P_WR] = p.front_static_tyre_load_n, p.rear_static_tyre_load_n
    out[P_LFC], out[P_LFR] = p.front_compression_limit_m, p.front_topout_m
    out[P_LRC], out[P_LRR] = p.rear_compression_limit_m, p.rear_topout_m
    out[P_KBS], out[P_CBS] = p.bump_stop_stiffness_n_per_m, p.bump_stop_damping_n_s_per_m
    out[P_BRAKE] = p.brake_force_per_bar_n
    out[P_BANKMODEL] = 0.0 if p.bank_model == "thesis" else 1.0
    out[P_DAMPSCALE] = p.caster_factor
    out[P_MAX_TRAVEL], out[P_MAX_PITCH] = MAX_TRAVEL_M, MAX_PITCH_RAD
    out[P_MAX_RATE], out[P_MAX_AIR] = MAX_RATE_M_PER_S, MAX_AIRBORNE_S
    out[P_MAX_PITCH_RATE] = MAX_PITCH_RATE_RAD_PER_S
    out[P_SEATED] = 1.0 if p.spring_model == "seated" else 0.0
    out[P_PRODIVE] = p.pro_dive_factor
    out[P_FORKCOS] = math.cos(math.radians(p.caster_angle_deg))
    out[P_RELAX] = p.tyre_relaxation_length_m
    out[P_KMU] = p.tyre_friction_load_sensitivity
    return out


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def _interp_series(series, i, t, dt_series):
    """Brake [bar], bank [rad], speed [m/s], cos(bank), 1/cos(bank) at time ``t`` (linear)."""
    n = series.shape[1]
    u = t / dt_series
    j = int(u)
    if j < 0:
        j = 0
    if j > n - 2:
        j = n - 2
    w = u - j
    if w < 0.0:
        w = 0.0
    elif w > 1.0:
        w = 1.0
    s0 = series[i, j]
    s1 = series[i, j + 1]
    return (s0[0] + w * (s1[0] - s0[0]), s0[1] + w * (s1[1] - s0[1]), s0[2] + w * (s1[2] - s0[2]),
            s0[3] + w * (s1[3] - s0[3]), s0[4] + w * (s1[4] - s0[4]))


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def _road_at(road, i, start, inv_dx, x):
    """Road height [m] and slope [-] at distance ``x`` (linear; ends held)."""
    n = road.shape[1]
    u = (x - start) * inv_dx
    if u <= 0.0:
        return road[i, 0], 0.0
    j = int(u)
    if j >= n - 1:
        return road[i, n - 1], 0.0
    h0 = road[i, j]
    dh = road[i, j + 1] - h0
    return h0 + (u - j) * dh, dh * inv_dx


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def _spring_force(k_spring, sag, travel, k_scale, floor):
    """Coil spring [N], compression positive: ``K (sag + travel) k_bank`` (Eq 4-46 to 4-51), held
    at or above ``floor``: 0 for a spring that rests on its seat and never pulls, -inf for the
    thesis's linear law (MODEL.md section 2)."""
    return max(k_spring * (sag + travel) * k_scale, floor)


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def _damper_force(c_comp, c_reb, rate):
    """Damper [N]: the compression or rebound coefficient by the sign of ``rate`` (MODEL.md 2)."""
    return (c_comp if rate > 0.0 else c_reb) * rate


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def maxwell_force(force, rate, c_comp, c_reb, k_dt):
    """The hydraulic delay model's damper force [N] after one step (MODEL.md section 4): the valve's
    coefficient ``C`` in series with the fixed stiffness ``k_s`` of the oil and mounts (a Maxwell
    element), ``force`` its force a step ago, ``rate`` the present travel rate, ``k_dt = k_s dt``.

    Backward Euler in the series spring's deflection ``e = F / k_s`` with the travel increment
    ``rate dt``: ``e' = e + rate dt - dt F' / C``, so ``F' = C (F + k_dt rate) / (C + k_dt)``; ``C``
    is the compression coefficient when the element is pushed (``F + k_dt rate > 0``, the sign of
    ``F'`` and of the valve's flow), else the rebound one. The step is passive for any sequence of
    ``C >= 0``: with ``W = F' rate dt`` the work the damper absorbs in the step and
    ``E = F^2 / (2 k_s)`` the energy in its spring,
    ``W = E' - E + (F' - F)^2 / (2 k_s) + dt F'^2 / C >= E' - E``, so the work absorbed since a start
    at ``F = 0`` is never negative (``C = 0``: ``F' = 0``, ``W = 0``, the spring's energy lost in the
    open valve).
    """
    x = force + k_dt * rate
    c = c_comp if x > 0.0 else c_reb
    return c * x / (c + k_dt)


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def _stop_force(travel, rate, lim_c, lim_r, k_bs, c_bs):
    """Bump stop beyond ``lim_c`` of compression, top-out beyond ``lim_r`` of rebound [N]: a soft
    spring with large damping that pushes and never holds (thesis section 5)."""
    stop = 0.0
    pen = travel - lim_c
    if pen > 0.0:
        stop = k_bs * pen + c_bs * rate
        if stop < 0.0:
            stop = 0.0
    else:
        pen = -lim_r - travel
        if pen > 0.0:
            stop = k_bs * pen - c_bs * rate
            stop = -stop if stop > 0.0 else 0.0
    return stop


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def _tyre_force(defl0, road, road_rate, z_u, v_u, k_tyre, c_tyre, k_scale):
    """Tyre contact force [N]: linear spring and damper while in contact, never pulling (MODEL.md 2)."""
    defl = defl0 + road - z_u
    tyre = 0.0
    if defl > 0.0:
        tyre = k_tyre * defl * k_scale + c_tyre * (road_rate - v_u)
        if tyre < 0.0:
            tyre = 0.0
    return tyre


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def friction_ratio(load_n, static_load_n, k_mu):
    """Load-sensitive friction ``mu(Fz) / mu0 = 1 + k_mu (Fz - Fz0) / Fz0`` with ``Fz0`` the wheel's
    static load (Pacejka's pDy2 form, MODEL.md section 3), held at or above ``MU_FLOOR_FRACTION``."""
    return max(1.0 + k_mu * (load_n - static_load_n) / static_load_n, MU_FLOOR_FRACTION)


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def capacity_ratio(relaxed_load_n, static_load_n, k_mu):
    """The force capacity ``mu(Fz) Fz`` of a tyre carrying ``relaxed_load_n``, relative to its static
    capacity ``mu0 Fz0`` (1 at the static load)."""
    return friction_ratio(relaxed_load_n, static_load_n, k_mu) * relaxed_load_n / static_load_n


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def relaxation_factor(speed_mps, dt_s, relaxation_length_m):
    """Per-substep factor of the tyre's first-order lag in travelled distance,
    ``1 - exp(-v dt / sigma)`` (1 for ``sigma = 0``: the point contact)."""
    if relaxation_length_m <= 0.0:
        return 1.0
    return -math.expm1(-abs(speed_mps) * dt_s / relaxation_length_m)


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def _failure_code(nz, nth, nzfu, nzru, nvz, nvth, nvfu, nvru, ntf, ntr, nair_f, nair_r,
                  max_travel, max_pitch, max_rate, max_pitch_rate, max_air):
    """0 while the new state is sound, else a ``FAILURE_REASONS`` code. One chain of comparisons
    on the hot path (NaN fails every comparison, so it lands here too; every position enters the
    travels and the pitch); the reason is worked out only when something is wrong."""
    ok = ((abs(ntf) <= max_travel) & (abs(ntr) <= max_travel) & (abs(nth) <= max_pitch)
          & (abs(nvz) <= max_rate) & (abs(nvfu) <= max_rate) & (abs(nvru) <= max_rate)
          & (abs(nvth) <= max_pitch_rate) & (nair_f <= max_air) & (nair_r <= max_air))
    if ok:
        return 0
    if not (math.isfinite(nz) and math.isfinite(nth) and math.isfinite(nzfu) and math.isfinite(nzru)
            and math.isfinite(nvz) and math.isfinite(nvth) and math.isfinite(nvfu) and math.isfinite(nvru)):
        return 1
    if abs(ntf) > max_travel or abs(ntr) > max_travel:
        return 2
    if abs(nth) > max_pitch:
        return 3
    if nair_f > max_air:
        return 5
    if nair_r > max_air:
        return 6
    return 4


@nb.njit(cache=True, inline="always")
def _wk_update(wk, sos, x):
    """One sample ``x`` through the comfort filter's second-order sections (transposed direct form
    II, states in ``wk[WK_Z:]``); returns the filtered sample."""
    for s in range(sos.shape[0]):
        z1 = wk[WK_Z + 2 * s]
        z2 = wk[WK_Z + 2 * s + 1]
        y = sos[s, 0] * x + z1
        wk[WK_Z + 2 * s] = sos[s, 1] * x - sos[s, 4] * y + z2
        wk[WK_Z + 2 * s + 1] = sos[s, 2] * x - sos[s, 5] * y
        x = y
    return x


@nb.njit(cache=True, fastmath=FASTMATH)
def advance(state, command, params, road, road_start, series, end_step, timing, delay_buf, delay_pos, wk_sos,
            wk_state, acc, block, status, trace, n_sub, i0, i1):
    """Advance the active slots ``i0:i1`` ``n_sub`` substeps of ``dt`` with ``command`` held.

    Two compiled copies of one loop (:func:`_advance`): without any damper delay or the capacity
    grip measure (the common case, whose loop then holds no code of either) and with them, so the
    delay models and the capacity measure cost nothing where they are not used.

    The arguments before ``n_sub`` are :attr:`ridegym.physics.engine.RideEngine.kernel_args`, in that
    order (the engine is the one caller of the kernel, so the list is spelled out there alone).

    :param state: (N, STATE_SIZE) float64, updated in place.
    :param command: (N, 4) commanded damping [N s/m]: front comp, front reb, rear comp, rear reb.
    :param params: (PARAMS_SIZE,) from :func:`pack_params`.
    :param road: (N, M) road heights [m] from ``road_start[i]`` every ``road_dx`` [m].
    :param series: (N, K, 5) brake [bar], bank [rad], speed [m/s], cos(bank), 1/cos(bank) every
        ``series_dt`` [s].
    :param end_step: (N,) int64, the substep count at which each episode ends: never passed.
    :param timing: (TIMING_SIZE,) the scalars (``T_*``): road grid step [m], input sample step
        [s], physics step [s], the valve's per-substep lag factor (1.0: no lag), the delay model
        (``DELAY_THESIS``, ``DELAY_COMMAND``, ``DELAY_HYDRAULIC``), the hydraulic model's series
        stiffness times the physics step ``k_s dt`` [N s/m] (0: no series compliance, a plain
        damper), and the substeps per comfort sample.
    :param delay_buf: (N, D, 4) ring buffer of the delay (D = 0: no delay): past travel rates
        (thesis model, columns 0-1) or past commanded coefficients (command model).
    :param wk_sos: (S, 6) second-order sections of the comfort weighting at the rate of one
        sample per ``timing[T_WK_EVERY]`` substeps (S = 0: off); ``wk_state``: (N, 2 + 2 S).
    :param acc: (N, ACC_SIZE) episode accumulators; ``block``: (N, BLOCK_SIZE) per-call sums.
    :param status: (N,) int64, 0 while healthy; set to a ``FAILURE_REASONS`` code, then frozen.
    :param trace: (N, T, TRACE_SIZE); rows written at the substep index when T > 0.
    """
    # the capacity grip measure runs in the copy with the delay code, whose loop tests each option
    # at run time, so the default loop holds none of its code either
    if (delay_buf.shape[1] > 0 or (int(timing[T_DELAY_MODE]) == DELAY_HYDRAULIC and timing[T_HYD_KDT] > 0.0)
            or int(timing[T_GRIP]) == GRIP_CAPACITY):
        _advance(state, command, params, road, road_start, series, end_step, timing, delay_buf, delay_pos, wk_sos,
                 wk_state, acc, block, status, trace, n_sub, i0, i1, True)
    else:
        _advance(state, command, params, road, road_start, series, end_step, timing, delay_buf, delay_pos, wk_sos,
                 wk_state, acc, block, status, trace, n_sub, i0, i1, False)


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def _advance(state, command, params, road, road_start, series, end_step, timing, delay_buf, delay_pos, wk_sos,
             wk_state, acc, block, status, trace, n_sub, i0, i1, with_delay):
    """The loop of :func:`advance`; ``with_delay`` is a compile-time constant (False: every delay
    branch and the capacity measure's fold away)."""
    road_dx, series_dt, dt = timing[T_ROAD_DX], timing[T_SERIES_DT], timing[T_DT]
    valve_alpha, hyd_kdt = timing[T_VALVE_ALPHA], timing[T_HYD_KDT]
    delay_mode, wk_every = int(timing[T_DELAY_MODE]), int(timing[T_WK_EVERY])
    capacity = with_delay and int(timing[T_GRIP]) == GRIP_CAPACITY
    sigma, k_mu = params[P_RELAX], params[P_KMU]
    inv_bin = 1.0 / CAP_BIN_WIDTH
    ms, mfu, mru = params[P_MS], params[P_MFU], params[P_MRU]
    a, b, h, iyy, g = params[P_A], params[P_B], params[P_H], params[P_IYY], params[P_G]
    wheelbase = a + b
    kf, kr = params[P_KF], params[P_KR]
    ktf, ctf, ktr, ctr = params[P_KTF], params[P_CTF], params[P_KTR], params[P_CTR]
    sagf, sagr, dtf, dtr = params[P_SAGF], params[P_SAGR], params[P_DTF], params[P_DTR]
    wf, wr = params[P_WF], params[P_WR]
    lfc, lfr, lrc, lrr = params[P_LFC], params[P_LFR], params[P_LRC], params[P_LRR]
    kbs, cbs = params[P_KBS], params[P_CBS]
    brake_gain = params[P_BRAKE]
    load_factor_model = params[P_BANKMODEL] > 0.5
    dscale = params[P_DAMPSCALE]
    spring_floor = 0.0 if params[P_SEATED] > 0.5 else -math.inf
    pro_dive = params[P_PRODIVE]
    inv_fork_cos = 1.0 / params[P_FORKCOS]
    n_delay = delay_buf.shape[1]
    rate_delay = with_delay and n_delay > 0 and delay_mode == DELAY_THESIS
    command_delay = with_delay and n_delay > 0 and delay_mode == DELAY_COMMAND
    hydraulic = with_delay and delay_mode == DELAY_HYDRAULIC and hyd_kdt > 0.0
    n_wk = wk_sos.shape[0]
    n_trace = trace.shape[1]
    rad2deg = 180.0 / math.pi

    max_travel, max_pitch = params[P_MAX_TRAVEL], params[P_MAX_PITCH]
    max_rate, max_air, max_pitch_rate = params[P_MAX_RATE], params[P_MAX_AIR], params[P_MAX_PITCH_RATE]
    inv_dx = 1.0 / road_dx
    inv_series_dt = 1.0 / series_dt
    has_lag = valve_alpha < 1.0
    inv_ms, inv_iyy, inv_mfu, inv_mru = 1.0 / ms, 1.0 / iyy, 1.0 / mfu, 1.0 / mru
    inv_wf, inv_wr, inv_g = 1.0 / wf, 1.0 / wr, 1.0 / g
    inv_wk_every = 1.0 / wk_every

    for i in range(i0, i1):
        for c in range(BLOCK_SIZE):
            block[i, c] = 0.0
        if status[i] != 0:
            continue
        # the state lives in locals for the block (register-resident), stored back at the end
        z, th, zfu, zru = state[i, S_Z], state[i, S_PITCH], state[i, S_ZFU], state[i, S_ZRU]
        vz, vth, vfu, vru = state[i, S_VZ], state[i, S_VPITCH], state[i, S_VFU], state[i, S_VRU]
        x, step = state[i, S_X], state[i, S_STEP]
        cfc, cfr, crc, crr = state[i, S_CFC], state[i, S_CFR], state[i, S_CRC], state[i, S_CRR]
        air_f, air_r = state[i, S_AIRF], state[i, S_AIRR]
        hyd_f, hyd_r = state[i, S_HYDF], state[i, S_HYDR]
        az, ath, ft_f, ft_r, uf, ur = (state[i, S_AZ], state[i, S_APITCH], state[i, S_FTF], state[i, S_FTR],
                                       state[i, S_UF], state[i, S_UR])
        # caster projection applies to the fork only; the rear shock's command is the wheel rate
        cmd_fc, cmd_fr = command[i, 0] * dscale, command[i, 1] * dscale
        cmd_rc, cmd_rr = command[i, 2], command[i, 3]
        # what the valve is asked for at each substep: the command, or the one of a delay ago
        tgt_fc, tgt_fr, tgt_rc, tgt_rr = cmd_fc, cmd_fr, cmd_rc, cmd_rr
        if not has_lag and not command_delay:  # the valve follows the command at once
            cfc, cfr, crc, crr = cmd_fc, cmd_fr, cmd_rc, cmd_rr
        n_acc = 0.0
        sf1 = sf2 = sr1 = sr2 = saz1 = saz2 = sap1 = sap2 = 0.0
        lift_f = lift_r = bump_f = bump_r = 0.0
        maxcf, maxrf, maxcr, maxrr = acc[i, A_MAXCF], acc[i, A_MAXRF], acc[i, A_MAXCR], acc[i, A_MAXRR]
        blk_f = blk_r = blk_c = 0.0
        cap_f = cap_r = 0.0
        rel_f, rel_r = state[i, S_RELF], state[i, S_RELR]
        relax_speed, relax = math.nan, 1.0  # the relaxation factor, worked out again when the speed changes
        road_start_i = road_start[i]
        pos = delay_pos[i]
        wk_box = wk_state[i, WK_BOX]
        wk_left = wk_every - int(wk_state[i, WK_COUNT])
        n_here = min(n_sub, max(int(end_step[i] - step), 0))
        n_series = series.shape[1]
        seg_end = -1.0  # substep index at which the current input segment ends
        brake = bank = speed = cb = inv_cb = 0.0
        d_brake = d_bank = d_speed = d_cb = d_inv_cb = 0.0
        # the substeps run in chunks that end where a comfort sample falls due (every wk_every
        # substeps from the episode start), so the inner loop carries no sample counter
        done = 0
        failed = False
        while done < n_here and not failed:
            m = min(wk_left, n_here - done)
            for _ in range(m):
                t = step * dt
                if step >= seg_end:
                    # inputs are linear between the series samples: evaluate at the segment start,
                    # then step them by a constant increment per substep until the next sample
                    brake, bank, speed, cb, inv_cb = _interp_series(series, i, t, series_dt)
                    j = min(int(t * inv_series_dt), n_series - 2)
                    if j < n_series - 2:
                        seg_end = math.ceil((j + 1) * series_dt / dt - 1e-9)
                        per_sub = dt * inv_series_dt
                        d_brake = (series[i, j + 1, 0] - series[i, j, 0]) * per_sub
                        d_bank = (series[i, j + 1, 1] - series[i, j, 1]) * per_sub
                        d_speed = (series[i, j + 1, 2] - series[i, j, 2]) * per_sub
                        d_cb = (series[i, j + 1, 3] - series[i, j, 3]) * per_sub
                        d_inv_cb = (series[i, j + 1, 4] - series[i, j, 4]) * per_sub
                    else:  # past the last sample: inputs held
                        seg_end = 1e300
                        d_brake = d_bank = d_speed = d_cb = d_inv_cb = 0.0
                else:
                    brake += d_brake
                    bank += d_bank
                    speed += d_speed
                    cb += d_cb
                    inv_cb += d_inv_cb
                # cos(bank) comes with the inputs, sampled with them (ScenarioInputs.series)
                if load_factor_model:
                    k_scale, g_eff, r_scale = 1.0, g * inv_cb, cb
                else:  # thesis Eq 4-46..4-51: springs scaled by cos(bank)
                    k_scale, g_eff, r_scale = cb, g, 1.0
                uf, sf = _road_at(road, i, road_start_i, inv_dx, x)
                ur, sr = _road_at(road, i, road_start_i, inv_dx, x - wheelbase)
                uf *= r_scale
                ur *= r_scale
                duf = sf * speed * r_scale
                dur = sr * speed * r_scale

                travel_f = zfu - (z + a * th)
                travel_r = zru - (z - b * th)
                rate_f = vfu - (vz + a * vth)
                rate_r = vru - (vz - b * vth)

                # damper delay (MODEL.md section 10): the rate the damper sees, or the coefficient
                # the valve is asked for, a delay ago
                vd_f, vd_r = rate_f, rate_r
                if rate_delay:  # thesis 4.9: transport delay of the travel rate
                    vd_f = delay_buf[i, pos, 0]
                    vd_r = delay_buf[i, pos, 1]
                    delay_buf[i, pos, 0] = rate_f
                    delay_buf[i, pos, 1] = rate_r
                    pos += 1
                    if pos == n_delay:
                        pos = 0
                elif command_delay:  # the valve receives the coefficient commanded a delay ago
                    tgt_fc, tgt_fr = delay_buf[i, pos, 0], delay_buf[i, pos, 1]
                    tgt_rc, tgt_rr = delay_buf[i, pos, 2], delay_buf[i, pos, 3]
                    delay_buf[i, pos, 0], delay_buf[i, pos, 1] = cmd_fc, cmd_fr
                    delay_buf[i, pos, 2], delay_buf[i, pos, 3] = cmd_rc, cmd_rr
                    pos += 1
                    if pos == n_delay:
                        pos = 0
                    if not has_lag:
                        cfc, cfr, crc, crr = tgt_fc, tgt_fr, tgt_rc, tgt_rr
                if has_lag:  # first-order valve lag on the coefficients the valve is asked for
                    cfc += valve_alpha * (tgt_fc - cfc)
                    cfr += valve_alpha * (tgt_fr - cfr)
                    crc += valve_alpha * (tgt_rc - crc)
                    crr += valve_alpha * (tgt_rr - crr)

                fs_f = _spring_force(kf, sagf, travel_f, k_scale, spring_floor)
                fs_r = _spring_force(kr, sagr, travel_r, k_scale, spring_floor)
                if hydraulic:  # the valve in series with the oil's and mounts' fixed compliance
                    fd_f = maxwell_force(hyd_f, vd_f, cfc, cfr, hyd_kdt)
                    fd_r = maxwell_force(hyd_r, vd_r, crc, crr, hyd_kdt)
                else:
                    fd_f = _damper_force(cfc, cfr, vd_f)
                    fd_r = _damper_force(crc, crr, vd_r)
                fb_f = _stop_force(travel_f, rate_f, lfc, lfr, kbs, cbs)
                fb_r = _stop_force(travel_r, rate_r, lrc, lrr, kbs, cbs)
                ft_f = _tyre_force(dtf, uf, duf, zfu, vfu, ktf, ctf, k_scale)
                ft_r = _tyre_force(dtr, ur, dur, zru, vru, ktr, ctr, k_scale)

                brake_force = brake * brake_gain  # Eq 4-52 (corrected)
                transfer = brake_force * h / wheelbase  # Eq 4-48, 4-49
                # front suspension as the body feels it: the fork's force less the brake's pro-dive
                # component along the fork, which compresses it (0 unless brake_pro_dive)
                susp_f = fs_f + fd_f + fb_f - brake_force * pro_dive
                susp_r = fs_r + fd_r + fb_r
                # body: heave at the CoG and pitch; the load transfer is a nose-down moment F_bf h
                az = (susp_f + susp_r - ms * g_eff) * inv_ms
                ath = (a * susp_f - b * susp_r - brake_force * h) * inv_iyy
                afu = (ft_f - susp_f) * inv_mfu - g_eff
                aru = (ft_r - susp_r) * inv_mru - g_eff

                # semi-implicit Euler into new locals; committed only if the new state is sound, so a
                # failed environment keeps its last finite, in-bounds state
                nvz = vz + az * dt
                nvth = vth + ath * dt
                nvfu = vfu + afu * dt
                nvru = vru + aru * dt
                nz = z + nvz * dt
                nth = th + nvth * dt
                nzfu = zfu + nvfu * dt
                nzru = zru + nvru * dt
                nair_f = air_f + dt if ft_f == 0.0 else 0.0
                nair_r = air_r + dt if ft_r == 0.0 else 0.0
                code = _failure_code(nz, nth, nzfu, nzru, nvz, nvth, nvfu, nvru, nzfu - nz - a * nth, nzru - nz + b * nth,
                                     nair_f, nair_r, max_travel, max_pitch, max_rate, max_pitch_rate, max_air)
                if code != 0:
                    status[i] = code
                    failed = True
                    break
                # the substep stands: record it (trace row and sums describe the state at time t)
                if n_trace > 0:
                    k = int(step)
                    if k < n_trace:
                        row = trace[i, k]
                        row[0] = t
                        row[1] = uf
                        row[2] = ur
                        row[3] = brake
                        row[4] = bank * rad2deg
                        row[5] = speed
                        row[6] = z
                        row[7] = th
                        row[8] = zfu
                        row[9] = zru
                        row[10] = travel_f
                        row[11] = travel_r
                        row[12] = rate_f
                        row[13] = rate_r
                        row[14] = ft_f
                        row[15] = ft_r
                        row[16] = fd_f
                        row[17] = fd_r
                        row[18] = fb_f
                        row[19] = fb_r
                        row[20] = az
                        row[21] = ath * rad2deg
                        row[22] = cfc
                        row[23] = cfr
                        row[24] = crc
                        row[25] = crr
                        row[26] = fs_f
                        row[27] = fs_r
                        row[28] = (lfr + travel_f) * inv_fork_cos

                # episode sums (thesis indexes, section 4.6.1-4.6.3, and ride metrics)
                e_f = ft_f - wf
                e_r = ft_r - wr
                ap = ath * rad2deg
                n_acc += 1.0
                sf1 += e_f
                sf2 += e_f * e_f
                sr1 += e_r
                sr2 += e_r * e_r
                saz1 += az
                saz2 += az * az
                sap1 += ap
                sap2 += ap * ap
                if ft_f == 0.0:
                    lift_f += 1.0
                if ft_r == 0.0:
                    lift_r += 1.0
                if fb_f != 0.0:
                    bump_f += 1.0
                if fb_r != 0.0:
                    bump_r += 1.0
                # largest travels: compression front/rear and rebound front/rear
                maxcf = travel_f if travel_f > maxcf else maxcf
                maxrf = -travel_f if -travel_f > maxrf else maxrf
                maxcr = travel_r if travel_r > maxcr else maxcr
                maxrr = -travel_r if -travel_r > maxrr else maxrr
                # ISO 2631-1 comfort: the heave acceleration averaged over each comfort sample
                # interval (a box filter before decimation), then weighted
                wk_box += az
                if capacity:
                    # the force capacity the tyres keep (MODEL.md section 3): the load relaxed in
                    # travelled distance, through the load-sensitive friction, over the static capacity;
                    # the reward's grip terms are the capacity lost
                    if speed != relax_speed:
                        relax_speed, relax = speed, relaxation_factor(speed, dt, sigma)
                    rel_f += relax * (ft_f - rel_f)
                    rel_r += relax * (ft_r - rel_r)
                    c_f = capacity_ratio(rel_f, wf, k_mu)
                    c_r = capacity_ratio(rel_r, wr, k_mu)
                    cap_f += c_f
                    cap_r += c_r
                    acc[i, A_CAPHF + min(int(c_f * inv_bin), CAP_BINS - 1)] += 1.0
                    acc[i, A_CAPHR + min(int(c_r * inv_bin), CAP_BINS - 1)] += 1.0
                    blk_f += 1.0 - c_f
                    blk_r += 1.0 - c_r
                else:
                    # reward sums: dynamic load about the quasi-static load (static + brake transfer)
                    load_factor = g_eff * inv_g
                    q_f = (ft_f - (wf * load_factor + transfer)) * inv_wf
                    q_r = (ft_r - (wr * load_factor - transfer)) * inv_wr
                    blk_f += q_f * q_f
                    blk_r += q_r * q_r
                az_g = az * inv_g
                blk_c += az_g * az_g

                z, th, zfu, zru, vz, vth, vfu, vru = nz, nth, nzfu, nzru, nvz, nvth, nvfu, nvru
                air_f, air_r = nair_f, nair_r
                if hydraulic:
                    hyd_f, hyd_r = fd_f, fd_r
                x += speed * dt
                step += 1.0
            if failed:
                break
            done += m
            wk_left -= m
            if wk_left == 0:  # the heave acceleration averaged over the interval, then weighted
                wk_left = wk_every
                if n_wk > 0:
                    y = _wk_update(wk_state[i], wk_sos, wk_box * inv_wk_every)
                    acc[i, A_WK1] += y
                    acc[i, A_WK2] += y * y
                    acc[i, A_WKN] += 1.0
                wk_box = 0.0

        state[i, S_Z], state[i, S_PITCH], state[i, S_ZFU], state[i, S_ZRU] = z, th, zfu, zru
        state[i, S_VZ], state[i, S_VPITCH], state[i, S_VFU], state[i, S_VRU] = vz, vth, vfu, vru
        state[i, S_X], state[i, S_STEP], state[i, S_T] = x, step, step * dt
        state[i, S_CFC], state[i, S_CFR], state[i, S_CRC], state[i, S_CRR] = cfc, cfr, crc, crr
        state[i, S_AZ], state[i, S_APITCH] = az, ath
        state[i, S_FTF], state[i, S_FTR] = ft_f, ft_r
        state[i, S_UF], state[i, S_UR] = uf, ur
        state[i, S_AIRF], state[i, S_AIRR] = air_f, air_r
        state[i, S_HYDF], state[i, S_HYDR] = hyd_f, hyd_r
        if capacity:
            state[i, S_RELF], state[i, S_RELR] = rel_f, rel_r
            acc[i, A_CAPF] += cap_f
            acc[i, A_CAPR] += cap_r
        delay_pos[i] = pos
        wk_state[i, WK_BOX] = wk_box
        wk_state[i, WK_COUNT] = wk_every - wk_left
        acc[i, A_N] += n_acc
        acc[i, A_SF1] += sf1
        acc[i, A_SF2] += sf2
        acc[i, A_SR1] += sr1
        acc[i, A_SR2] += sr2
        acc[i, A_SAZ1] += saz1
        acc[i, A_SAZ2] += saz2
        acc[i, A_SAP1] += sap1
        acc[i, A_SAP2] += sap2
        acc[i, A_LIFTF] += lift_f
        acc[i, A_LIFTR] += lift_r
        acc[i, A_BUMPF] += bump_f
        acc[i, A_BUMPR] += bump_r
        acc[i, A_MAXCF], acc[i, A_MAXRF], acc[i, A_MAXCR], acc[i, A_MAXRR] = maxcf, maxrf, maxcr, maxrr
        block[i, B_N] = n_acc
        block[i, B_DLCF] = blk_f
        block[i, B_DLCR] = blk_r
        block[i, B_AZ2] = blk_c
        brake, bank, speed, _, _ = _interp_series(series, i, step * dt, series_dt)
        state[i, S_BRAKE], state[i, S_BANK], state[i, S_SPEED] = brake, bank, speed


# ----------------------------------------------------------------------------- observations
# How the kernel computes each observation entry from the state, in the layout's order
# (ridegym.physics.observation names, units and bounds the entries, and checks its names against
# these): a row ``(name, how, x, y, z, value)``. ``how`` is one of
#   OBS_STATE     s[x]
#   OBS_SCALED    s[x] * value
#   OBS_CAPPED    min(s[x], value)
#   OBS_FRONT / OBS_REAR          s[x] - (s[y] + a s[z]) / s[x] - (s[y] - b s[z]): a wheel relative
#                                 to the body's point above the axle
#   OBS_FRONT_CLIP / OBS_REAR_CLIP  (s[y] + a s[z]) / (s[y] - b s[z]), clipped to +-value
# so a new entry is one row here (and its name, unit and bound in the layout); the writer follows.
OBS_STATE, OBS_SCALED, OBS_CAPPED, OBS_FRONT, OBS_REAR, OBS_FRONT_CLIP, OBS_REAR_CLIP = range(7)
SENSOR_OBS_SOURCES = (
    ("brake_pressure_bar", OBS_STATE, S_BRAKE, 0, 0, 0.0),
    ("bank_angle_deg", OBS_SCALED, S_BANK, 0, 0, 180.0 / np.pi),
    ("speed_mps", OBS_STATE, S_SPEED, 0, 0, 0.0),
    ("front_travel_m", OBS_FRONT, S_ZFU, S_Z, S_PITCH, 0.0),
    ("rear_travel_m", OBS_REAR, S_ZRU, S_Z, S_PITCH, 0.0),
    ("front_travel_rate_mps", OBS_FRONT, S_VFU, S_VZ, S_VPITCH, 0.0),
    ("rear_travel_rate_mps", OBS_REAR, S_VRU, S_VZ, S_VPITCH, 0.0),
    ("pitch_rate_radps", OBS_STATE, S_VPITCH, 0, 0, 0.0),
    ("front_body_accel_mps2", OBS_FRONT_CLIP, 0, S_AZ, S_APITCH, ACCEL_RANGE_MPS2),
    ("rear_body_accel_mps2", OBS_REAR_CLIP, 0, S_AZ, S_APITCH, ACCEL_RANGE_MPS2),
    ("front_wheel_velocity_mps", OBS_STATE, S_VFU, 0, 0, 0.0),
    ("rear_wheel_velocity_mps", OBS_STATE, S_VRU, 0, 0, 0.0),
    ("front_compression_damping_nspm", OBS_STATE, S_CFC, 0, 0, 0.0),
    ("front_rebound_damping_nspm", OBS_STATE, S_CFR, 0, 0, 0.0),
    ("rear_compression_damping_nspm", OBS_STATE, S_CRC, 0, 0, 0.0),
    ("rear_rebound_damping_nspm", OBS_STATE, S_CRR, 0, 0, 0.0),
)
FULL_OBS_SOURCES = SENSOR_OBS_SOURCES + (
    ("heave_m", OBS_STATE, S_Z, 0, 0, 0.0),
    ("pitch_rad", OBS_STATE, S_PITCH, 0, 0, 0.0),
    ("front_wheel_m", OBS_STATE, S_ZFU, 0, 0, 0.0),
    ("rear_wheel_m", OBS_STATE, S_ZRU, 0, 0, 0.0),
    ("heave_rate_mps", OBS_STATE, S_VZ, 0, 0, 0.0),
    ("front_tyre_force_n", OBS_CAPPED, S_FTF, 0, 0, TYRE_FORCE_RANGE_N),
    ("rear_tyre_force_n", OBS_CAPPED, S_FTR, 0, 0, TYRE_FORCE_RANGE_N),
    ("road_front_m", OBS_STATE, S_UF, 0, 0, 0.0),
    ("road_rear_m", OBS_STATE, S_UR, 0, 0, 0.0),
    ("time_s", OBS_STATE, S_T, 0, 0, 0.0),
)
N_SENSOR_OBS = len(SENSOR_OBS_SOURCES)  # entries of the "sensors" observation; "full" appends the model state
N_FULL_OBS = len(FULL_OBS_SOURCES)
# each row as the writer's line (``s``: the slot's state row, ``a``, ``b``: CoG to the front / rear axle)
_OBS_EXPRESSIONS = {
    OBS_STATE: "s[{x}]", OBS_SCALED: "s[{x}] * {value!r}", OBS_CAPPED: "min(s[{x}], {value!r})",
    OBS_FRONT: "s[{x}] - (s[{y}] + a * s[{z}])", OBS_REAR: "s[{x}] - (s[{y}] - b * s[{z}])",
    OBS_FRONT_CLIP: "min(max(s[{y}] + a * s[{z}], -{value!r}), {value!r})",
    OBS_REAR_CLIP: "min(max(s[{y}] - b * s[{z}], -{value!r}), {value!r})",
}


def _observation_entry_source() -> str:
    """An inline function of entry ``e`` of the observation, one branch per row: called with a
    constant ``e`` (the law's signals), it compiles to that row's expression alone."""
    lines = ["def observation_entry(s, a, b, e):"]
    for e, (_, how, x, y, z, value) in enumerate(FULL_OBS_SOURCES):
        lines.append(f"    if e == {e}:")
        lines.append("        return " + _OBS_EXPRESSIONS[how].format(x=x, y=y, z=z, value=value))
    lines.append("    return np.nan")
    return "\n".join(lines) + "\n"


def _observation_writer_source() -> str:
    """The writer's code, one line per row of :data:`FULL_OBS_SOURCES` with its indices and values
    written in (a float's repr is the same float): straight code, as fast as a writer by hand."""
    lines = ["def write_observations(state, params, obs, i0, i1):",
             "    a, b = params[P_A], params[P_B]",
             f"    full = obs.shape[1] > {N_SENSOR_OBS}",
             "    for i in range(i0, i1):",
             "        s = state[i]",
             "        o = obs[i]"]
    for e, (_, how, x, y, z, value) in enumerate(FULL_OBS_SOURCES):
        if e == N_SENSOR_OBS:
            lines.append("        if full:")
        indent = " " * (8 if e < N_SENSOR_OBS else 12)
        lines.append(f"{indent}o[{e}] = " + _OBS_EXPRESSIONS[how].format(x=x, y=y, z=z, value=value))
    return "\n".join(lines) + "\n"


# compiled with this file as its source, so numba's cache of it (and of the kernels that call it)
# follows this file, where the rows are
exec(compile(_observation_writer_source() + _observation_entry_source(), __file__, "exec"), globals())  # noqa: S102
write_observations = nb.njit(cache=True)(globals()["write_observations"])  # defined by the exec above
observation_entry = nb.njit(cache=True, inline="always")(globals()["observation_entry"])
_OBS_INDEX = {row[0]: e for e, row in enumerate(FULL_OBS_SOURCES)}
# the signals the laws read (ridegym.physics.laws), as the observation gives them
E_RATE_F, E_WHEEL_F, E_ACCEL_F = (_OBS_INDEX[n] for n in ("front_travel_rate_mps", "front_wheel_velocity_mps",
                                                           "front_body_accel_mps2"))
E_RATE_R, E_WHEEL_R, E_ACCEL_R = (_OBS_INDEX[n] for n in ("rear_travel_rate_mps", "rear_wheel_velocity_mps",
                                                           "rear_body_accel_mps2"))
write_observations.__doc__ = (
    """Fill rows ``i0:i1`` of ``obs`` (N, 16 or 26) float32 from the kernel state, each entry as its row
    of :data:`FULL_OBS_SOURCES` says (layout: :mod:`ridegym.physics.observation`).""")


# how control_step reads its commands: actions in [-1, 1] mapped linearly or in ratio (the env),
# damping [N s/m] as they are (a controller, ridegym.envs.evaluation.drive), or the settings of a
# semi-active law run inside the step (ridegym.physics.laws: its gains, or residual factors on its output)
MAP_LINEAR, MAP_LOG, MAP_DAMPING, MAP_LAW_GAINS, MAP_LAW_RESIDUAL = 0, 1, 2, 3, 4
MAP_MODES = {"linear": MAP_LINEAR, "log": MAP_LOG, "damping": MAP_DAMPING, "law_gains": MAP_LAW_GAINS,
             "law_residual": MAP_LAW_RESIDUAL}


@nb.njit(cache=True, inline="always")
def law_corner_damping(code, form, gain, off, alpha, lo, hi, r, v_w, a_b):
    """A semi-active law (:mod:`ridegym.physics.laws`): one corner's coefficient [N s/m], saturated to
    ``[lo, hi]``, from its travel rate ``r``
    (compression +), wheel velocity ``v_w`` [m/s] and body acceleration at the axle ``a_b``
    [m/s^2]; the arithmetic of :meth:`ridegym.controllers.semi_active.SemiActiveController.corner_damping`
    step for step, so the two agree bit for bit."""
    v_b = v_w - r
    sky = v_b * (v_b - v_w) > 0.0
    ground = v_w * (v_w - v_b) > 0.0
    if code == LAW_SKYHOOK:
        on = sky
        ideal = -v_b
    elif code == LAW_GROUNDHOOK:
        on = ground
        ideal = v_w
    elif code == LAW_HYBRID:
        on = (sky and alpha > 0.0) or (ground and alpha < 1.0)
        ideal = alpha * (-v_b if sky else 0.0) + (1.0 - alpha) * (v_w if ground else 0.0)
        if form == 0:  # the two-state hybrid mixes the two on/off laws
            c = alpha * (gain if sky else off) + (1.0 - alpha) * (gain if ground else off)
            return min(max(c, lo), hi)
    else:  # LAW_ADD, two-state only
        on = a_b * (v_b - v_w) > 0.0
        ideal = 0.0
    if form == 0:
        c = gain if on else off
    elif not on:
        c = off
    elif r == 0.0:
        c = hi
    else:
        c = max(off, gain * ideal / r)
    return min(max(c, lo), hi)


@nb.njit(cache=True)
def law_corner_damping_rows(code, form, gain, off, alpha, lo, hi, r, v_w, a_b, out):
    """:func:`law_corner_damping` of one corner for every row: ``out[k]`` from ``r[k]``, ``v_w[k]``,
    ``a_b[k]`` (a Python controller's batch of observations, by the very law the kernel runs)."""
    for k in range(r.shape[0]):
        out[k] = law_corner_damping(code, form, gain, off, alpha, lo, hi, r[k], v_w[k], a_b[k])


@nb.njit(cache=True)
def _law_command(state, params, command, law, actions, lo, hi, map_mode, log_residual, i):
    """Slot ``i``'s command [N s/m] from its law (``law[i]``, :mod:`ridegym.physics.laws`) at the present
    state, read as the observation reads it (float32), under the step's ``actions``."""
    a_len, b_len = params[P_A], params[P_B]
    s = state[i]
    row = law[i]
    code, form, alpha = int(row[L_CODE]), int(row[L_FORM]), row[L_ALPHA]
    law_lo, law_hi = row[L_LO], row[L_HI]
    for corner in range(2):
        if corner == 0:  # the observation's entries (its rows), rounded as the observation rounds them
            r = np.float64(np.float32(observation_entry(s, a_len, b_len, E_RATE_F)))
            v_w = np.float64(np.float32(observation_entry(s, a_len, b_len, E_WHEEL_F)))
            a_b = np.float64(np.float32(observation_entry(s, a_len, b_len, E_ACCEL_F)))
        else:
            r = np.float64(np.float32(observation_entry(s, a_len, b_len, E_RATE_R)))
            v_w = np.float64(np.float32(observation_entry(s, a_len, b_len, E_WHEEL_R)))
            a_b = np.float64(np.float32(observation_entry(s, a_len, b_len, E_ACCEL_R)))
        gain, off = row[L_GAIN_F + corner], row[L_OFF_F + corner]
        if map_mode == MAP_LAW_GAINS:  # the actions scale this step's gain and off value of each corner
            gain = min(max(gain * math.exp(min(max(actions[i, 2 * corner], -1.0), 1.0) * log_residual), lo), hi)
            off = min(max(off * math.exp(min(max(actions[i, 2 * corner + 1], -1.0), 1.0) * log_residual), lo), hi)
        c = law_corner_damping(code, form, gain, off, alpha, law_lo, law_hi, r, v_w, a_b)
        for k in range(2 * corner, 2 * corner + 2):
            if map_mode == MAP_LAW_RESIDUAL:
                factor = math.exp(min(max(actions[i, k], -1.0), 1.0) * log_residual)
                command[i, k] = min(max(c * factor, lo), hi)
            else:
                command[i, k] = min(max(c, lo), hi)


@nb.njit(cache=True)
def control_step(kernel, n_sub, i0, i1, actions, active, episode):
    """Slots ``i0:i1``: actions -> damping, one kernel block for the active slots, rewards, end
    flags and observations. ``kernel`` is :attr:`ridegym.physics.engine.RideEngine.kernel_args`,
    ``episode`` the episode arrays of :class:`ridegym.envs.episodes.EpisodeBatch`. Returns False
    (nothing changed) on a NaN action.

    In the law modes (``MAP_LAW_GAINS``, ``MAP_LAW_RESIDUAL``) the law ``law[i]`` sets the command
    every ``law_every`` substeps inside the step, from the state at that instant: the step's
    reward is still the mean over the whole step."""
    state, command, params, block, status = kernel[0], kernel[1], kernel[2], kernel[13], kernel[14]
    lo, hi, map_mode, weights, steps, max_steps, reward, q, terminated, truncated, obs = episode[:11]
    law, law_every, log_residual = episode[11], episode[12], episode[13]
    log_map = map_mode == MAP_LOG
    with_law = map_mode == MAP_LAW_GAINS or map_mode == MAP_LAW_RESIDUAL
    for i in range(i0, i1):
        for c in range(4):
            if np.isnan(actions[i, c]):
                return False
    if not with_law:
        for i in range(i0, i1):
            for c in range(4):
                if map_mode == MAP_DAMPING:  # damping [N s/m] already: clipped to the range, as the env clips
                    command[i, c] = min(max(actions[i, c], lo), hi)
                else:
                    command[i, c] = action_to_damping_scalar(actions[i, c], lo, hi, log_map)
    was_running = np.empty(i1 - i0, dtype=np.bool_)
    for i in range(i0, i1):
        was_running[i - i0] = active[i] and status[i] == 0
        if not active[i] and status[i] == 0:
            status[i] = -1  # paused for this step
    if not with_law:
        advance(*kernel, n_sub, i0, i1)
    else:
        sums = np.zeros((i1 - i0, BLOCK_SIZE))
        done = 0
        while done < n_sub:
            chunk = min(law_every, n_sub - done)
            for i in range(i0, i1):
                if status[i] == 0:
                    _law_command(state, params, command, law, actions, lo, hi, map_mode, log_residual, i)
            advance(*kernel, chunk, i0, i1)
            for i in range(i0, i1):
                for k in range(BLOCK_SIZE):
                    sums[i - i0, k] += block[i, k]
            done += chunk
        for i in range(i0, i1):
            for k in range(BLOCK_SIZE):
                block[i, k] = sums[i - i0, k]
    for i in range(i0, i1):
        if status[i] == -1:
            status[i] = 0
        m = max(block[i, B_N], 1.0)
        q[i, 0] = block[i, B_DLCF] / m
        q[i, 1] = block[i, B_DLCR] / m
        q[i, 2] = block[i, B_AZ2] / m
        if active[i]:
            steps[i] += 1
        # a failure in this step forfeits the rest of the episode at weights[3] per control step,
        # so ending an episode early never pays (the per-step rewards are all <= 0)
        q[i, 3] = float(max_steps[i] - steps[i]) if (was_running[i - i0] and status[i] > 0) else 0.0
        reward[i] = -(weights[0] * q[i, 0] + weights[1] * q[i, 1] + weights[2] * q[i, 2] + weights[3] * q[i, 3])
        terminated[i] = status[i] > 0
        truncated[i] = (not terminated[i]) and steps[i] >= max_steps[i]
    write_observations(state, params, obs, i0, i1)
    return True


@nb.njit(cache=True, parallel=True)
def control_step_threaded(n_parts, kernel, n_sub, actions, active, episode):
    """:func:`control_step` with the slots split into ``n_parts`` contiguous parts run on numba's
    threads. Every slot is independent of the others, so the result is the same bit for bit as
    one :func:`control_step` call. Returns False (nothing changed) on a NaN action."""
    if np.isnan(actions).any():  # before any part moves, so a rejected step changes nothing
        return False
    n = actions.shape[0]
    per = (n + n_parts - 1) // n_parts
    for part in nb.prange(n_parts):
        i0 = part * per
        i1 = min(n, i0 + per)
        if i0 < i1:
            control_step(kernel, n_sub, i0, i1, actions, active, episode)
    return True


@nb.njit(cache=True)
def static_residual(q, params, brake_bar, cos_bank, road_front_m, road_rear_m):
    """Net forces [N, N m, N, N] on ``[z, theta, z_fu, z_ru]`` at rest, by the kernel's own force
    laws (seated or thesis springs, stops, tyres that cannot pull, brake load transfer and
    pro-dive): zero at static equilibrium."""
    z, th, zfu, zru = q[0], q[1], q[2], q[3]
    a, b, h, g = params[P_A], params[P_B], params[P_H], params[P_G]
    if params[P_BANKMODEL] > 0.5:  # the road's projection is the tyres' (static_tyre_loads)
        k_scale, g_eff = 1.0, g / cos_bank
    else:
        k_scale, g_eff = cos_bank, g
    floor = 0.0 if params[P_SEATED] > 0.5 else -math.inf
    travel_f = zfu - (z + a * th)
    travel_r = zru - (z - b * th)
    fs_f = (_spring_force(params[P_KF], params[P_SAGF], travel_f, k_scale, floor)
            + _stop_force(travel_f, 0.0, params[P_LFC], params[P_LFR], params[P_KBS], params[P_CBS]))
    fs_r = (_spring_force(params[P_KR], params[P_SAGR], travel_r, k_scale, floor)
            + _stop_force(travel_r, 0.0, params[P_LRC], params[P_LRR], params[P_KBS], params[P_CBS]))
    ft_f, ft_r = static_tyre_loads(q, params, cos_bank, road_front_m, road_rear_m)
    brake_force = brake_bar * params[P_BRAKE]
    susp_f = fs_f - brake_force * params[P_PRODIVE]
    out = np.empty(4)
    out[0] = susp_f + fs_r - params[P_MS] * g_eff
    out[1] = a * susp_f - b * fs_r - brake_force * h
    out[2] = ft_f - susp_f - params[P_MFU] * g_eff
    out[3] = ft_r - fs_r - params[P_MRU] * g_eff
    return out


@nb.njit(cache=True)
def write_start_readings(state, params, road, road_start, series, timing, i):
    """Slot ``i``'s readings at its (solved) start state, as the kernel's first substep computes
    them: the road heights under both wheels (``S_UF``, ``S_UR``) and the tyre contact forces
    (``S_FTF``, ``S_FTR``) at the state's positions and velocities, under the inputs of the
    state's time (bank scaling as the kernel's). So the observation of a reset reads the start
    state the episode starts from, through the same writer as a step's."""
    s = state[i]
    a, b = params[P_A], params[P_B]
    _, _, speed, cb, _ = _interp_series(series, i, s[S_T], timing[T_SERIES_DT])
    if params[P_BANKMODEL] > 0.5:
        k_scale, r_scale = 1.0, cb
    else:
        k_scale, r_scale = cb, 1.0
    inv_dx = 1.0 / timing[T_ROAD_DX]
    uf, sf = _road_at(road, i, road_start[i], inv_dx, s[S_X])
    ur, sr = _road_at(road, i, road_start[i], inv_dx, s[S_X] - (a + b))
    uf *= r_scale
    ur *= r_scale
    s[S_UF], s[S_UR] = uf, ur
    s[S_FTF] = _tyre_force(params[P_DTF], uf, sf * speed * r_scale, s[S_ZFU], s[S_VFU], params[P_KTF], params[P_CTF],
                           k_scale)
    s[S_FTR] = _tyre_force(params[P_DTR], ur, sr * speed * r_scale, s[S_ZRU], s[S_VRU], params[P_KTR], params[P_CTR],
                           k_scale)


@nb.njit(cache=True)
def static_tyre_loads(q, params, cos_bank, road_front_m, road_rear_m):
    """Front and rear contact forces [N] at rest at ``q = [z, theta, z_fu, z_ru]`` (the tyre force law
    without its damper), by the bank model's scaling."""
    if params[P_BANKMODEL] > 0.5:
        k_scale, r_scale = 1.0, cos_bank
    else:
        k_scale, r_scale = cos_bank, 1.0
    ft_f = _tyre_force(params[P_DTF], road_front_m * r_scale, 0.0, q[2], 0.0, params[P_KTF], 0.0, k_scale)
    ft_r = _tyre_force(params[P_DTR], road_rear_m * r_scale, 0.0, q[3], 0.0, params[P_KTR], 0.0, k_scale)
    return ft_f, ft_r


def _linear_static_offsets(params: VehicleParams, bank_rad: float, road_front_m: float, road_rear_m: float,
                           brake_bar: float) -> np.ndarray:
    """The static balance solved as if every spring and tyre were linear and no stop engaged."""
    a, b = params.cog_to_front_axle_m, params.cog_to_rear_axle_m
    g = params.gravity_m_per_s2
    cb = math.cos(bank_rad)
    if params.bank_model == "thesis":
        k_scale, g_eff, r_scale = cb, g, 1.0
    else:
        k_scale, g_eff, r_scale = 1.0, g / cb, cb
    kf, kr = params.front_spring_n_per_m * k_scale, params.rear_spring_n_per_m * k_scale
    ktf, ktr = params.front_tyre_stiffness_n_per_m * k_scale, params.rear_tyre_stiffness_n_per_m * k_scale
    # unknown q = [z, th, zfu, zru]; spring force fs = K (sag + zu - zs); tyre ft = Kt (d0 + u - zu)
    # rows: body heave, body pitch, front wheel, rear wheel; A q = rhs
    A = np.array([
        [kf + kr, kf * a - kr * b, -kf, -kr],
        [kf * a - kr * b, kf * a * a + kr * b * b, -kf * a, kr * b],
        [-kf, -kf * a, kf + ktf, 0.0],
        [-kr, kr * b, 0.0, kr + ktr],
    ])
    fsf0, fsr0 = kf * params.front_sag_m, kr * params.rear_sag_m
    ftf0 = ktf * (params.front_tyre_static_deflection_m + road_front_m * r_scale)
    ftr0 = ktr * (params.rear_tyre_static_deflection_m + road_rear_m * r_scale)
    rhs = np.array([
        fsf0 + fsr0 - params.sprung_mass_kg * g_eff,
        a * fsf0 - b * fsr0,
        ftf0 - fsf0 - params.front_unsprung_mass_kg * g_eff,
        ftr0 - fsr0 - params.rear_unsprung_mass_kg * g_eff,
    ])
    if brake_bar != 0.0:  # load transfer F_bf h (Eq 4-48, 4-49) and the fork's pro-dive force
        brake_force = brake_bar * params.brake_force_per_bar_n
        pro_dive = brake_force * params.pro_dive_factor
        rhs += np.array([-pro_dive, -(a * pro_dive + brake_force * params.cog_height_m), pro_dive, 0.0])
    return np.linalg.solve(A, rhs)


def static_offsets(params: VehicleParams, bank_rad: float = 0.0, road_front_m: float = 0.0,
                   road_rear_m: float = 0.0, brake_bar: float = 0.0) -> np.ndarray:
    """Equilibrium positions ``[z, theta, z_fu, z_ru]`` for a held bank angle, brake pressure and
    road offset; exactly zero for a level road at zero bank and no brake.

    The linear balance is solved first; where a spring would pull, a stop engage or a tyre lift
    at that point, Newton's method on :func:`static_residual` (the kernel's own force laws)
    finishes the job.

    :raises ValueError: when no equilibrium is found (e.g. a load the bike cannot carry).
    """
    if bank_rad == 0.0 and road_front_m == 0.0 and road_rear_m == 0.0 and brake_bar == 0.0:
        return np.zeros(4)
    packed = pack_params(params)
    args = (packed, float(brake_bar), math.cos(bank_rad), float(road_front_m), float(road_rear_m))
    tol = 1e-9 * params.total_mass_kg * params.gravity_m_per_s2  # [N]
    q = _linear_static_offsets(params, bank_rad, road_front_m, road_rear_m, brake_bar)
    r = static_residual(q, *args)
    step = 1e-7  # finite-difference step [m] / [rad]
    for _ in range(100):
        if np.max(np.abs(r)) < tol:
            return q
        jac = np.empty((4, 4))
        for j in range(4):
            dq = np.zeros(4)
            dq[j] = step
            jac[:, j] = (static_residual(q + dq, *args) - static_residual(q - dq, *args)) / (2 * step)
        try:
            delta = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            break
        norm, scale = np.linalg.norm(r), 1.0  # backtrack: the force laws are piecewise linear
        for _ in range(40):
            trial = q + scale * delta
            r_trial = static_residual(trial, *args)
            if np.linalg.norm(r_trial) < norm:
                break
            scale *= 0.5
        q, r = trial, r_trial
    if np.max(np.abs(r)) < 1e3 * tol:
        return q
    raise ValueError(
        f"no static equilibrium at brake {brake_bar} bar, bank {math.degrees(bank_rad):.1f} deg "
        f"(residual {np.max(np.abs(r)):.3g} N)"
    )
