"""The scripted benchmark's quick variant: every controller family runs, outputs are complete,
results are deterministic."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from ridegym.agents.benchmark import write_outputs
from ridegym.agents.benchmark_runs import POLICY_DIR, BenchmarkConfig, benchmark_suite, controller_specs, run_benchmark

FAMILIES = {"step", "random_roads", "braking", "banking", "bank_brake", "held_out"}


def test_suite_covers_the_thesis_studies_and_held_out_scenarios():
    full = benchmark_suite(quick=False, held_out_count=32)
    families = pd.Series([f for f, _ in full]).value_counts().to_dict()
    assert families == {"step": 17, "random_roads": 6, "braking": 15, "banking": 6, "bank_brake": 90, "held_out": 32}
    held = [s for f, s in full if f == "held_out"]
    assert all(s.road_seed >= 1_000_000 for s in held)  # never a training road
    quick = benchmark_suite(quick=True)
    assert {f for f, _ in quick} == FAMILIES and len(quick) == 12


def test_every_shipped_policy_is_benchmarked():
    specs = controller_specs(BenchmarkConfig())
    policies = {Path(s["policy"]).name for s in specs if "policy" in s}
    shipped = {p.name for p in POLICY_DIR.glob("*_delay*_seed*") if (p / "card.json").is_file()}
    assert shipped and policies == shipped


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    config = BenchmarkConfig(out_dir=str(out), quick=True, control_rates_hz=(100,), workers=1)
    df = run_benchmark(config, progress=False)
    table = write_outputs(df, config, wall_s=0.0)
    return config, df, table, out


@pytest.mark.heavy  # the whole quick suite over every controller: pytest -m heavy
def test_quick_benchmark_runs_every_controller(quick_run):
    config, df, table, out = quick_run
    names = set(df.controller)
    assert {"passive_base", "thesis_lookup_0ms", "thesis_lookup_3ms", "regenerated_lookup_3ms", "skyhook",
            "groundhook", "hybrid", "add", "ppo_0ms", "ppo_3ms_thesis", "ppo_3ms_command"} <= names
    assert set(df.family) == FAMILIES
    assert set(df.delay_ms) == {0, 3} and set(df.delay) == {"0 ms", "3 ms thesis", "3 ms command"}
    assert np.all(np.isfinite(df.average_grip_index))
    base = table[table.controller == "passive_base"]
    np.testing.assert_allclose(base["all"], 1.0)
    for name in ("benchmark.csv", "summary.md", "grip_vs_brake_delay0ms.png", "grip_vs_brake_delay3ms_thesis.png",
                 "grip_vs_brake_delay3ms_command.png", "grip_vs_rise_time.png", "bars_delay0ms.png",
                 "bars_delay3ms_thesis.png", "bars_delay3ms_command.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert "| passive_base | 0 ms | 100 |" in (out / "summary.md").read_text()


@pytest.mark.heavy  # the whole quick suite over every controller: pytest -m heavy
def test_benchmark_is_deterministic(quick_run):
    config, df, _, _ = quick_run
    again = run_benchmark(BenchmarkConfig(quick=True, control_rates_hz=(100,), workers=1,
                                          controllers=("passive_base", "skyhook", "ppo_3ms_command")), progress=False)
    cols = ["controller", "policy", "delay", "control_hz", "scenario"]
    merged = again.merge(df, on=cols, suffixes=("", "_first"))
    assert len(merged) == len(again)
    np.testing.assert_array_equal(merged.average_grip_index, merged.average_grip_index_first)
