"""Semi-active laws: sign conventions, forms, and quarter-car cases with known answers.

Quarter-car cases use ``pitch_inertia_model="point_masses"``: Iyy = m a b makes the front and
rear corners two independent quarter cars (docs/MODEL.md section 2), so the front corner's body
acceleration and tyre load answer for the front law alone.
"""

import json

import numpy as np
import pandas as pd
import pytest

from ridegym import Scenario, VehicleParams, make_scenario, simulate
from ridegym.controllers.passive import PassiveController
from ridegym.controllers.semi_active import (
    SEMI_ACTIVE_GAINS_PATH,
    SEMI_ACTIVE_LAWS,
    AccelerationDrivenDamper,
    Groundhook,
    HybridSkyhookGroundhook,
    Skyhook,
    corner_signals,
)
from ridegym.physics.observation import (
    N_SENSORS,
    OBS_ACCEL_F,
    OBS_ACCEL_R,
    OBS_RATE_F,
    OBS_RATE_R,
    OBS_WHEEL_VEL_F,
    OBS_WHEEL_VEL_R,
)

C_MIN = 200.0
QUARTER_CAR = VehicleParams(pitch_inertia_model="point_masses")


def obs_with(rate_f=0.0, wheel_f=0.0, accel_f=0.0, rate_r=0.0, wheel_r=0.0, accel_r=0.0):
    o = np.zeros(N_SENSORS, dtype=np.float32)
    o[OBS_RATE_F], o[OBS_WHEEL_VEL_F], o[OBS_ACCEL_F] = rate_f, wheel_f, accel_f
    o[OBS_RATE_R], o[OBS_WHEEL_VEL_R], o[OBS_ACCEL_R] = rate_r, wheel_r, accel_r
    return o


def random_obs(n=2000, seed=0):
    rng = np.random.default_rng(seed)
    o = rng.normal(0.0, 1.0, (n, N_SENSORS))
    return o


# ------------------------------------------------------------------ sign conventions
def test_body_velocity_is_wheel_velocity_minus_travel_rate():
    r, v_w, v_b, a_b = corner_signals(obs_with(rate_f=0.3, wheel_f=1.0, accel_f=-2.0), 0)
    assert (r, v_w, a_b) == pytest.approx((0.3, 1.0, -2.0)) and v_b == pytest.approx(0.7)


@pytest.mark.parametrize(("rate", "wheel", "on"), [
    (-1.0, 0.0, True),   # body rising (v_b = 1), extending: rebound force pulls the body down
    (1.0, 0.0, True),    # body falling (v_b = -1), compressing: compression force pushes it up
    (1.0, 2.0, False),   # body rising (v_b = 1) but compressing: the force would push it up
    (-1.0, -2.0, False),  # body falling (v_b = -1) but extending: the force would pull it down
])
def test_skyhook_on_condition(rate, wheel, on):
    c = Skyhook(5000.0, C_MIN, "on_off")
    expected = 5000.0 if on else C_MIN
    np.testing.assert_array_equal(c.act(obs_with(rate_f=rate, wheel_f=wheel)), [expected, expected, C_MIN, C_MIN])


def test_on_conditions_give_the_ideal_force_direction():
    """Whenever a law is on, the damper force ``c r`` has the sign its ideal force asks for."""
    o = random_obs()
    r, v_w = o[:, OBS_RATE_F], o[:, OBS_WHEEL_VEL_F]
    v_b, a_b = v_w - r, o[:, OBS_ACCEL_F]
    sky = Skyhook(1.0, 1.0).is_on(r, v_w, v_b, a_b)
    ground = Groundhook(1.0, 1.0).is_on(r, v_w, v_b, a_b)
    add = AccelerationDrivenDamper(1.0, 1.0).is_on(r, v_w, v_b, a_b)
    for on in (sky, ground, add):
        assert 0.2 < on.mean() < 0.8
    # skyhook: force on the body (+c r) opposes the body velocity
    assert np.all(np.sign(r[sky]) == -np.sign(v_b[sky]))
    # groundhook: force on the wheel (-c r) opposes the wheel velocity
    assert np.all(np.sign(-r[ground]) == -np.sign(v_w[ground]))
    # ADD: force on the body (+c r) opposes the body acceleration
    assert np.all(np.sign(r[add]) == -np.sign(a_b[add]))
    # and when off, the force would have had the wrong sign
    assert np.all(np.sign(r[~sky]) != -np.sign(v_b[~sky]))


