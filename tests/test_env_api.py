"""The single env's Gymnasium API: checkers, registration, spaces, episode length, action
handling, settings validation, reset options, pickling and the reward options."""

from __future__ import annotations

import pickle
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ridegym
from ridegym.envs.env import Motorcycle5DOFEnv
from ridegym.physics.metrics import METRIC_NAMES

ENV_ID = ridegym.ENV_ID


def make(**kwargs):
    return gymnasium.make(ENV_ID, **kwargs)


def rollout(env, actions, seed=0, options=None):
    """(obs list, rewards, infos) for ``actions`` from ``reset(seed=seed)``; stops at the episode end."""
    obs, _ = env.reset(seed=seed, options=options)
    observations, rewards, infos = [obs], [], []
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        observations.append(obs)
        rewards.append(r)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), infos


def random_actions(n, seed=123):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 4)).astype(np.float32)


# ---------------------------------------------------------------------------------- checkers
@pytest.mark.parametrize("kwargs", [{}, {"render_mode": "rgb_array"}, {"scenario": "braking", "control_hz": 250}])
def test_gymnasium_env_checker_passes_without_warnings(kwargs):
    env = make(**kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
    env.close()


def test_gymnasium_env_checker_full_observation_without_warnings():
    env = make(observation="full")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)


@pytest.mark.parametrize("kwargs", [{}, {"observation": "full"}, {"damper_delay_s": 0.003, "valve_lag_s": 0.002}])
def test_sb3_env_checker_passes_without_warnings(kwargs):
    env = make(**kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)
    env.close()


# ---------------------------------------------------------------------------------- registration
@pytest.mark.parametrize("env_id", [ENV_ID, "ridegym:" + ENV_ID])
def test_make_by_id(env_id):
    env = gymnasium.make(env_id)
    assert isinstance(env.unwrapped, Motorcycle5DOFEnv)
    assert env.spec.id == ENV_ID
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.close()


def test_registry_entry():
    spec = gymnasium.spec(ENV_ID)
    assert spec.entry_point == "ridegym.envs.env:Motorcycle5DOFEnv"
    assert spec.vector_entry_point == "ridegym.envs.vector_env:Motorcycle5DOFVectorEnv"


# ---------------------------------------------------------------------------------- spaces
@pytest.mark.parametrize("observation, size", [("sensors", 16), ("full", 26)])
def test_spaces(observation, size):
    env = make(observation=observation)
    a, o = env.action_space, env.observation_space
    assert isinstance(a, spaces.Box) and a.dtype == np.float32 and a.shape == (4,)
    np.testing.assert_array_equal(a.low, -1.0)
    np.testing.assert_array_equal(a.high, 1.0)
    assert isinstance(o, spaces.Box) and o.dtype == np.float32 and o.shape == (size,)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (size,)
    assert o.contains(obs)
    obs, *_ = env.step(a.sample())
    assert obs.dtype == np.float32 and o.contains(obs)
    env.close()


def test_default_observation_is_the_sensor_prefix_of_full():
    """The full observation's first 16 values are the sensor observation."""
    actions = random_actions(50)
    o_s, r_s, _ = rollout(make(), actions, seed=4)
    o_f, r_f, _ = rollout(make(observation="full"), actions, seed=4)
    np.testing.assert_array_equal(o_s, o_f[:, :16])
    np.testing.assert_array_equal(r_s, r_f)


# ---------------------------------------------------------------------------------- episodes
@pytest.mark.parametrize("control_hz, steps", [(100, 500), (250, 1250), (1000, 5000)])
def test_default_episode_length(control_hz, steps):
    """The default (training) scenario lasts 5 s: 500 steps at 100 Hz, then truncation."""
    env = make(control_hz=control_hz)
    env.reset(seed=0)
    a = np.zeros(4, np.float32)
    for k in range(steps):
        obs, r, terminated, truncated, info = env.step(a)
        assert not terminated, info.get("failure")
        if k < steps - 1:
            assert not truncated, f"truncated early at step {k + 1}"
            assert "episode_metrics" not in info
    assert truncated
    m = info["episode_metrics"]
    for name in METRIC_NAMES:
        assert name in m, name
        assert np.isfinite(m[name]), name
    assert m["front_grip_index"] > 0 and m["average_grip_index"] > 0
    assert m["duration_s"] == pytest.approx(5.0)
    assert info["failure"] == ""
    env.close()


def test_braking_episode_length():
    env = make(scenario="braking")
    _, rewards, infos = rollout(env, np.zeros((1000, 4), np.float32))
    assert len(rewards) == 350
    assert infos[-1]["episode_metrics"]["duration_s"] == pytest.approx(3.5)


