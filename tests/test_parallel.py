"""ridegym.agents.parallel: every backend gives the same results; finished results survive a failure.

The jobs are real ridegym work (a short simulation; lookup cells at 1 kHz on a 0.2 s scenario),
so the comparison covers the pickling of items and results and the numba kernels in the
workers. Ray runs on a local instance of 2 CPUs started by the test and shut down after it.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from ridegym.agents import lookup_generation
from ridegym.agents.parallel import numba_cache_status, parallel_map

DAMPINGS = [[1000.0 * (1.5 + 0.5 * k), 3000.0, 2500.0, 1000.0 * (2.0 + 0.25 * k)] for k in range(6)]


def simulate_job(damping: list[float]) -> dict:
    from ridegym import simulate

    return simulate("step", damping=damping, physics_hz=1000.0).metrics


def fail_on_third(k: int) -> int:
    if k == 3:
        raise ValueError("job 3 fails")
    return k * k


def test_serial_and_process_give_identical_results():
    serial = dict(parallel_map(simulate_job, DAMPINGS, backend="serial"))
    pooled = dict(parallel_map(simulate_job, DAMPINGS, backend="process", workers=2))
    assert sorted(pooled) == list(range(len(DAMPINGS)))
    assert pooled == serial
    assert len({m["average_grip_index"] for m in serial.values()}) == len(DAMPINGS)  # the jobs differ


@pytest.mark.slow
def test_process_and_ray_give_identical_results(tmp_path):
    ray = pytest.importorskip("ray")
    pooled = dict(parallel_map(simulate_job, DAMPINGS, backend="process", workers=2))
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # Ray workers cannot import tests/
    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR")
    try:
        on_ray = dict(parallel_map(simulate_job, DAMPINGS, backend="ray", workers=2))
        cells = _cells(tmp_path / "ray", backend="ray")
    finally:
        ray.shutdown()
    assert on_ray == pooled
    process_cells = _cells(tmp_path / "process", backend="process")
    pd.testing.assert_frame_equal(cells.drop(columns="time_s"), process_cells.drop(columns="time_s"))


def _cells(out: Path, backend: str, banks=(0.0, 50.0), brakes=(0.0, 14.0)) -> pd.DataFrame:
    paths = lookup_generation.make_tables([3.0], list(banks), list(brakes), "average", physics_hz=1000.0,
                                          duration_s=0.2, seed=0, workers=2, out_dir=out, progress=False,
                                          backend=backend)
    return pd.read_csv(paths[3.0], comment="#")


def test_a_failing_job_raises_after_the_finished_results():
    seen = []
    with pytest.raises(ValueError, match="job 3 fails"):
        for index, value in parallel_map(fail_on_third, range(4), backend="process", workers=2):
            seen.append((index, value))
    assert set(seen) <= {(0, 0), (1, 1), (2, 4)}
    with pytest.raises(ValueError, match="job 3 fails"):
        list(parallel_map(fail_on_third, range(6), backend="serial"))


@pytest.mark.parametrize("kwargs", [dict(backend="threads"), dict(workers=0), dict(backend="serial", address="auto")])
def test_bad_arguments_are_refused(kwargs):
    with pytest.raises(ValueError):
        list(parallel_map(fail_on_third, [1], **kwargs))


def test_cache_status_names_the_state():
    assert "numba" in numba_cache_status()


_PARTIAL: Path | None = None  # set before the pool forks
_OPTIMISE_CELL = lookup_generation.optimise_cell


def kill_on_last_cell(job: dict) -> dict:
    """A worker that dies (SIGKILL) on the last cell, once the driver has recorded another."""
    if (job["bank_angle_deg"], job["brake_pressure_bar"]) == (50.0, 14.0):
        for _ in range(600):
            if _PARTIAL.is_file() and len(pd.read_csv(_PARTIAL, comment="#")) >= 1:
                break
            time.sleep(0.1)
        os.kill(os.getpid(), signal.SIGKILL)
    return _OPTIMISE_CELL(job)


def test_a_killed_worker_loses_no_finished_cell(tmp_path, monkeypatch):
    global _PARTIAL
    _PARTIAL = tmp_path / "ridegym_delay_3ms.partial.csv"
    real = lookup_generation.optimise_cell
    monkeypatch.setattr(lookup_generation, "optimise_cell", kill_on_last_cell)
    with pytest.raises(BrokenProcessPool):
        _cells(tmp_path, backend="process")
    first = pd.read_csv(_PARTIAL, comment="#")
    assert 1 <= len(first) <= 3 and not (tmp_path / "ridegym_delay_3ms.csv").exists()

    ran = []
    monkeypatch.setattr(lookup_generation, "optimise_cell", lambda job: (ran.append(job), real(job))[1])
    paths = lookup_generation.make_tables([3.0], [0.0, 50.0], [0.0, 14.0], "average", physics_hz=1000.0,
                                          duration_s=0.2, seed=0, workers=1, out_dir=tmp_path, progress=False)
    assert len(ran) == 4 - len(first)  # only the cells the dead pool had not finished
    final = pd.read_csv(paths[3.0], comment="#")
    kept = final.merge(first, on=["bank_angle_deg", "brake_pressure_bar"], suffixes=("", "_first"))
    assert len(kept) == len(first)
    np.testing.assert_array_equal(kept["rear_rebound_nsmm"], kept["rear_rebound_nsmm_first"])


def test_lookup_command_writes_under_results_unless_told_to_write(tmp_path, monkeypatch, capsys):
    from ridegym.lookup_tables import TABLE_DIR

    before = (TABLE_DIR / "ridegym_delay_3ms.csv").read_bytes()
    monkeypatch.chdir(tmp_path)
    argv = ["--delay-ms", "3", "--bank-angles-deg", "0", "--brake-pressures-bar", "0", "--physics-hz", "1000",
            "--backend", "serial"]
    assert lookup_generation.main(argv) == 0
    assert (tmp_path / "results" / "lookup" / "ridegym_delay_3ms.csv").is_file()
    assert (TABLE_DIR / "ridegym_delay_3ms.csv").read_bytes() == before
    with pytest.raises(SystemExit):
        lookup_generation.main([*argv, "--write", "--out-dir", str(tmp_path)])
    assert "not allowed with" in capsys.readouterr().err


def test_a_worker_keeps_one_engine_per_physics_rate():
    """A forked worker inherits its parent's cached engines: a cell at another physics rate must
    not run on an engine made for the first (results would depend on which jobs ran before)."""
    lookup_generation._ENGINES.clear()
    fresh = _cells_serial(physics_hz=2000.0)
    lookup_generation._ENGINES.clear()
    _cells_serial(physics_hz=1000.0)  # leaves a 1 kHz engine for the same delay in this process
    after = _cells_serial(physics_hz=2000.0)
    pd.testing.assert_frame_equal(fresh.drop(columns="time_s"), after.drop(columns="time_s"))


def _cells_serial(physics_hz: float) -> pd.DataFrame:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        paths = lookup_generation.make_tables([3.0], [0.0], [14.0], "average", physics_hz=physics_hz, duration_s=0.2,
                                              seed=0, workers=1, out_dir=Path(tmp), progress=False, backend="serial")
        return pd.read_csv(paths[3.0], comment="#")
