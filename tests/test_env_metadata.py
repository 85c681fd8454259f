"""render_fps is the control rate (one frame per step); episode metrics at every episode end,
also when a TimeLimit truncates from outside."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ridegym
from ridegym.envs.wrappers import EpisodeMetricsOnTruncation


@pytest.mark.parametrize("control_hz", [50, 100, 250])
def test_render_fps_is_the_control_rate(control_hz):
    env = gym.make(ridegym.ENV_ID, control_hz=control_hz, render_mode="rgb_array")
    assert env.metadata["render_fps"] == control_hz
    assert env.unwrapped.metadata["render_fps"] == control_hz
    assert type(env.unwrapped).metadata["render_fps"] == 100  # the class default is not changed


def test_metrics_when_the_scenario_ends():
    env = gym.make(ridegym.ENV_ID, scenario="step")
    env.reset(seed=0)
    truncated = terminated = False
    steps = 0
    while not (truncated or terminated):
        _, _, terminated, truncated, info = env.step(np.zeros(4, dtype=np.float32))
        steps += 1
    assert "episode_metrics" in info and steps > 10


def test_metrics_on_truncation_by_max_episode_steps():
    env = EpisodeMetricsOnTruncation(gym.make(ridegym.ENV_ID, scenario="braking", max_episode_steps=7))
    env.reset(seed=0)
    env.action_space.seed(0)
    for k in range(7):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert ("episode_metrics" in info) == (k == 6)
    assert truncated and not terminated
    m = info["episode_metrics"]
    assert m == env.unwrapped.episode_metrics()
    assert np.isfinite(m["average_grip_index"]) and info["failure"] == ""
    # the env's own metrics at that point are those of the 7 steps run
    direct = gym.make(ridegym.ENV_ID, scenario="braking").unwrapped
    direct.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(7):
        direct.step(env.action_space.sample())
    assert direct.episode_metrics() == m


def test_make_vec_native_still_works():
    envs = gym.make_vec(ridegym.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    envs.close()