def test_reset_info_and_step_info():
    env = make(scenario="random_road")
    _, info = env.reset(seed=0)
    assert info["scenario"] == "random_road"
    _, r, _, _, info = env.step(np.zeros(4, np.float32))
    assert isinstance(r, float)
    for k in ("reward_front", "reward_rear", "reward_comfort"):
        assert isinstance(info[k], float) and info[k] <= 0.0


# ---------------------------------------------------------------------------------- actions
@pytest.mark.parametrize("bad", [np.nan, -np.nan])
def test_nan_action_raises(bad):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([0.0, bad, 0.0, 0.0], np.float32))
    # the env is still usable and unchanged by the refused action
    ref = make()
    ref.reset(seed=0)
    a = np.full(4, 0.3, np.float32)
    np.testing.assert_array_equal(env.step(a)[0], ref.step(a)[0])


def test_wrong_action_shape_raises():
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.unwrapped.step(np.zeros(3, np.float32))


def test_out_of_range_action_equals_bound():
    n = 120
    rng = np.random.default_rng(5)
    signs = rng.choice([-1.0, 1.0], (n, 4))
    signs[0] = [1.0, -1.0, 1.0, -1.0]
    bound = signs.astype(np.float32)
    beyond = (signs * rng.uniform(1.0, 50.0, (n, 4))).astype(np.float32)
    beyond[0] = [5.0, -5.0, 5.0, -5.0]
    o1, r1, i1 = rollout(make(scenario="road_step"), bound, seed=1)
    o2, r2, i2 = rollout(make(scenario="road_step"), beyond, seed=1)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    # also the raw env (no PassiveEnvChecker in between) with +-inf
    inf = np.where(signs > 0, np.inf, -np.inf).astype(np.float32)
    o3, r3, _ = rollout(Motorcycle5DOFEnv(scenario="road_step"), inf, seed=1)
    np.testing.assert_array_equal(o1, o3)
    np.testing.assert_array_equal(r1, r3)


# ---------------------------------------------------------------------------------- settings
@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"control_hz": 30}, "control_hz"),
        ({"control_hz": 20_000}, "control_hz"),  # above the physics rate
        ({"control_hz": 0}, "control_hz"),
        ({"delay_model": "magic"}, "delay_model"),
        ({"control_hz": 300}, "control_hz"),  # does not divide 10 kHz
        ({"control_hz": 300, "physics_hz": 10_000}, "control_hz"),
        ({"physics_hz": 500}, "physics_hz"),
        ({"damper_delay_s": 0.00005}, "damper_delay_s"),  # shorter than the 0.1 ms physics step
        ({"damper_delay_s": 0.00015}, "damper_delay_s"),  # not a whole number of physics steps
        ({"damper_delay_s": -1}, "damper_delay_s"),
        ({"damper_delay_s": float("nan")}, "damper_delay_s"),
        ({"valve_lag_s": -0.01}, "valve_lag_s"),
        ({"objective": "x"}, "objective"),
        ({"observation": "pixels"}, "observation"),
        ({"comfort_weight": -1.0}, "comfort_weight"),
        ({"comfort_weight": float("inf")}, "comfort_weight"),
        ({"initial_damping_n_s_per_m": (1.0, 2.0, 3.0)}, "initial_damping_n_s_per_m"),
        ({"no_such_setting": 1}, "no_such_setting"),
        ({"scenario": "no_such_scenario"}, "no_such_scenario"),
        ({"scenario": 42}, "scenario"),
        ({"params": {"sprung_mass_kg": 1}}, "params"),
    ],
)
def test_bad_settings_raise_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        make(**kwargs)
    with pytest.raises(ValueError, match=field):
        Motorcycle5DOFEnv(**kwargs)


def test_bad_render_mode_raises():
    # (gymnasium.make itself wraps "human" in HumanRendering, so the raw class is checked)
    with pytest.raises(ValueError, match="render_mode"):
        Motorcycle5DOFEnv(render_mode="human")


@pytest.mark.parametrize(
    "options, field",
    [
        ({"no_such_option": 1}, "no_such_option"),
        ({"scenario": "no_such_scenario"}, "no_such_scenario"),
        ({"initial_damping_n_s_per_m": (1.0, -2.0, 3.0, 4.0)}, "initial_damping_n_s_per_m"),
    ],
)
def test_bad_reset_options_raise(options, field):
    env = make()
    with pytest.raises(ValueError, match=field):
        env.reset(seed=0, options=options)


