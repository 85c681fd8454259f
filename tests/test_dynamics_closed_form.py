"""The kernel against closed-form results of the model it implements (docs/MODEL.md sections 2 and 13).

The reference linear model is built here by hand, independently of ridegym: a rigid body
(heave z at the CoG, pitch theta with Iyy, nose-up positive) on two wheels, the suspension
springs Kf, Kr between the body's axle points (z + a theta, z - b theta) and the wheels, the
tyres Kt between the wheels and the ground. Coordinates are displacements from static
equilibrium, so gravity and the spring preloads cancel.

The kernel integrates with semi-implicit (symplectic) Euler: v += a dt, then x += v dt. For a
linear system that map has exactly the eigenvectors of (K, M) and discrete frequencies
omega_d = (2 / dt) asin(omega dt / 2), and it conserves the "shadow" energy
E - (dt / 2) v' K q exactly; both are used below as sharp checks.
"""

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from ridegym.physics import dynamics as dyn
from ridegym.physics.engine import RideEngine
from ridegym.physics.params import VehicleParams
from ridegym.physics.roads import ROAD_DX_M, RoadProfile
from ridegym.physics.scenarios import Scenario

HZ = 10_000
DT = 1.0 / HZ
G = 9.81
BASE = np.array([2500.0, 3000.0, 2500.0, 3000.0])
POS = ["heave_m", "pitch_rad", "front_wheel_m", "rear_wheel_m"]
UNDAMPED_TYRES = dict(front_tyre_damping_n_s_per_m=0.0, rear_tyre_damping_n_s_per_m=0.0)


# ----------------------------------------------------------------------------- reference model
def _corner_matrix(p, kf, kr, ktf, ktr):
    """Matrix of the quadratic form 1/2 kf (zfu - z - a th)^2 + 1/2 kr (zru - z + b th)^2
    + 1/2 ktf zfu^2 + 1/2 ktr zru^2 in q = [z, theta, z_fu, z_ru]."""
    a, b = p.cog_to_front_axle_m, p.cog_to_rear_axle_m
    return np.array([
        [kf + kr, kf * a - kr * b, -kf, -kr],
        [kf * a - kr * b, kf * a * a + kr * b * b, -kf * a, kr * b],
        [-kf, -kf * a, kf + ktf, 0.0],
        [-kr, kr * b, 0.0, kr + ktr],
    ])


def _mass(p):
    return np.diag([p.sprung_mass_kg, p.pitch_inertia_kg_m2, p.front_unsprung_mass_kg, p.rear_unsprung_mass_kg])


def _stiffness(p):
    return _corner_matrix(p, p.front_spring_n_per_m, p.rear_spring_n_per_m,
                          p.front_tyre_stiffness_n_per_m, p.rear_tyre_stiffness_n_per_m)


def _damping(p, c_front, c_rear):
    return _corner_matrix(p, c_front, c_rear, p.front_tyre_damping_n_s_per_m, p.rear_tyre_damping_n_s_per_m)


# ----------------------------------------------------------------------------- simulation helpers
def _flat_inputs(p, duration_s, speed_mps=20.0):
    return Scenario(duration_s=duration_s, speed_mps=speed_mps).build(p.wheelbase_m)


def _run(p, inputs, damping, n_steps, hz=HZ, setup=None, delay_s=0.0, delay_model="thesis"):
    """Load ``inputs``, let ``setup(state_row)`` perturb the state, advance ``n_steps`` substeps."""
    damping = np.asarray(damping, dtype=np.float64)
    engine = RideEngine(1, p, physics_hz=hz, control_hz=100, damper_delay_s=delay_s, trace_steps=n_steps,
                        delay_model=delay_model)
    engine.load(0, inputs, damping)
    if setup is not None:
        setup(engine.state[0])
    engine.advance(damping[None, :], substeps=n_steps)
    return engine, engine.trace_frame(0)


def _zero_crossings(t, y):
    """Times where ``y`` changes sign, by linear interpolation."""
    s = np.signbit(y)
    i = np.flatnonzero(s[1:] != s[:-1])
    return t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])


