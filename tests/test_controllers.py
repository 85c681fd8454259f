"""The controller interface, the passive presets, and batched evaluation of controllers."""

import json

import numpy as np
import pytest
from ridegym.agents.optimise import run_controllers

from ridegym import DampingRange, action_to_damping, make_scenario, simulate
from ridegym.controllers.base import DampingController, as_damping
from ridegym.controllers.lookup import ThesisLookupTable
from ridegym.controllers.passive import PASSIVE_GAINS_PATH, PassiveController, load_passive_optimum
from ridegym.controllers.semi_active import SEMI_ACTIVE_LAWS, make_law, passive_like_vector, settings_from_vector
from ridegym.envs.evaluation import Controller
from ridegym.physics.metrics import mark_failure
from ridegym.physics.observation import N_SENSORS

SHORT = make_scenario("trail_braking", duration_s=0.3, brake_peak_bar=8.0, bank_peak_deg=30.0, bank_duration_s=0.3,
                      brake_ramp_s=0.1, brake_hold_s=0.1, brake_release_s=0.1)


def _explicit_semi_active(key):
    return make_law(key, settings_from_vector(key, passive_like_vector(key, 2500.0, 1800.0) + 0.3))


def all_controllers():
    out = {
        "passive_base": PassiveController.thesis_base(),
        "passive_road2": PassiveController.thesis_road2_optimum(),
        "lookup_grid_0": ThesisLookupTable(0, "grid"),
        "lookup_grid_3": ThesisLookupTable(3, "grid"),
        "lookup_bpb_0": ThesisLookupTable(0, "bank_plus_brake"),
        "lookup_bpb_3": ThesisLookupTable(3, "bank_plus_brake"),
    }
    for key in SEMI_ACTIVE_LAWS:
        out[key] = _explicit_semi_active(key)
        out[key + "_default"] = make_law(key, {})  # tuned gains from agents/gains/semi_active.json
    return out


CONTROLLERS = all_controllers()


def _observations(n=64, seed=0):
    rng = np.random.default_rng(seed)
    obs = rng.normal(0.0, 1.0, (n, N_SENSORS)).astype(np.float32)
    obs[:, 0] = rng.uniform(-1.0, 16.0, n)  # brake [bar], a little outside the grid too
    obs[:, 1] = rng.uniform(-60.0, 60.0, n)  # bank [deg]
    obs[:5, 5] = 0.0  # travel rate exactly zero
    return obs


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_interface(name):
    c = CONTROLLERS[name]
    assert isinstance(c, DampingController)
    assert isinstance(c, Controller)  # the ridegym.simulate protocol
    c.reset()
    for o in _observations(8):
        d = c.act(o)
        assert d.shape == (4,) and np.all(np.isfinite(d)) and np.all(d >= 0)
        a = c.action(o)
        assert a.dtype == np.float32 and a.shape == (4,) and np.all(np.abs(a) <= 1.0)
        lo, hi = c.damping_range.min_n_s_per_m, c.damping_range.max_n_s_per_m
        np.testing.assert_allclose(action_to_damping(a, c.damping_range), np.clip(d, lo, hi), rtol=1e-4)
    assert c.describe()["name"]


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_act_batch_matches_act(name):
    c = CONTROLLERS[name]
    obs = _observations(200, seed=3)
    np.testing.assert_array_equal(c.act_batch(obs), np.array([c.act(o) for o in obs]))


def test_every_controller_runs_in_simulate():
    for name, c in CONTROLLERS.items():
        m = simulate(SHORT, controller=c, control_hz=1000, record_trace=False).metrics
        assert m["failure"] == "", name


def test_thesis_base_preset():
    np.testing.assert_array_equal(PassiveController.thesis_base().act(None), [2500.0, 3000.0, 2500.0, 3000.0])


def test_thesis_road2_presets():
    # Table 4-7 "Road 2 Optimised Damping" 6.4665 / 6.8240 / 4.9250 / 5.3329 N s/mm
    np.testing.assert_allclose(PassiveController.thesis_road2_optimum().act(None), [6466.5, 6824.0, 4925.0, 5332.9])
    # Table 4-18, 0 deg: 6.834 / 6.397 / 5.334 / 4.926 N s/mm
    np.testing.assert_allclose(PassiveController.thesis_road2_optimum("table_4_18").act(None),
                               [6834.0, 6397.0, 5334.0, 4926.0])
    with pytest.raises(ValueError, match="source"):
        PassiveController.thesis_road2_optimum("table_4_99")


def test_passive_command_is_a_copy():
    c = PassiveController([1000.0, 2000.0, 3000.0, 4000.0])
    c.act(None)[0] = 0.0
    assert c.act(None)[0] == 1000.0


def test_ridegym_optimum_preset():
    data = json.loads(PASSIVE_GAINS_PATH.read_text())
    assert data["provenance"]["git_commit"] and data["provenance"]["command"]
    c = PassiveController.ridegym_optimum("random_road")
    entry = load_passive_optimum("random_road")
    np.testing.assert_allclose(c.act(None), entry["damping_n_s_per_m"])
    assert np.all(c.act(None) >= 200.0) and np.all(c.act(None) <= 30_000.0)
    with pytest.raises(ValueError, match="no optimum"):
        load_passive_optimum("random_road", "rear", 7.0)


@pytest.mark.parametrize("bad", [[1.0, 2.0, 3.0], [1.0, np.nan, 2.0, 3.0], [1.0, -2.0, 3.0, 4.0]])
def test_as_damping_rejects(bad):
    with pytest.raises(ValueError, match="damping"):
        as_damping(bad)


def test_semi_active_saturates_to_the_range():
    rng = DampingRange(min_n_s_per_m=500.0, max_n_s_per_m=8000.0)
    c = make_law("skyhook_continuous", {"gain_n_s_per_m": 20_000.0, "off_n_s_per_m": 100.0}, rng)
    d = c.act_batch(_observations(500, seed=5))
    assert d.min() >= 500.0 and d.max() <= 8000.0
    assert np.any(d == 500.0) and np.any(d == 8000.0)


def test_run_controllers_matches_simulate():
    controllers = [PassiveController.thesis_base(), ThesisLookupTable(0), _explicit_semi_active("hybrid_continuous")]
    batch = run_controllers(SHORT, controllers, control_hz=500)
    for c, m in zip(controllers, batch, strict=True):
        single = simulate(SHORT, controller=c, control_hz=500, record_trace=False).metrics
        assert single == mark_failure(m)


def test_baseline_grip_table_is_relative_to_the_base_setting():
    from ridegym.agents.baselines import baseline_grip_table, format_baseline_table

    from ridegym.controllers import baseline_controllers

    assert {"passive_base", "thesis_lookup", "skyhook", "skyhook_continuous"} <= set(baseline_controllers(3))
    table = baseline_grip_table(scenarios=[SHORT], delays_ms=(0,), semi_active_rates_hz=(500,),
                                baselines=["passive_base", "passive_thesis_road2", "add"])
    base = table[table.baseline == "passive_base"]
    assert base.relative_to_base.tolist() == [1.0]
    road2 = table[table.baseline == "passive_thesis_road2"].iloc[0]
    assert road2.relative_to_base == pytest.approx(road2.average_grip_index / base.average_grip_index.iloc[0])
    text = format_baseline_table(table)
    assert "add @500 Hz" in text and "1.000" in text
    with pytest.raises(ValueError, match=r"unknown baseline\(s\) \['passive_thesis_base'\]"):
        baseline_grip_table(scenarios=[SHORT], baselines=["passive_thesis_base"])
