"""The vector env on several threads (``num_threads``) and the batched resets behind it: the
results are bit-identical to one thread and to resetting slot by slot."""

from __future__ import annotations

import gymnasium
import numba
import numpy as np
import pytest

import ridegym
from ridegym.envs.episodes import EnvSettings, EpisodeBatch
from ridegym.envs.vector_env import Motorcycle5DOFVectorEnv
from ridegym.physics.metrics import METRIC_NAMES

needs_two_threads = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="numba allows one thread here")


def run(venv, actions, seed):
    """Every output of a run of ``actions`` (with autoresets), and the number of failures."""
    out = [venv.reset(seed=seed)[0]]
    failures = 0
    for a in actions:
        obs, reward, terminated, truncated, info = venv.step(a)
        out += [obs, reward, terminated, truncated]
        if "failure" in info:
            out += [info["failure"], info["_failure"], info["reward_failure"]]
            out += [info["episode_metrics"][k] for k in METRIC_NAMES]
        failures += int(terminated.sum())
    return out, failures


@needs_two_threads
@pytest.mark.parametrize("autoreset_mode", ["NextStep", "SameStep"])
@pytest.mark.parametrize("kwargs", [{}, {"damper_delay_s": 0.003, "valve_lag_s": 0.002, "delay_model": "thesis"}])
def test_threads_bit_identical_to_one_thread(kwargs, autoreset_mode):
    """Uneven parts (7 sub-envs on 2 threads), autoresets, and with the delay the runaways that
    stiff damping causes (the failure path) all come out the same bit for bit."""
    n, steps = 7, 130
    scenario = ridegym.make_scenario("random_road", duration_s=0.5)
    actions = np.random.default_rng(3).uniform(-1.0, 1.0, (steps, n, 4)).astype(np.float32)
    results = []
    for threads in (1, 2):
        venv = Motorcycle5DOFVectorEnv(n, autoreset_mode=autoreset_mode, num_threads=threads,
                                       scenario=ridegym.TrainingSampler(duration_s=0.5) if not kwargs else scenario,
                                       **kwargs)
        results.append(run(venv, actions, seed=11))
    (one, failures), (two, _) = results
    assert len(one) == len(two)
    for a, b in zip(one, two):
        np.testing.assert_array_equal(a, b)
    if kwargs:  # the stiff half of the random actions must have driven some sub-env unstable
        assert failures > 0


@needs_two_threads
def test_threads_via_make_vec_and_nan_action_changes_nothing():
    venv = gymnasium.make_vec(ridegym.ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", num_threads=2)
    engine = venv.unwrapped.engine
    assert venv.unwrapped._batch.num_threads == 2
    venv.reset(seed=0)
    venv.step(np.zeros((4, 4), np.float32))
    state, acc = engine.state.copy(), engine.acc.copy()
    bad = np.zeros((4, 4), np.float32)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        venv.step(bad)
    np.testing.assert_array_equal(engine.state, state)
    np.testing.assert_array_equal(engine.acc, acc)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2", 10_000])
def test_bad_num_threads_raise(bad):
    with pytest.raises(ValueError, match="num_threads"):
        Motorcycle5DOFVectorEnv(2, num_threads=bad)


@pytest.mark.parametrize("scenario", ["training", "braking"])
def test_reset_slots_equals_slot_by_slot(scenario):
    """Batched resets (roads built shortest first, fixed scenarios built once) leave the engine
    exactly as resetting each slot alone, in slot order, does."""
    settings = EnvSettings(scenario=scenario, damper_delay_s=0.001)
    n = 6
    a, b = EpisodeBatch(n, settings), EpisodeBatch(n, settings)
    for rep in range(2):
        seeds = [100 + i for i in range(n)] if rep == 0 else None
        a.reset_slots(range(n), seeds)
        for i in range(n):
            b.reset_slot(i, None if seeds is None else seeds[i])
        for name in ("state", "road", "road_start", "series", "acc", "status", "delay_buf", "total_substeps"):
            np.testing.assert_array_equal(getattr(a.engine, name), getattr(b.engine, name), err_msg=name)
        np.testing.assert_array_equal(a.max_steps, b.max_steps)
        assert a.scenarios == b.scenarios
    if scenario == "training":  # sampled roads differ from slot to slot
        assert len({s.road_seed for s in a.scenarios}) == n
    else:  # one fixed scenario: built once, the same arrays behind every slot of both batches
        assert len({id(x.series) for x in a.engine.inputs + b.engine.inputs}) == 1
        assert len({id(x.road.heights_m) for x in a.engine.inputs + b.engine.inputs}) == 1


def test_reset_slots_with_one_scenario_per_slot_widens_the_rows_once():
    """Scenarios of rising length, one per slot: the engine's rows are sized to the longest before
    any slot is loaded (one widening, not one per longer road), with the same result as loading
    slot by slot."""
    scenarios = [ridegym.make_scenario("random_road", duration_s=d, speed_mps=v, name=f"s{k}")
                 for k, (d, v) in enumerate([(0.5, 10.0), (1.0, 20.0), (2.0, 30.0), (3.0, 40.0)])]
    settings = EnvSettings(scenario="random_road")
    a, b = EpisodeBatch(len(scenarios), settings), EpisodeBatch(len(scenarios), settings)
    roads = []
    load = a.engine.load
    a.engine.load = lambda i, inputs, damping=None: (roads.append(a.engine.road), load(i, inputs, damping))
    a.reset_slots(range(len(scenarios)), options=[{"scenario": s} for s in scenarios])
    assert len({id(r) for r in roads}) == 1 and roads[0].shape[1] == a.engine.inputs[3].road.heights_m.size
    for i, s in enumerate(scenarios):
        b.reset_slot(i, options={"scenario": s})
    for name in ("state", "road", "road_start", "series", "total_substeps"):
        np.testing.assert_array_equal(getattr(a.engine, name), getattr(b.engine, name), err_msg=name)
    assert a.scenarios == scenarios
    with pytest.raises(ValueError, match="options"):
        a.reset_slots(range(2), options=[{"scenario": scenarios[0]}])


def _child_steps(queue):
    venv = Motorcycle5DOFVectorEnv(3, num_threads=1)
    venv.reset(seed=5)
    queue.put(venv.step(np.zeros((3, 4), np.float32))[0])


@needs_two_threads
def test_forked_child_on_one_thread_after_parent_used_threads():
    """The documented limit of GNU OpenMP: after the parent has used threads, a forked child
    still runs the single-threaded kernel (only threaded calls are unsafe there)."""
    import multiprocessing

    parent = Motorcycle5DOFVectorEnv(3, num_threads=2)
    parent.reset(seed=5)
    parent.step(np.zeros((3, 4), np.float32))
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_child_steps, args=(queue,))
    child.start()
    obs = queue.get(timeout=120)
    child.join(60)
    assert child.exitcode == 0
    reference = Motorcycle5DOFVectorEnv(3)
    reference.reset(seed=5)
    expected = reference.step(np.zeros((3, 4), np.float32))[0]
    np.testing.assert_array_equal(obs, expected)
