"""Faults the type checker found: each test fails on the code before its fix."""

import numpy as np
import pytest
from ridegym.agents.optimise import maximise_batched
from ridegym.agents.ppo import TrainConfig, default_run_dir
from ridegym.agents.sweep import seed_configs

from ridegym.controllers.lookup import RegeneratedLookupTable


def test_maximise_batched_refuses_an_objective_with_no_finite_value():
    # every value -inf: no point beats the starting -inf, and the optimiser returned None as its
    # best point (typed as an array) for the caller to trip over; now a ValueError says why
    def hopeless(x: np.ndarray) -> np.ndarray:
        return np.full(x.shape[0], -np.inf)

    with pytest.raises(ValueError, match="no value above -inf"):
        maximise_batched(hopeless, np.array([-1.0]), np.array([1.0]), n_screen=2, local_starts=0)


@pytest.mark.parametrize("source", [True, 1.5, None])
def test_regenerated_lookup_refuses_a_source_that_is_neither_a_delay_nor_a_path(source):
    # these reached Path(source) and raised a TypeError; a bad input is a ValueError naming the field
    with pytest.raises(ValueError, match="source must be"):
        RegeneratedLookupTable(source)


def test_a_seed_sweep_without_an_out_dir_trains_each_seed_in_its_default_folder():
    # `ridegym train --seeds 0-1` without --out-dir crashed on Path(None)
    configs = seed_configs(TrainConfig(), [4, 7])
    assert [c.seed for c in configs] == [4, 7]
    assert [c.run_dir() for c in configs] == [default_run_dir(c) for c in configs]
    assert configs[0].run_dir().name.endswith("_seed4") and configs[1].run_dir().name.endswith("_seed7")


def test_a_numpy_duration_longer_than_the_inputs_log_is_refused(tmp_path):
    # the span check asked isinstance(duration_s, (int, float)): a numpy float32 passed it unchecked
    from ridegym import Scenario

    log = tmp_path / "log.csv"
    log.write_text("time_s,brake_pressure_bar,bank_angle_deg,speed_mps\n"
                   + "".join(f"{0.01 * k:.2f},0,0,20\n" for k in range(201)))
    for duration_s in (100.0, np.float32(100.0)):
        with pytest.raises(ValueError, match="must not exceed the span of inputs_csv"):
            Scenario(inputs_csv=str(log), duration_s=duration_s)
