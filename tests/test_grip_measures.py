"""One setting names the grip measure (``grip_measure``: ``"thesis"`` by default, or
``"capacity"``); the metrics, the env's reward, the score, the benchmark and the optimiser take it,
and every output names the measure it used."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pandas as pd
import pytest
from test_failure_penalty import run  # one fixed-damping episode through gymnasium.make

import ridegym
from ridegym import simulate
from ridegym.envs.episodes import EnvSettings
from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M
from ridegym.physics.metrics import (
    CAPACITY_NAMES,
    episode_score,
    grip_key,
    mark_failure,
    measure_of,
    metrics_from_sums,
    score_key,
)
from ridegym.physics.scenarios import make_scenario
from ridegym.physics.settings import RideSettings

SHORT = make_scenario("random_road", road_seed=5, duration_s=0.5, name="short_road")


@pytest.mark.parametrize("value", ["bogus", "", None, 1, "Thesis"])
def test_a_bad_measure_names_the_field(value):
    with pytest.raises(ValueError, match="grip_measure"):
        RideSettings(grip_measure=value)
    with pytest.raises(ValueError, match="grip_measure"):
        EnvSettings(grip_measure=value)


def test_every_entry_point_validates_the_measure():
    from ridegym.agents.benchmark_runs import BenchmarkConfig
    from ridegym.agents.optimise import optimise_passive

    with pytest.raises(ValueError, match="grip_measure"):
        simulate(SHORT, damping=BASE_DAMPING_N_S_PER_M, grip_measure="rms")
    with pytest.raises(ValueError, match="grip_measure"):
        gymnasium.make(ridegym.ENV_ID, grip_measure="rms")
    with pytest.raises(ValueError, match="grip_measure"):
        BenchmarkConfig(grip_measure="rms")
    with pytest.raises(ValueError, match="grip_measure"):
        optimise_passive(SHORT, grip_measure="rms")
    with pytest.raises(ValueError, match="grip_measure"):
        metrics_from_sums(np.zeros(ridegym.physics.dynamics.ACC_SIZE), ridegym.VehicleParams(), 1e-4, "rms")


def test_keys_of_each_measure():
    assert RideSettings().grip_measure == "thesis"
    assert [grip_key(o) for o in ("average", "front", "rear")] == ["average_grip_index", "front_grip_index",
                                                                   "rear_grip_index"]
    assert grip_key("front", "capacity") == "front_grip_capacity"
    assert score_key("capacity") == "average_grip_capacity"
    assert measure_of({}) == "thesis" and measure_of({"grip_measure": math.nan}) == "thesis"


def test_the_score_and_a_failure_follow_the_measure():
    m = simulate(SHORT, damping=BASE_DAMPING_N_S_PER_M, grip_measure="capacity", record_trace=False).metrics
    assert m["grip_measure"] == "capacity"
    assert m["score"] == m["average_grip_capacity"] != m["average_grip_index"]
    assert 0.0 < m["average_grip_capacity_worst_1pct"] < m["average_grip_capacity"] < 1.0
    raw = {k: v for k, v in m.items() if k not in ("failed", "score")}
    failed = mark_failure(raw | {"failure": "velocity runaway"})
    # the one failure rule: every capacity figure scores 0, what it was before the failure kept beside it
    assert failed["score"] == 0.0 and all(failed[k] == 0.0 for k in CAPACITY_NAMES)
    assert all(failed[k + "_before_failure"] == m[k] for k in CAPACITY_NAMES)
    assert episode_score(raw) == m["average_grip_capacity"]


def _episode(scenario, **settings) -> tuple[float, int, dict]:
    ret, steps, terminated, info = run(BASE_DAMPING_N_S_PER_M, scenario=scenario, **settings)
    assert not terminated
    return ret, steps, info["episode_metrics"]


@pytest.mark.parametrize("objective, weights", [("average", (0.5, 0.5)), ("front", (1.0, 0.0))])
def test_capacity_reward_sums_to_its_episode_figure(objective, weights):
    """Steps of equal length: the return is ``-n_steps`` times the capacity lost (the weighted
    mean of ``1 - capacity``), to rounding, as the thesis's return is ``-n_steps`` times the mean
    squared dynamic load ratio behind its grip index."""
    ret, steps, m = _episode(SHORT, objective=objective, grip_measure="capacity")
    lost = weights[0] * (1.0 - m["front_grip_capacity"]) + weights[1] * (1.0 - m["rear_grip_capacity"])
    assert steps == 50 and ret == pytest.approx(-steps * lost, rel=1e-9)
    ret_thesis, _, m_thesis = _episode(SHORT, objective=objective)
    squared = (weights[0] * m_thesis["front_rms_dynamic_load_ratio"] ** 2
               + weights[1] * m_thesis["rear_rms_dynamic_load_ratio"] ** 2)
    # about the quasi-static load rather than the mean: equal but for the mean's offset
    assert ret_thesis == pytest.approx(-steps * squared, rel=0.05)
    assert ret != ret_thesis


def test_benchmark_rows_name_their_measure():
    from ridegym.agents.benchmark_runs import BenchmarkConfig, controller_specs, run_job, scored, summary_caption

    suite = [("random_road", SHORT)]
    spec = dict(name="passive_base", delay_ms=0, delay_model="command", control_hz=100)
    thesis = pd.DataFrame(run_job(spec, suite))
    capacity = pd.DataFrame(run_job(spec | {"grip_measure": "capacity"}, suite))
    assert "grip_measure" not in thesis and not set(CAPACITY_NAMES) & set(thesis)  # the default's columns as before
    assert (capacity.grip_measure == "capacity").all() and set(CAPACITY_NAMES) <= set(capacity)
    assert scored(thesis).score.iloc[0] == thesis.average_grip_index.iloc[0]
    assert scored(capacity).score.iloc[0] == capacity.average_grip_capacity.iloc[0]
    both = scored(pd.concat([thesis, capacity], ignore_index=True))  # each row by its own measure
    assert both.score.tolist() == [thesis.average_grip_index.iloc[0], capacity.average_grip_capacity.iloc[0]]
    specs = controller_specs(BenchmarkConfig(grip_measure="capacity", controllers=("passive_base",)))
    assert specs and all(s["grip_measure"] == "capacity" for s in specs)
    assert all("grip_measure" not in s for s in controller_specs(BenchmarkConfig(controllers=("passive_base",))))
    assert summary_caption().startswith("Average grip index")
    assert "grip capacity" in summary_caption("capacity")


def test_optimiser_maximises_the_measure_it_is_given():
    from ridegym.agents.optimise import optimise_passive

    step = make_scenario("step", duration_s=0.3, name="short_step")
    r = optimise_passive(step, "average", physics_hz=2_000, grip_measure="capacity", n_screen=2, max_iterations=2)
    assert r.grip_measure == "capacity" and r.to_dict()["grip_measure"] == "capacity"
    assert r.index == r.metrics["average_grip_capacity"] and r.score == r.index
    assert r.index >= r.base_index
    thesis = optimise_passive(step, "average", physics_hz=2_000, n_screen=2, max_iterations=2)
    assert thesis.to_dict()["grip_measure"] == "thesis" and thesis.index == thesis.metrics["average_grip_index"]


def test_the_default_measure_reproduces_the_committed_probe():
    """The default settings reproduce the committed behaviour probe's rows of the passive base
    (docs/behaviour_probe.json), every column, to the probe's tolerance."""
    from ridegym.agents.behaviour_probe import RELATIVE_TOLERANCE, load_probe, probe_suite
    from ridegym.agents.benchmark_runs import run_job, scored

    stored = load_probe()
    if stored is None:
        pytest.skip("no stored probe in this tree")
    rows = [dict(zip(stored["columns"], r)) for r in stored["rows"]]
    mine = [r for r in rows if r["controller"] == "passive_base" and r["delay"] == "0 ms"]
    assert len(mine) == len(probe_suite())
    spec = dict(name="passive_base", delay_ms=0, delay_model="thesis", control_hz=100)
    now = scored(pd.DataFrame(run_job(spec, probe_suite())).drop(columns="job_time_s"))
    assert list(now.columns) == stored["columns"]
    for want in mine:
        got = now[now.scenario == want["scenario"]].iloc[0].to_dict()
        for column, value in want.items():
            if isinstance(value, float):
                assert got[column] == pytest.approx(value, rel=RELATIVE_TOLERANCE, abs=1e-12), column
            elif value is not None:
                assert got[column] == value, column