def test_continuous_skyhook_and_groundhook_values():
    # v_w = 0.5, r = -0.5: v_b = 1, skyhook on, c = c_sky v_b / (v_b - v_w) = 2 c_sky
    o = obs_with(rate_f=-0.5, wheel_f=0.5)
    assert Skyhook(3000.0, C_MIN, "continuous").act(o)[0] == pytest.approx(6000.0)
    assert Skyhook(3000.0, 7000.0, "continuous").act(o)[0] == pytest.approx(7000.0)  # floored at c_off
    assert Skyhook(20_000.0, C_MIN, "continuous").act(o)[0] == 30_000.0  # saturated at c_max
    # v_w = 1.5, r = 0.5: v_b = 1, groundhook on, c = c_gnd v_w / (v_w - v_b) = 3 c_gnd
    o = obs_with(rate_f=0.5, wheel_f=1.5)
    assert Groundhook(1000.0, C_MIN, "continuous").act(o)[0] == pytest.approx(3000.0)
    assert Skyhook(1000.0, 450.0, "continuous").act(o)[0] == 450.0  # skyhook off there


def test_compression_and_rebound_set_alike_per_corner():
    c = Skyhook((4000.0, 2500.0), (900.0, 600.0), "on_off")
    d = c.act_batch(random_obs(300, 1))
    np.testing.assert_array_equal(d[:, 0], d[:, 1])
    np.testing.assert_array_equal(d[:, 2], d[:, 3])
    assert set(np.unique(d[:, 0])) == {900.0, 4000.0} and set(np.unique(d[:, 2])) == {600.0, 2500.0}


@pytest.mark.parametrize("form", ["on_off", "continuous"])
def test_hybrid_reduces_to_skyhook_and_groundhook(form):
    o = random_obs(500, 2)
    args = ((3000.0, 2000.0), (400.0, 300.0), form)
    np.testing.assert_allclose(HybridSkyhookGroundhook(*args, alpha=1.0).act_batch(o), Skyhook(*args).act_batch(o))
    np.testing.assert_allclose(HybridSkyhookGroundhook(*args, alpha=0.0).act_batch(o), Groundhook(*args).act_batch(o))


def test_hybrid_on_off_mixes_the_two_states():
    c = HybridSkyhookGroundhook(3000.0, 1000.0, "on_off", alpha=0.25)
    # v_w = 0, r = -1: v_b = 1 -> skyhook on, groundhook off (v_w (v_w - v_b) = 0)
    assert c.act(obs_with(rate_f=-1.0, wheel_f=0.0))[0] == pytest.approx(0.25 * 3000.0 + 0.75 * 1000.0)


def test_add_is_two_state_only():
    with pytest.raises(ValueError, match="form"):
        AccelerationDrivenDamper(3000.0, C_MIN, "continuous")


@pytest.mark.parametrize("bad", [dict(gain_n_s_per_m=-1.0), dict(gain_n_s_per_m=np.nan), dict(off_n_s_per_m=0.0)])
def test_invalid_gains(bad):
    kwargs = dict(gain_n_s_per_m=1000.0, off_n_s_per_m=C_MIN) | bad
    with pytest.raises(ValueError, match="_n_s_per_m"):
        Skyhook(**kwargs)
    with pytest.raises(ValueError, match="alpha"):
        HybridSkyhookGroundhook(1000.0, C_MIN, alpha=1.5)


def test_defaults_come_from_the_gains_file():
    data = json.loads(SEMI_ACTIVE_GAINS_PATH.read_text())
    assert "random_road" in data["how"] and "control_hz=1000" in data["how"]
    assert data["provenance"]["control_hz"] == 1000
    for key, (cls, form) in SEMI_ACTIVE_LAWS.items():
        c = cls(form=form)
        entry = data["controllers"][key]
        assert c.gain_n_s_per_m == pytest.approx(tuple(entry["gain_n_s_per_m"]))
        assert c.off_n_s_per_m == pytest.approx(tuple(entry["off_n_s_per_m"]))


@pytest.mark.parametrize("key", sorted(SEMI_ACTIVE_LAWS))
def test_act_runs_the_compiled_law_equal_to_the_python_formula_bit_for_bit(key):
    """``act`` of a law here calls the kernel's compiled law; it gives what the Python formula
    (:meth:`corner_damping`, which subclasses run) gives, to the bit, on random signals, at r = 0
    (the continuous forms' ceiling) and with zero signals; ``act_batch`` runs the same compiled law."""
    cls, form = SEMI_ACTIVE_LAWS[key]
    law = cls(form=form)
    assert law._codes is not None and WrongSignSkyhook(1000.0, C_MIN)._codes is None
    observations = np.vstack([random_obs(500, seed=3).astype(np.float32), np.zeros((1, N_SENSORS), np.float32),
                              obs_with(rate_f=0.0, wheel_f=0.7, accel_f=-3.0, rate_r=0.0, wheel_r=-0.4, accel_r=2.0)])
    for o in observations:
        expected = []
        for corner in (0, 1):
            r, v_w, v_b, a_b = corner_signals(o, corner)
            expected.append(min(max(law.corner_damping(r, v_w, v_b, a_b, corner), law._lo), law._hi))
        assert law.act(o).tobytes() == np.array([expected[0], expected[0], expected[1], expected[1]]).tobytes()
    assert law.act_batch(observations).tobytes() == np.stack([law.act(o) for o in observations]).tobytes()


