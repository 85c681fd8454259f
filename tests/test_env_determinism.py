"""Seeding: same seed and actions give the same ride; different seeds give different roads."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import ridegym

ENV_ID = ridegym.ENV_ID


def rollout(env, actions, seed=None):
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        observations.append(obs)
        rewards.append(r)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), info


def actions(n=500, seed=0):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 4)).astype(np.float32)


@pytest.mark.parametrize("kwargs", [{}, {"damper_delay_s": 0.012, "valve_lag_s": 0.003, "control_hz": 250},
                                    {"scenario": "trail_braking", "observation": "full"}])
def test_same_seed_same_trajectory(kwargs):
    a = actions(1250)
    o1, r1, i1 = rollout(gymnasium.make(ENV_ID, **kwargs), a, seed=7)
    o2, r2, i2 = rollout(gymnasium.make(ENV_ID, **kwargs), a, seed=7)
    assert len(r1) == len(r2) > 0
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    assert i1["episode_metrics"] == i2["episode_metrics"]


def test_reset_seed_is_reproducible_on_one_env():
    env = gymnasium.make(ENV_ID)
    a = actions()
    o1, r1, i1 = rollout(env, a, seed=5)
    rollout(env, actions(seed=1), seed=6)  # something else in between
    rollout(env, actions(seed=2))  # and an unseeded episode
    o2, r2, i2 = rollout(env, a, seed=5)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    assert i1["episode_metrics"] == i2["episode_metrics"]


def test_unseeded_resets_continue_the_seeded_stream():
    """After reset(seed=s), later reset() calls draw the same scenarios in any env seeded s."""
    e1, e2 = gymnasium.make(ENV_ID), gymnasium.make(ENV_ID)
    e1.reset(seed=3)
    e2.reset(seed=3)
    e1.step(np.zeros(4, np.float32))  # stepping does not consume the stream
    for _ in range(3):
        o1, _ = e1.reset()
        o2, _ = e2.reset()
        np.testing.assert_array_equal(o1, o2)
        assert e1.unwrapped.scenario == e2.unwrapped.scenario


def test_different_seeds_different_roads():
    env = gymnasium.make(ENV_ID)  # default scenario: the training sampler
    scenarios, roads, speeds = [], [], []
    for seed in range(6):
        obs, info = env.reset(seed=seed)
        assert info["scenario"] == "sampled"
        s = env.unwrapped.scenario
        scenarios.append(s)
        road = env.unwrapped.engine.road[0]
        n = int(round((s.duration_s * s.speed_mps + 2.0) / 0.01))
        roads.append(road[:n].copy())
        speeds.append(obs[2])
    assert len({s.road_seed for s in scenarios}) == 6
    assert len(set(speeds)) == 6
    for i in range(6):
        for j in range(i + 1, 6):
            m = min(len(roads[i]), len(roads[j]))
            assert not np.array_equal(roads[i][:m], roads[j][:m]), (i, j)


def test_different_seeds_different_trajectories():
    a = actions()
    o1, r1, _ = rollout(gymnasium.make(ENV_ID), a, seed=0)
    o2, r2, _ = rollout(gymnasium.make(ENV_ID), a, seed=1)
    assert not np.array_equal(r1, r2)
    assert not np.array_equal(o1[1:, 3:12], o2[1:, 3:12])


def test_named_scenario_ignores_seed():
    """A named scenario is fixed: the seed does not change the ride."""
    a = actions()
    o1, r1, _ = rollout(gymnasium.make(ENV_ID, scenario="random_road"), a, seed=0)
    o2, r2, _ = rollout(gymnasium.make(ENV_ID, scenario="random_road"), a, seed=99)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
