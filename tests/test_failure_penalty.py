"""A numerical failure ends the episode with a penalty for the steps left, so crashing never pays."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import ridegym
from ridegym import damping_to_action


def run(damping_n_s_per_m, scenario="random_road", **settings):
    """One episode of ``scenario`` at a fixed damping through ``gymnasium.make``: (return, steps,
    terminated, the last step's info)."""
    env = gymnasium.make(ridegym.ENV_ID, scenario=scenario, **settings)
    env.reset(seed=0)
    a = damping_to_action(np.asarray(damping_n_s_per_m, dtype=float))
    ret, steps, done = 0.0, 0, False
    while not done:
        _, r, terminated, truncated, info = env.step(a)
        ret += r
        steps += 1
        done = terminated or truncated
    return ret, steps, terminated, info


def test_failed_episode_pays_for_the_steps_it_skips():
    # stiff dampers behind a 12 ms transport delay (the thesis's delay model) pump the wheel hop until the run fails
    ret, steps, terminated, info = run([30_000.0] * 4, damper_delay_s=0.012, delay_model="thesis")
    assert terminated and info["failure"] in ridegym.physics.dynamics.FAILURE_REASONS.values()
    left = 500 - steps
    assert left > 0
    assert info["reward_failure"] == pytest.approx(-left)
    assert ret <= -left


def test_crashing_never_beats_riding_on():
    crashed, _, terminated, _ = run([30_000.0] * 4, damper_delay_s=0.012, delay_model="thesis")
    assert terminated
    completed, steps, terminated_ok, info = run([200.0] * 4, damper_delay_s=0.012, delay_model="thesis")  # softest setting
    assert not terminated_ok and steps == 500 and info["reward_failure"] == 0.0
    assert completed > crashed


def test_penalty_is_a_setting():
    ret0, steps, terminated, info = run([30_000.0] * 4, damper_delay_s=0.012, delay_model="thesis", failure_penalty_per_step=0.0)
    assert terminated and info["reward_failure"] == 0.0
    ret1, _, _, _ = run([30_000.0] * 4, damper_delay_s=0.012, delay_model="thesis")
    assert ret1 == pytest.approx(ret0 - (500 - steps))
    with pytest.raises(ValueError, match="failure_penalty_per_step"):
        gymnasium.make(ridegym.ENV_ID, failure_penalty_per_step=-1.0)


def test_vector_env_reports_the_penalty():
    envs = gymnasium.make_vec(ridegym.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                              scenario="random_road", damper_delay_s=0.012, delay_model="thesis")
    envs.reset(seed=0)
    a = np.tile(damping_to_action(np.array([30_000.0] * 4)), (2, 1))
    for _ in range(500):
        _, r, terminated, truncated, info = envs.step(a)
        if terminated.any():
            break
    assert terminated.all()
    assert np.all(info["reward_failure"] < 0) and np.all(r <= info["reward_failure"])