def test_the_kernel_row_and_the_controller_share_one_default_rule():
    """``law_row_of`` (the env's inner law) and the controller resolve defaults alike: all tuned,
    a gain alone (off: the range's floor), and a hybrid without alpha (the tuned alpha)."""
    from ridegym.controllers.semi_active import make_law
    from ridegym.physics.laws import law_row_of

    lo, hi = 200.0, 30_000.0
    for key, (cls, form) in SEMI_ACTIVE_LAWS.items():
        assert law_row_of(key, None, lo, hi).tobytes() == cls(form=form).kernel_law().tobytes()
        given = {"gain_n_s_per_m": [1500.0, 900.0]}
        assert law_row_of(key, given, lo, hi).tobytes() == make_law(key, given).kernel_law().tobytes()


# ------------------------------------------------------------------ quarter-car cases
def _front_body_accel_rms(result):
    t = result.trace
    a = t["heave_accel_mps2"].to_numpy() + QUARTER_CAR.cog_to_front_axle_m * np.radians(t["pitch_accel_degps2"].to_numpy())
    return float(np.sqrt(np.mean((a - a.mean()) ** 2)))


def _run(scenario, controller):
    r = simulate(scenario, controller=controller, params=QUARTER_CAR, control_hz=1000)
    assert r.metrics["failure"] == ""
    return r


RANDOM_ROAD = make_scenario("random_road", duration_s=3.0)


class WrongSignSkyhook(Skyhook):
    """Skyhook with its on-condition inverted: on exactly when the right one is off."""

    def is_on(self, r, v_w, v_b, a_b):
        return ~super().is_on(r, v_w, v_b, a_b) if isinstance(r, np.ndarray) else not super().is_on(r, v_w, v_b, a_b)


def test_skyhook_reduces_body_acceleration_vs_passive_at_c_min():
    passive = _front_body_accel_rms(_run(RANDOM_ROAD, PassiveController([C_MIN] * 4)))
    sky = _front_body_accel_rms(_run(RANDOM_ROAD, Skyhook(3000.0, C_MIN, "on_off")))
    sky_c = _front_body_accel_rms(_run(RANDOM_ROAD, Skyhook(3000.0, C_MIN, "continuous")))
    assert sky < 0.6 * passive and sky_c < 0.6 * passive


def test_wrong_sign_skyhook_is_worse():
    right = _front_body_accel_rms(_run(RANDOM_ROAD, Skyhook(3000.0, C_MIN, "on_off")))
    wrong = _front_body_accel_rms(_run(RANDOM_ROAD, WrongSignSkyhook(3000.0, C_MIN, "on_off")))
    passive = _front_body_accel_rms(_run(RANDOM_ROAD, PassiveController([C_MIN] * 4)))
    assert wrong > 2.0 * right and wrong > passive


def test_add_reduces_body_acceleration_vs_passive():
    add = _front_body_accel_rms(_run(RANDOM_ROAD, AccelerationDrivenDamper(3000.0, C_MIN)))
    for passive in ([C_MIN] * 4, [3000.0] * 4, [2500.0, 3000.0, 2500.0, 3000.0]):
        assert add < 0.92 * _front_body_accel_rms(_run(RANDOM_ROAD, PassiveController(passive)))


@pytest.fixture(scope="module")
def wheel_hop_road(tmp_path_factory):
    """A 2 mm sine at the front wheel-hop frequency (~26 Hz at 20 m/s), faded in over 2 m."""
    p = QUARTER_CAR
    f_hz = np.sqrt((p.front_spring_n_per_m + p.front_tyre_stiffness_n_per_m) / p.front_unsprung_mass_kg) / (2 * np.pi)
    x = np.arange(-5.0, 45.0, 0.01)
    h = 0.002 * np.sin(2 * np.pi * f_hz / 20.0 * x) * np.clip(x / 2.0, 0.0, 1.0)
    path = tmp_path_factory.mktemp("roads") / "wheel_hop.csv"
    pd.DataFrame({"distance_m": x, "height_m": h}).to_csv(path, index=False)
    return Scenario(name="wheel_hop_sine", duration_s=2.0, speed_mps=20.0, road_csv=str(path))


@pytest.mark.parametrize("form", ["on_off", "continuous"])
def test_groundhook_reduces_front_tyre_load_vs_skyhook_at_wheel_hop(wheel_hop_road, form):
    sky = _run(wheel_hop_road, Skyhook(3000.0, C_MIN, form)).metrics
    ground = _run(wheel_hop_road, Groundhook(3000.0, C_MIN, form)).metrics
    assert ground["front_rms_dynamic_load_ratio"] < 0.8 * sky["front_rms_dynamic_load_ratio"]
    assert ground["front_grip_index"] > sky["front_grip_index"]
