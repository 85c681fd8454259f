"""Faults the type checker found: each test fails on the code before its fix."""

import numpy as np
import pytest

from ridegym.optimise import maximise_batched


def test_maximise_batched_refuses_an_objective_with_no_finite_value():
    # every value -inf: no point beats the starting -inf, and the optimiser returned None as its
    # best point (typed as an array) for the caller to trip over; now a ValueError says why
    def hopeless(x: np.ndarray) -> np.ndarray:
        return np.full(x.shape[0], -np.inf)

    with pytest.raises(ValueError, match="no value above -inf"):
        maximise_batched(hopeless, np.array([-1.0]), np.array([1.0]), n_screen=2, local_starts=0)
