"""Shared test set-up: one thread for numerical libraries, numba kernels compiled once."""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def warm_kernels():
    """Compile (or load from the on-disk cache) the numba kernels once per session."""
    import ridegym
    from ridegym.physics.engine import RideEngine

    scenario = ridegym.make_scenario("step", duration_s=0.1)
    ridegym.simulate(scenario, damping=[2500.0, 3000.0, 2500.0, 3000.0], record_trace=True)
    engine = RideEngine(1)
    engine.load(0, scenario.build(engine.params.wheelbase_m))
    engine.advance()
    engine.observe()
