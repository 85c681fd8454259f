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