# ----------------------------------------------------------------------------- (1) static equilibrium
def test_static_equilibrium_has_no_drift():
    p = VehicleParams()
    n = 2 * HZ
    engine, tr = _run(p, _flat_inputs(p, 2.0), BASE, n)
    assert engine.status[0] == 0 and len(tr) == n
    q = tr[POS].to_numpy()
    assert np.abs(q).max() < 1e-9
    assert np.abs(engine.state[0, dyn.S_Z:dyn.S_VRU + 1]).max() < 1e-9  # positions and velocities
    total = tr["front_tyre_force_n"].to_numpy() + tr["rear_tyre_force_n"].to_numpy()
    np.testing.assert_allclose(total, 193.0 * G, rtol=1e-9)  # 1893.33 N
    np.testing.assert_allclose(tr["front_tyre_force_n"], 160 * G * 0.8 / 1.4 + 18 * G, rtol=1e-9)  # 1073.49 N
    np.testing.assert_allclose(tr["rear_tyre_force_n"], 160 * G * 0.6 / 1.4 + 15 * G, rtol=1e-9)  # 819.84 N
    assert np.abs(tr["heave_accel_mps2"]).max() < 1e-9
    assert np.abs(tr["pitch_accel_degps2"]).max() < 1e-9
    assert np.abs(tr[["front_travel_m", "rear_travel_m"]].to_numpy()).max() < 1e-9


@pytest.mark.parametrize("bank_model", ["thesis", "load_factor"])
def test_static_equilibrium_at_a_held_bank_angle(bank_model):
    """A constant 40 deg bank: the state sits at static_offsets() and stays there."""
    p = VehicleParams(bank_model=bank_model)
    bank = math.radians(40.0)
    inputs = _flat_inputs(p, 1.0)
    series = inputs.series.copy()
    series[:, 1] = bank
    inputs = dataclasses.replace(inputs, series=series)
    q0 = dyn.static_offsets(p, bank)
    # by hand: the thesis's cos(bank) on the springs, or the load factor 1/cos(bank) on gravity,
    # both stretch every static deflection by 1/cos(bank); the body sinks by that much
    extra = 1.0 / math.cos(bank) - 1.0
    sink_f = extra * (p.front_sag_m + p.front_tyre_static_deflection_m)
    sink_r = extra * (p.rear_sag_m + p.rear_tyre_static_deflection_m)
    np.testing.assert_allclose(q0[2:], [-extra * p.front_tyre_static_deflection_m,
                                        -extra * p.rear_tyre_static_deflection_m], rtol=1e-9)
    np.testing.assert_allclose(q0[0] + p.cog_to_front_axle_m * q0[1], -sink_f, rtol=1e-9)
    np.testing.assert_allclose(q0[0] - p.cog_to_rear_axle_m * q0[1], -sink_r, rtol=1e-9)

    n = HZ
    engine, tr = _run(p, inputs, BASE, n)
    assert engine.status[0] == 0
    assert np.abs(tr[POS].to_numpy() - q0).max() < 1e-9
    total = tr["front_tyre_force_n"].to_numpy() + tr["rear_tyre_force_n"].to_numpy()
    weight = 193.0 * G if bank_model == "thesis" else 193.0 * G / math.cos(bank)
    np.testing.assert_allclose(total, weight, rtol=1e-9)


