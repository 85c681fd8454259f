"""FasterOfTwo: the vector env's kernel call runs on threads only while that is faster."""

from __future__ import annotations

import numpy as np
import pytest

from ridegym.core.threads import FasterOfTwo
from ridegym.envs.vector_env import Motorcycle5DOFVectorEnv


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def paths(clock: FakeClock, cost_one: list[float], cost_threaded: list[float], calls: list[str]):
    def one(x):
        clock.now += cost_one[0]
        calls.append("one")
        return x

    def threaded(x):
        clock.now += cost_threaded[0]
        calls.append("threaded")
        return x

    return one, threaded


def test_keeps_threads_while_they_pay_and_drops_them_when_slower():
    clock, calls = FakeClock(), []
    cost_one, cost_thr = [1.0], [0.5]
    f = FasterOfTwo(*paths(clock, cost_one, cost_thr, calls), probe_every=16, max_interval=64, clock=clock)
    for k in range(100):
        assert f(k) == k
    assert f.threaded_chosen
    assert calls.count("threaded") > 80
    cost_thr[0] = 20.0  # the machine got busy: threads now slower
    calls.clear()
    for k in range(400):
        f(k)
    assert not f.threaded_chosen
    assert calls[-1] == "one" or calls[-5:].count("one") >= 1
    assert calls[100:].count("threaded") < 30  # probes only, rarer as the choice holds


def test_small_differences_do_not_flip_the_choice():
    clock, calls = FakeClock(), []
    f = FasterOfTwo(*paths(clock, [1.0], [1.05], calls), probe_every=16, clock=clock)
    for k in range(100):
        f(k)
    assert f.threaded_chosen  # within the margin: stays on the call it has


@pytest.mark.parametrize("kwargs", [dict(probe_every=10), dict(probe_every=64, max_interval=32), dict(margin=0.0)])
def test_bad_settings(kwargs):
    with pytest.raises(ValueError):
        FasterOfTwo(print, print, **kwargs)


def test_vector_env_with_two_threads_uses_it_and_matches_one_thread():
    one, two = Motorcycle5DOFVectorEnv(6, num_threads=1), Motorcycle5DOFVectorEnv(6, num_threads=2)
    assert isinstance(two._batch.engine._control_step, FasterOfTwo)
    o1, _ = one.reset(seed=3)
    o2, _ = two.reset(seed=3)
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 6, 4)).astype(np.float32)
    for a in actions:
        r1, r2 = one.step(a), two.step(a)
        np.testing.assert_array_equal(r1[0], r2[0])
        np.testing.assert_array_equal(r1[1], r2[1])