def test_good_settings_accepted():
    for kwargs in ({"control_hz": 250}, {"control_hz": 1000}, {"control_hz": 50}, {"damper_delay_s": 0.003},
                   {"damper_delay_s": 0.0001}, {"valve_lag_s": 0.004}, {"objective": "rear"},
                   {"physics_hz": 20_000, "control_hz": 400}):
        env = make(**kwargs)
        env.reset(seed=0)
        obs, r, *_ = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and np.isfinite(r)


# ---------------------------------------------------------------------------------- reset options
def test_reset_option_switches_scenario():
    env = make()  # training sampler by default
    _, info = env.reset(seed=0)
    assert info["scenario"] == "sampled"
    _, info = env.reset(seed=0, options={"scenario": "braking"})
    assert info["scenario"] == "braking"
    assert env.unwrapped.scenario == ridegym.make_scenario("braking")
    _, rewards, infos = rollout(env, np.zeros((1000, 4), np.float32), options={"scenario": "braking"})
    assert len(rewards) == 350  # the braking scenario's 3.5 s
    assert infos[-1]["episode_metrics"]["scenario"] == "braking"
    # same as an env built on the braking scenario
    _, rewards_ref, _ = rollout(make(scenario="braking"), np.zeros((1000, 4), np.float32))
    np.testing.assert_array_equal(rewards, rewards_ref)
    # the option applies to that episode only
    _, info = env.reset(seed=0)
    assert info["scenario"] == "sampled"


def test_reset_option_initial_damping():
    env = make(scenario="step", observation="full")
    obs, _ = env.reset(seed=0, options={"initial_damping_n_s_per_m": (1000.0, 2000.0, 3000.0, 4000.0)})
    np.testing.assert_allclose(obs[12:16], [1000.0, 2000.0, 3000.0, 4000.0])
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[12:16], [2500.0, 3000.0, 2500.0, 3000.0])


# ---------------------------------------------------------------------------------- pickling
@pytest.mark.parametrize("wrapped", [False, True])
def test_pickle_round_trip(wrapped):
    env = make(damper_delay_s=0.003, valve_lag_s=0.002)
    if not wrapped:
        env = env.unwrapped
    actions = random_actions(200, seed=9)
    env.reset(seed=11)
    for a in actions[:37]:
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    # continue mid-episode from the same state
    for a in actions[37:]:
        s1, s2 = env.step(a), clone.step(a)
        np.testing.assert_array_equal(s1[0], s2[0])
        assert s1[1:4] == s2[1:4]
        assert s1[4].keys() == s2[4].keys()
    # and from the same seed
    o1, r1, _ = rollout(env, actions, seed=3)
    o2, r2, _ = rollout(clone, actions, seed=3)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    # an unseeded reset continues the same random stream in both
    s1, _ = env.reset()
    s2, _ = clone.reset()
    np.testing.assert_array_equal(s1, s2)
    assert env.unwrapped.scenario == clone.unwrapped.scenario


def test_pickle_with_renderer():
    env = make(render_mode="rgb_array", scenario="step")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    clone = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(clone.render(), frame)


# ---------------------------------------------------------------------------------- reward options
def test_objective_front_reward_is_reward_front():
    actions = random_actions(200, seed=2)
    _, rewards, infos = rollout(make(objective="front", scenario="braking"), actions)
    np.testing.assert_array_equal(rewards, [i["reward_front"] for i in infos])
    _, rewards, infos = rollout(make(objective="rear", scenario="braking"), actions)
    np.testing.assert_array_equal(rewards, [i["reward_rear"] for i in infos])


def test_objective_average_is_mean_of_front_and_rear():
    _, rewards, infos = rollout(make(scenario="random_road"), random_actions(200, seed=2))
    expected = [0.5 * (i["reward_front"] + i["reward_rear"]) for i in infos]
    np.testing.assert_allclose(rewards, expected, rtol=1e-12, atol=0)


@pytest.mark.parametrize("weight", [0.5, 3.0])
def test_comfort_weight_adds_comfort_component(weight):
    actions = random_actions(200, seed=2)
    _, base, base_infos = rollout(make(scenario="road_step"), actions)
    _, weighted, infos = rollout(make(scenario="road_step", comfort_weight=weight), actions)
    comfort = np.array([i["reward_comfort"] for i in infos])
    assert np.all(comfort <= 0) and np.any(comfort < 0)
    # the same ride (the weight changes only the reward) ...
    assert [i["reward_front"] for i in infos] == [i["reward_front"] for i in base_infos]
    np.testing.assert_array_equal(comfort, [i["reward_comfort"] for i in base_infos])
    # ... with the comfort component added
    np.testing.assert_allclose(weighted, base + weight * comfort, rtol=1e-12, atol=1e-15)
    assert weighted.sum() < base.sum()