def test_brake_dive_is_the_quasi_static_load_transfer():
    """Held brake pressure on a smooth road: tyre loads move by F_bf h / L, the springs take it."""
    p = VehicleParams()
    scen = Scenario(duration_s=3.0, brake_peak_bar=12.0, brake_ramp_s=0.75, brake_hold_s=5.0)
    n = 3 * HZ
    engine, tr = _run(p, scen.build(p.wheelbase_m), BASE, n)
    assert engine.status[0] == 0
    force = 12.0 * 2 * 1e5 * 2 * math.pi * (2 * 0.027**2 / 4) * 0.35 * 0.13 / 0.2999  # 833.9 N
    transfer = force * 0.8 / 1.4  # 476.5 N
    hold = tr[tr["time_s"] >= 2.5]  # 1.75 s into the hold: settled
    np.testing.assert_allclose(hold["brake_pressure_bar"], 12.0, rtol=1e-12)
    np.testing.assert_allclose(hold["front_tyre_force_n"], 1073.4942857 + transfer, rtol=1e-4)
    np.testing.assert_allclose(hold["rear_tyre_force_n"], 819.8357143 - transfer, rtol=1e-4)
    np.testing.assert_allclose(hold["front_travel_m"], transfer / 79_314.0, rtol=1e-3)  # 6.0 mm of dive
    np.testing.assert_allclose(hold["rear_travel_m"], -transfer / 100_000.0, rtol=1e-3)  # 4.8 mm extension
    total = tr["front_tyre_force_n"].to_numpy() + tr["rear_tyre_force_n"].to_numpy()
    np.testing.assert_allclose(total[tr["time_s"] >= 2.5], 193.0 * G, rtol=1e-4)


# ----------------------------------------------------------------------------- (2) natural frequencies
def test_reference_eigenfrequencies():
    """The hand-built model's undamped frequencies (thesis Iyy = 193): pitch, heave, two wheel hops."""
    p = VehicleParams()
    w2 = scipy.linalg.eigh(_stiffness(p), _mass(p), eigvals_only=True)
    np.testing.assert_allclose(np.sqrt(w2) / (2 * math.pi), [2.961, 4.770, 26.012, 26.122], atol=1e-3)


@pytest.mark.parametrize("inertia", ["thesis", "point_masses"])
@pytest.mark.parametrize("mode", [0, 1, 2, 3], ids=["pitch", "heave", "hop1", "hop2"])
def test_free_response_frequency_matches_eigenvalue(inertia, mode):
    p = VehicleParams(pitch_inertia_model=inertia, **UNDAMPED_TYRES)
    M, K = _mass(p), _stiffness(p)
    w2, V = scipy.linalg.eigh(K, M)  # V is M-orthonormal
    f = math.sqrt(w2[mode]) / (2 * math.pi)
    shape = V[:, mode] / np.abs(V[:, mode]).max() * 1e-3  # largest coordinate 1 mm (or mrad)

    def displace(s):
        s[dyn.S_Z:dyn.S_ZRU + 1] = shape

    duration = 3.0 if f < 10 else 0.5
    n = int(duration * HZ)
    engine, tr = _run(p, _flat_inputs(p, duration), np.zeros(4), n, setup=displace)
    assert engine.status[0] == 0
    assert tr["front_tyre_force_n"].min() > 0 and tr["rear_tyre_force_n"].min() > 0  # stays linear
    eta = tr[POS].to_numpy() @ M @ V  # modal coordinates
    crossings = _zero_crossings(tr["time_s"].to_numpy(), eta[:, mode])
    assert len(crossings) >= 8
    f_measured = (len(crossings) - 1) / (2.0 * (crossings[-1] - crossings[0]))
    assert f_measured == pytest.approx(f, rel=0.01)
    # sharper: semi-implicit Euler's own frequency, asin(w dt / 2) 2 / dt
    f_discrete = 2.0 / DT * math.asin(math.sqrt(w2[mode]) * DT / 2.0) / (2 * math.pi)
    assert f_measured == pytest.approx(f_discrete, rel=1e-6)
    # the mode shape is an invariant: no other mode gets excited
    others = np.delete(eta, mode, axis=1)
    assert np.abs(others).max() < 1e-6 * np.abs(eta[:, mode]).max()


