"""The observation layout is written once; the docstring table, bounds and the kernel's writer agree."""

from __future__ import annotations

import re

import numpy as np

import ridegym
from ridegym.physics import observation as ob
from ridegym.physics.engine import RideEngine


def test_docstring_table_matches_the_layout():
    rows = re.findall(r"^(\d+)\s+(\w+)", ob.__doc__, flags=re.MULTILINE)
    assert [int(i) for i, _ in rows] == list(range(12))
    assert [name for _, name in rows] == list(ob.SENSOR_NAMES[:12])


def test_bounds_cover_every_name_and_hold_the_written_observation():
    for kind in ("sensors", "full"):
        low, high = ob.observation_bounds(kind, 30_000.0)
        assert low.shape == high.shape == (len(ob.observation_names(kind)),)
        assert np.all(low < high)
        engine = RideEngine(1, observation=kind)
        engine.load(0, ridegym.make_scenario("road_step").build(engine.params.wheelbase_m))
        for _ in range(200):
            engine.advance()
            obs = engine.observe()[0]
            assert np.all(obs >= low) and np.all(obs <= high)


def test_writer_puts_each_named_quantity_at_its_index():
    engine = RideEngine(1, observation="full")
    engine.load(0, ridegym.make_scenario("braking").build(engine.params.wheelbase_m))
    for _ in range(120):
        engine.advance()
    obs = dict(zip(ob.FULL_NAMES, engine.observe()[0].astype(float)))
    s = engine.state[0]
    from ridegym.physics import dynamics as dyn

    assert np.isclose(obs["brake_pressure_bar"], s[dyn.S_BRAKE], rtol=1e-6)
    assert np.isclose(obs["speed_mps"], s[dyn.S_SPEED], rtol=1e-6)
    assert np.isclose(obs["heave_m"], s[dyn.S_Z], rtol=1e-5, atol=1e-9)
    assert np.isclose(obs["front_tyre_force_n"], s[dyn.S_FTF], rtol=1e-6)
    assert np.isclose(obs["time_s"], s[dyn.S_T], rtol=1e-6)
    layout = ob.observation_layout("full")
    assert [f["name"] for f in layout] == list(ob.FULL_NAMES) and layout[0]["unit"] == "bar"


def test_reset_observation_reads_the_solved_start_state():
    """A braked and banked start: the reset's tyre loads are those of the start the kernel solved
    (the first trace row), not the unbraked static loads (1073.5 / 819.8 N)."""
    from ridegym.envs.env import Motorcycle5DOFEnv
    from ridegym.physics.scenarios import Scenario

    held = ((0.0, 8.0), (1.0, 8.0))
    scenario = Scenario(name="held_8bar", duration_s=0.05, brake_points=held, bank_points=((0.0, 20.0), (1.0, 20.0)))
    env = Motorcycle5DOFEnv(observation="full", scenario=scenario)
    obs = dict(zip(ob.FULL_NAMES, env.reset(seed=0)[0].astype(float)))
    first = ridegym.simulate(scenario, damping=[2500.0, 3000.0, 2500.0, 3000.0]).trace.iloc[0]
    for name in ("front_tyre_force_n", "rear_tyre_force_n"):
        assert np.isclose(obs[name], first[name], rtol=1e-6), (name, obs[name], first[name])
    p = env.settings.params
    assert obs["front_tyre_force_n"] > p.front_static_tyre_load_n + 300.0  # 8 bar: 318 N of load transfer
    assert np.isclose(obs["front_tyre_force_n"] + obs["rear_tyre_force_n"],
                      p.front_static_tyre_load_n + p.rear_static_tyre_load_n, rtol=1e-6)


def test_the_writer_is_written_from_the_kernels_rows(monkeypatch):
    """A row added to the kernel's sources is a line of the writer, at its index, with no edit of
    the writer; the layout's names are the rows' names in order."""
    from ridegym.physics import dynamics as dyn
    from ridegym.physics.observation import FULL_NAMES

    assert tuple(r[0] for r in dyn.FULL_OBS_SOURCES) == FULL_NAMES
    extra = ("front_contact_distance_m", dyn.OBS_STATE, dyn.S_X, 0, 0, 0.0)
    monkeypatch.setattr(dyn, "FULL_OBS_SOURCES", dyn.FULL_OBS_SOURCES + (extra,))
    source = dyn._observation_writer_source()
    assert source.splitlines()[-1] == f"            o[{len(FULL_NAMES)}] = s[{dyn.S_X}]"
    assert "        o[8] = min(max(s[14] + a * s[15], -490.5), 490.5)" in source.splitlines()


def test_the_laws_signals_are_the_observations_entries():
    """The kernel's laws read their signals through the same rows as the writer (one definition
    of each entry): entry by entry, ``observation_entry`` rounded to float32 is what the writer wrote."""
    from ridegym.physics import dynamics as dyn

    state = np.random.default_rng(5).normal(0.0, 300.0, (3, dyn.STATE_SIZE))
    params = dyn.pack_params(ridegym.VehicleParams())
    obs = np.zeros((3, len(dyn.FULL_OBS_SOURCES)), dtype=np.float32)
    dyn.write_observations(state, params, obs, 0, 3)
    a, b = params[dyn.P_A], params[dyn.P_B]
    for i in range(3):
        entries = [np.float32(dyn.observation_entry(state[i], a, b, e)) for e in range(obs.shape[1])]
        assert np.array(entries, dtype=np.float32).tobytes() == obs[i].tobytes()
    assert dyn.E_RATE_F == ob.OBS_RATE_F and dyn.E_ACCEL_R == ob.OBS_ACCEL_R