# ----------------------------------------------------------------------------- (3) frequency response
@pytest.mark.parametrize("freq_hz", [1.5, 3.0, 8.0, 15.0])
def test_sine_road_response_matches_transfer_function(freq_hz):
    p = VehicleParams()
    c = 2000.0  # equal compression and rebound: a linear damper
    speed, amp, duration = 20.0, 1e-3, 2.5
    L = p.wheelbase_m
    wavenumber = freq_hz / speed  # cycle/m
    x = -L - 2.0 + ROAD_DX_M * np.arange(int((speed * duration + 4.0 + L) / ROAD_DX_M) + 1)
    heights = np.where(x > 0.0, amp * np.sin(2 * math.pi * wavenumber * x), 0.0)
    road = RoadProfile(float(x[0]), ROAD_DX_M, heights, "sine")
    inputs = dataclasses.replace(_flat_inputs(p, duration, speed), road=road)
    n = int(duration * HZ)
    engine, tr = _run(p, inputs, np.full(4, c), n)
    m = engine.metrics(0)
    assert engine.status[0] == 0 and m["front_liftoff_time_s"] == 0 and m["rear_liftoff_time_s"] == 0
    assert m["front_bump_stop_time_s"] == 0 and m["rear_bump_stop_time_s"] == 0

    # analytic: u_f = A sin(w t), the rear sees it L / v later; (K - w^2 M + i w C) Q = F
    w = 2 * math.pi * freq_hz
    force = np.zeros(4, dtype=complex)
    force[2] = (p.front_tyre_stiffness_n_per_m + 1j * w * p.front_tyre_damping_n_s_per_m) * amp
    delay = np.exp(-1j * w * L / speed)
    force[3] = (p.rear_tyre_stiffness_n_per_m + 1j * w * p.rear_tyre_damping_n_s_per_m) * amp * delay
    Q = np.linalg.solve(_stiffness(p) - w * w * _mass(p) + 1j * w * _damping(p, c, c), force)

    t = tr["time_s"].to_numpy()
    steady = t >= 1.5
    basis = np.column_stack([np.sin(w * t[steady]), np.cos(w * t[steady]), np.ones(steady.sum())])
    for k, column in enumerate(POS):
        coef, *_ = np.linalg.lstsq(basis, tr[column].to_numpy()[steady], rcond=None)
        measured = complex(coef[0], coef[1])  # response = Im(Q e^{iwt}) = Re Q sin + Im Q cos
        assert abs(measured - Q[k]) < 0.02 * abs(Q[k]), (column, measured, Q[k])


# ----------------------------------------------------------------------------- (4) energy
def _energy_run(hz, duration=2.0, every_s=5e-4):
    p = VehicleParams(**UNDAMPED_TYRES)
    engine = RideEngine(1, p, physics_hz=hz, control_hz=100)
    engine.load(0, _flat_inputs(p, duration), np.zeros(4))
    engine.state[0, dyn.S_Z] = 2e-3
    engine.state[0, dyn.S_PITCH] = 2e-3
    every = int(round(every_s * hz))
    states = [engine.state[0, :8].copy()]
    for _ in range(int(round(duration * hz)) // every):
        engine.advance(np.zeros((1, 4)), substeps=every)
        states.append(engine.state[0, :8].copy())
    assert engine.status[0] == 0
    return p, np.array(states)


def _total_energy(p, s):
    """Kinetic + spring potential with preload + tyre potential + gravity [J]."""
    a, b, g = p.cog_to_front_axle_m, p.cog_to_rear_axle_m, p.gravity_m_per_s2
    z, th, zf, zr, vz, vth, vf, vr = s.T
    kinetic = 0.5 * (160.0 * vz**2 + p.pitch_inertia_kg_m2 * vth**2 + 18.0 * vf**2 + 15.0 * vr**2)
    sag_f = 160.0 * g * b / 1.4 / 79_314.0
    sag_r = 160.0 * g * a / 1.4 / 100_000.0
    springs = 0.5 * 79_314.0 * (sag_f + zf - z - a * th) ** 2 + 0.5 * 100_000.0 * (sag_r + zr - z + b * th) ** 2
    defl_f = (160.0 * g * b / 1.4 + 18.0 * g) / 400_000.0 - zf
    defl_r = (160.0 * g * a / 1.4 + 15.0 * g) / 300_000.0 - zr
    assert defl_f.min() > 0 and defl_r.min() > 0  # tyres never leave the road: the system is linear
    tyres = 0.5 * 400_000.0 * defl_f**2 + 0.5 * 300_000.0 * defl_r**2
    gravity = g * (160.0 * z + 18.0 * zf + 15.0 * zr)
    return kinetic + springs + tyres + gravity


def test_energy_is_conserved_without_damping():
    p, s = _energy_run(HZ)
    energy = _total_energy(p, s)
    e_static = _total_energy(p, np.zeros((1, 8)))[0]
    excess = energy[0] - e_static  # 0.414 J put in by the initial displacement
    assert excess == pytest.approx(0.4141, rel=1e-3)
    # preload and gravity cancel exactly: E - E_static is the quadratic form of the linear model
    q, v = s[:, :4], s[:, 4:]
    M, K = _mass(p), _stiffness(p)
    quadratic = 0.5 * np.einsum("ij,jk,ik->i", v, M, v) + 0.5 * np.einsum("ij,jk,ik->i", q, K, q)
    assert np.abs(energy - e_static - quadratic).max() < 1e-9 * excess
    # no secular drift over 2 s (mean of the last vs the first 0.25 s)
    k = int(0.25 / 5e-4)
    assert abs(energy[-k:].mean() - energy[:k].mean()) < 1e-3 * excess
    # semi-implicit Euler: bounded O(dt) oscillation of the energy (0.23 % here at 10 kHz)
    deviation = np.abs(energy - energy[0]).max() / excess
    assert deviation < 5e-3
    # ... and exactly conserved shadow energy E - dt/2 v'Kq
    shadow = quadratic - 0.5 * DT * np.einsum("ij,jk,ik->i", v, K, q)
    assert np.abs(shadow / shadow[0] - 1.0).max() < 1e-9


def test_energy_oscillation_is_first_order_in_dt():
    p10, s10 = _energy_run(HZ)
    p20, s20 = _energy_run(2 * HZ)
    dev = []
    for p, s in ((p10, s10), (p20, s20)):
        e = _total_energy(p, s)
        dev.append(np.abs(e - e[0]).max() / (e[0] - _total_energy(p, np.zeros((1, 8)))[0]))
    assert dev[0] / dev[1] == pytest.approx(2.0, rel=0.1)


# ----------------------------------------------------------------------------- (5) compression / rebound
COEFFS = {"front": (1800.0, 4200.0), "rear": (2200.0, 3600.0)}
DISTINCT = np.array([COEFFS["front"][0], COEFFS["front"][1], COEFFS["rear"][0], COEFFS["rear"][1]])


def _random_road_trace(duration=1.0, delay_s=0.0, params=None, damping=DISTINCT):
    p = params if params is not None else VehicleParams()
    scen = Scenario(duration_s=duration, road_class="B", road_seed=2)
    n = int(duration * HZ)
    engine, tr = _run(p, scen.build(p.wheelbase_m), damping, n, delay_s=delay_s)
    assert engine.status[0] == 0
    return tr


def test_travel_rate_is_the_derivative_of_travel():
    tr = _random_road_trace()
    for side in ("front", "rear"):
        travel = tr[f"{side}_travel_m"].to_numpy()
        rate = tr[f"{side}_travel_rate_mps"].to_numpy()
        # semi-implicit Euler: travel[k+1] = travel[k] + dt * rate[k+1]
        np.testing.assert_allclose(np.diff(travel) / DT, rate[1:], atol=1e-9)


@pytest.mark.parametrize("side", ["front", "rear"])
def test_compression_and_rebound_switch_on_travel_rate_sign(side):
    tr = _random_road_trace()
    comp, reb = COEFFS[side]
    rate = tr[f"{side}_travel_rate_mps"].to_numpy()
    force = tr[f"{side}_damper_force_n"].to_numpy()
    compressing, rebounding = rate > 1e-6, rate < -1e-6  # compression: wheel moving towards the body
    assert compressing.sum() > 2000 and rebounding.sum() > 2000
    np.testing.assert_allclose(force[compressing] / rate[compressing], comp, rtol=1e-12)
    np.testing.assert_allclose(force[rebounding] / rate[rebounding], reb, rtol=1e-12)
    np.testing.assert_allclose(tr[f"{side}_compression_damping_nspm"], comp, rtol=1e-12)
    np.testing.assert_allclose(tr[f"{side}_rebound_damping_nspm"], reb, rtol=1e-12)


def test_caster_projection_scales_only_the_fork_damping():
    p = VehicleParams(caster_projection=True)
    tr = _random_road_trace(params=p)
    cos2 = 0.8345653031794291
    for side, scale in (("front", cos2), ("rear", 1.0)):
        comp, reb = COEFFS[side]
        rate = tr[f"{side}_travel_rate_mps"].to_numpy()
        force = tr[f"{side}_damper_force_n"].to_numpy()
        np.testing.assert_allclose(force[rate > 1e-6] / rate[rate > 1e-6], comp * scale, rtol=1e-12)
        np.testing.assert_allclose(force[rate < -1e-6] / rate[rate < -1e-6], reb * scale, rtol=1e-12)


# ----------------------------------------------------------------------------- (6) bump stops
def _stop_law(travel, rate, p, lim_c, lim_r):
    """The stop force the model defines: soft spring + damper past a limit, never pulling apart
    in compression, never pushing apart in rebound."""
    k, c = p.bump_stop_stiffness_n_per_m, p.bump_stop_damping_n_s_per_m
    out = np.zeros_like(travel)
    comp = travel > lim_c
    out[comp] = np.maximum(0.0, k * (travel[comp] - lim_c) + c * rate[comp])
    reb = travel < -lim_r
    out[reb] = -np.maximum(0.0, k * (-lim_r - travel[reb]) - c * rate[reb])
    return out


def test_bump_stop_holds_a_hard_landing_without_bounce():
    """The body lands at 7 m/s on wheels resting on the road (about a 2.5 m drop)."""
    p = VehicleParams()

    def land(s):
        s[dyn.S_VZ] = -7.0

    engine, tr = _run(p, _flat_inputs(p, 0.5), BASE, int(0.5 * HZ), setup=land)
    limits = {"front": (0.100, 0.028), "rear": (0.097, 0.028)}
    for side, (lim_c, lim_r) in limits.items():
        travel = tr[f"{side}_travel_m"].to_numpy()
        rate = tr[f"{side}_travel_rate_mps"].to_numpy()
        stop = tr[f"{side}_bump_stop_force_n"].to_numpy()
        peak = int(travel.argmax())
        assert lim_c < travel[peak] < lim_c + 0.03, side  # hits the stop, held within 3 cm past it
        assert (travel > lim_c).sum() > 50
        assert stop[travel >= 0.0].min() >= 0.0  # never pulls in compression
        assert np.all(stop[(travel <= lim_c) & (travel >= -lim_r)] == 0.0)  # only past the limits
        np.testing.assert_allclose(stop, _stop_law(travel, rate, p, lim_c, lim_r), rtol=1e-12, atol=1e-9)
        assert travel[peak:].min() > -lim_r, side  # no bounce back past the rebound limit
    assert engine.metrics(0)["front_max_compression_m"] == pytest.approx(tr["front_travel_m"].max(), rel=1e-12)


def test_top_out_stop_law_in_rebound():
    """A 0.8 m free fall with light damping throws the wheels past the rebound limit."""
    p = VehicleParams()
    light = np.full(4, 200.0)

    def lift(s):
        s[[dyn.S_Z, dyn.S_ZFU, dyn.S_ZRU]] += 0.8

    _, tr = _run(p, _flat_inputs(p, 1.0), light, HZ, setup=lift)
    travel = tr["front_travel_m"].to_numpy()
    rate = tr["front_travel_rate_mps"].to_numpy()
    stop = tr["front_bump_stop_force_n"].to_numpy()
    assert (travel < -0.028).sum() > 10 and (travel > 0.100).sum() > 10  # both stops engaged
    assert stop[travel <= 0.0].max() <= 0.0  # top-out never pushes the wheel away
    np.testing.assert_allclose(stop, _stop_law(travel, rate, p, 0.100, 0.028), rtol=1e-12, atol=1e-9)


# ----------------------------------------------------------------------------- (7) lift-off
def test_tyre_force_is_zero_in_the_air_and_never_negative():
    """A 0.1 m drop-off (ramp of 0.2 m at 20 m/s): both wheels leave the road."""
    p = VehicleParams()
    scen = Scenario(duration_s=1.0, step_height_m=-0.1, step_rise_time_s=0.01, step_time_s=0.1)
    inputs = scen.build(p.wheelbase_m)
    n = HZ
    engine, tr = _run(p, inputs, BASE, n)
    t = tr["time_s"].to_numpy()
    x = 20.0 * t
    flat = (x < 2.0 - 0.02) | (x > 2.2 + 0.02)  # front contact away from the ramp
    flat_r = (x - 1.4 < 2.0 - 0.02) | (x - 1.4 > 2.2 + 0.02)
    for side, d0, kt, ct, on_flat in (
        ("front", 1073.4942857142857 / 400_000.0, 400_000.0, 300.0, flat),
        ("rear", 819.8357142857143 / 300_000.0, 300_000.0, 350.0, flat_r),
    ):
        force = tr[f"{side}_tyre_force_n"].to_numpy()
        wheel = tr[f"{side}_wheel_m"].to_numpy()
        road = tr[f"road_{side}_m"].to_numpy()
        deflection = d0 + road - wheel
        airborne = deflection <= 0.0
        assert airborne.sum() > 100, side  # more than 10 ms in the air
        assert np.all(force[airborne] == 0.0)
        assert force.min() >= 0.0
        # in contact on level road: max(0, Kt defl - Ct v_wheel), v from x[k] = x[k-1] + dt v[k]
        v = np.diff(wheel) / DT
        contact = (~airborne[1:]) & on_flat[1:]
        expected = np.maximum(0.0, kt * deflection[1:] - ct * v)
        np.testing.assert_allclose(force[1:][contact], expected[contact], rtol=1e-9, atol=1e-6)
    m = engine.metrics(0)
    assert m["front_liftoff_time_s"] > 0.01 and m["rear_liftoff_time_s"] > 0.01


# ----------------------------------------------------------------------------- (8) damper delay
@pytest.mark.parametrize("side", ["front", "rear"])
def test_damper_delay_is_a_transport_delay(side):
    """The thesis's delay model (4.9): the damper sees the travel rate of 3 ms ago."""
    delay_steps = 30  # 3 ms at 10 kHz
    tr = _random_road_trace(delay_s=0.003)
    comp, reb = COEFFS[side]
    rate = tr[f"{side}_travel_rate_mps"].to_numpy()
    force = tr[f"{side}_damper_force_n"].to_numpy()
    assert np.all(force[:delay_steps] == 0.0)  # no history yet
    past = rate[:-delay_steps]
    expected = np.where(past > 0.0, comp, reb) * past  # the switch lags too
    np.testing.assert_allclose(force[delay_steps:], expected, rtol=1e-12, atol=1e-12)
    # and it is not the undelayed law
    undelayed = np.where(rate > 0.0, comp, reb) * rate
    assert np.abs(force - undelayed).max() > 0.1 * np.abs(undelayed).max()


def test_damper_delay_must_be_whole_physics_steps():
    p = VehicleParams()
    with pytest.raises(ValueError, match="damper_delay_s"):
        RideEngine(1, p, physics_hz=HZ, damper_delay_s=0.00015)
    with pytest.raises(ValueError, match="damper_delay_s"):
        RideEngine(1, p, physics_hz=HZ, damper_delay_s=-0.001)
