"""The native vector env, its agreement with the single env and ``simulate()``, autoreset
semantics, the SB3 adapter, SubprocVecEnv, a random/bang-bang soak and a short PPO run."""

from __future__ import annotations

import functools

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from ridegym.agents.sb3_adapter import SB3VecEnvAdapter, make_sb3_vec_env

import ridegym
from ridegym.envs.vector_env import Motorcycle5DOFVectorEnv
from ridegym.physics.actions import action_to_damping
from ridegym.physics.metrics import METRIC_NAMES, episode_score

ENV_ID = ridegym.ENV_ID
SHORT = ridegym.make_scenario("random_road", duration_s=0.1).replace(name="short")  # 10 steps at 100 Hz


def make_vec(n, **kwargs):
    return gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def random_actions(steps, n=None, seed=0, high=1.0):
    shape = (steps, 4) if n is None else (steps, n, 4)
    return np.random.default_rng(seed).uniform(-1.0, high, shape).astype(np.float32)


def stable_high(kwargs):
    """Upper action bound that keeps a whole episode free of runaways: with a damper delay,
    stiff damping drives the wheel-hop mode unstable (see test_failure_agrees...)."""
    return 0.0 if kwargs.get("damper_delay_s", 0.0) > 0 else 1.0


def metrics_only(m):
    return {k: m[k] for k in METRIC_NAMES}


def vector_metrics(info, i):
    """Episode metrics of sub-env ``i`` from a vector env's batched info."""
    em = info["episode_metrics"]
    assert em["_front_grip_index"][i]
    return {k: em[k][i] for k in METRIC_NAMES}


# ---------------------------------------------------------------------------------- construction
def test_make_vec_gives_native_vector_env():
    venv = make_vec(4)
    assert isinstance(venv, Motorcycle5DOFVectorEnv)
    assert venv.num_envs == 4
    assert venv.single_observation_space.shape == (16,) and venv.observation_space.shape == (4, 16)
    assert venv.single_action_space.shape == (4,) and venv.action_space.shape == (4, 4)
    assert venv.observation_space.dtype == np.float32 and venv.action_space.dtype == np.float32
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = venv.reset(seed=0)
    assert obs.shape == (4, 16) and obs.dtype == np.float32
    assert venv.observation_space.contains(obs)
    venv.close()
    venv = make_vec(2, autoreset_mode=AutoresetMode.SAME_STEP, observation="full", control_hz=250)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert venv.single_observation_space.shape == (26,)


@pytest.mark.parametrize("kwargs", [{"num_envs": 0}, {"num_envs": 2, "autoreset_mode": AutoresetMode.DISABLED},
                                    {"num_envs": 2, "control_hz": 300}, {"num_envs": 2, "bogus": 1}])
def test_vector_bad_settings_raise(kwargs):
    with pytest.raises(ValueError):
        Motorcycle5DOFVectorEnv(**kwargs)


def test_vector_bad_actions_raise():
    venv = make_vec(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError):
        venv.step(np.zeros((3, 4), np.float32))
    with pytest.raises(ValueError, match="NaN"):
        venv.step(np.array([[0, 0, 0, 0], [0, np.nan, 0, 0]], np.float32))


def test_vector_nan_action_mid_episode_changes_nothing():
    a, b = make_vec(2), make_vec(2)
    a.reset(seed=0)
    b.reset(seed=0)
    acts = random_actions(520, 2, seed=3)
    for k in range(10):
        a.step(acts[k])
        b.step(acts[k])
    bad = acts[10].copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        a.step(bad)
    for k in range(10, 520):  # through the episode end and the auto-reset
        np.testing.assert_array_equal(a.step(acts[k])[0], b.step(acts[k])[0])


def test_vector_nan_action_on_autoreset_step_changes_nothing():
    a, b = make_vec(2), make_vec(2)  # training sampler: every reset draws a new road
    a.reset(seed=0)
    b.reset(seed=0)
    z = np.zeros((2, 4), np.float32)
    for _ in range(500):
        a.step(z)
        b.step(z)
    bad = z.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        a.step(bad)  # the auto-reset step
    np.testing.assert_array_equal(a.step(z)[0], b.step(z)[0])


# ---------------------------------------------------------------------------------- agreement
@pytest.mark.parametrize("kwargs", [{}, {"damper_delay_s": 0.003, "valve_lag_s": 0.002, "control_hz": 250,
                                         "observation": "full", "comfort_weight": 0.3}])
def test_single_env_matches_vector_sub_envs(kwargs):
    """Sub-env i of a vector env seeded s rides exactly as a single env seeded s + i."""
    n, seed = 3, 10
    steps = int(5 * kwargs.get("control_hz", 100))
    acts = random_actions(steps, n, seed=1, high=stable_high(kwargs))
    venv = make_vec(n, **kwargs)
    v_obs = [venv.reset(seed=seed)[0]]
    v_rew, v_info = [], None
    for k in range(steps):
        obs, r, terminated, truncated, info = venv.step(acts[k])
        assert not terminated.any()
        v_obs.append(obs)
        v_rew.append(r)
        if k < steps - 1:
            assert not truncated.any()
        else:
            assert truncated.all()
            v_info = info
    v_obs, v_rew = np.array(v_obs), np.array(v_rew)
    for i in range(n):
        env = gymnasium.make(ENV_ID, **kwargs)
        obs, _ = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs, v_obs[0, i])
        for k in range(steps):
            obs, r, terminated, truncated, info = env.step(acts[k, i])
            np.testing.assert_array_equal(obs, v_obs[k + 1, i], err_msg=f"sub-env {i} step {k}")
            assert r == v_rew[k, i]
        assert truncated and not terminated
        assert metrics_only(info["episode_metrics"]) == vector_metrics(v_info, i)
        assert v_info["episode_metrics"]["scenario"][i] == "sampled"
        assert v_info["failure"][i] == ""


class ReplayController:
    """A ``simulate()`` controller that replays env actions and records what it observes."""

    def __init__(self, actions, damping_range=None):
        self.actions = actions
        self.damping_range = damping_range or ridegym.DampingRange()
        self.seen = []

    def reset(self):
        self.seen = []

    def act(self, observation):
        k = len(self.seen)
        self.seen.append(np.array(observation, copy=True))
        return action_to_damping(self.actions[k], self.damping_range)


@pytest.mark.parametrize("kwargs", [{}, {"damper_delay_s": 0.003, "control_hz": 250},
                                    {"scenario": "trail_braking", "valve_lag_s": 0.004}])
def test_single_env_vector_env_and_simulate_agree(kwargs):
    seed = 4
    control_hz = kwargs.get("control_hz", 100)
    # the single env
    env = gymnasium.make(ENV_ID, **kwargs)
    obs, _ = env.reset(seed=seed)
    scenario = env.unwrapped.scenario
    steps = int(round(scenario.duration_s * control_hz))
    acts = random_actions(steps, seed=2, high=stable_high(kwargs))
    acts[:5] = [[1, 1, 1, 1], [-1, -1, -1, -1], [1, -1, 1, -1], [0, 0, 0, 0], [0.99, -0.99, 0.5, -0.5]]
    e_obs, e_rew = [obs], []
    for a in acts:
        obs, r, terminated, truncated, info = env.step(a)
        e_obs.append(obs)
        e_rew.append(r)
    assert truncated and not terminated
    e_metrics = metrics_only(info["episode_metrics"])
    # the native vector env, sub-env 0
    venv = make_vec(2, **kwargs)
    obs, _ = venv.reset(seed=seed)
    np.testing.assert_array_equal(obs[0], e_obs[0])
    other = random_actions(steps, seed=3)
    for k, a in enumerate(acts):
        obs, r, terminated, truncated, info = venv.step(np.stack([a, other[k]]))
        np.testing.assert_array_equal(obs[0], e_obs[k + 1])
        assert r[0] == e_rew[k]
    assert truncated[0] and not terminated[0]
    assert vector_metrics(info, 0) == e_metrics
    # simulate() with a controller replaying the same actions, on the same scenario
    sim_kwargs = {k: v for k, v in kwargs.items() if k in ("damper_delay_s", "valve_lag_s", "control_hz")}
    ctrl = ReplayController(acts)
    result = ridegym.simulate(scenario, controller=ctrl, record_trace=False, **sim_kwargs)
    assert len(ctrl.seen) == steps
    seen = np.array(ctrl.seen)
    expected = np.array(e_obs[:steps])
    np.testing.assert_allclose(seen, expected, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(seen, expected)  # the same kernel calls: float32-exact
    for name in METRIC_NAMES:
        assert result.metrics[name] == pytest.approx(e_metrics[name], rel=1e-9, abs=1e-12), name


def test_failure_agrees_between_single_vector_and_simulate():
    """Stiffest damping with a 12 ms damper delay runs away; all three end at the same substep."""
    kwargs = dict(scenario="random_road", damper_delay_s=0.012, delay_model="thesis")
    a = np.ones(4, np.float32)
    env = gymnasium.make(ENV_ID, **kwargs)
    env.reset(seed=0)
    venv = make_vec(1, **kwargs)
    venv.reset(seed=0)
    for _ in range(500):
        obs, r, terminated, truncated, info = env.step(a)
        v_obs, v_r, v_te, v_tr, v_info = venv.step(a[None])
        np.testing.assert_array_equal(obs, v_obs[0])
        assert r == v_r[0] and terminated == v_te[0] and truncated == v_tr[0]
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["failure"] == v_info["failure"][0] == info["episode_metrics"]["failure"] != ""
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    assert vector_metrics(v_info, 0) == metrics_only(info["episode_metrics"])
    assert episode_score(info["episode_metrics"]) == 0.0  # the one failure rule scores it 0
    result = ridegym.simulate("random_road", damping=action_to_damping(a), damper_delay_s=0.012, delay_model="thesis",
                              record_trace=False)
    assert result.metrics["failure"] == info["failure"]
    assert result.metrics["duration_s"] == pytest.approx(info["episode_metrics"]["duration_s"])


def test_simulate_trace_matches_env_metrics_for_fixed_damping():
    """simulate(damping=...) in one kernel call equals the env holding the same action."""
    damping = np.array([1800.0, 4200.0, 3100.0, 2600.0])
    a = ridegym.damping_to_action(damping)
    env = gymnasium.make(ENV_ID, scenario="road_step", initial_damping_n_s_per_m=tuple(action_to_damping(a)))
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(a)
        done = terminated or truncated
    result = ridegym.simulate("road_step", damping=action_to_damping(a), record_trace=False)
    for name in METRIC_NAMES:
        assert result.metrics[name] == pytest.approx(info["episode_metrics"][name], rel=1e-9, abs=1e-12), name


# ---------------------------------------------------------------------------------- autoreset
def run_short(autoreset_mode, n=2, steps=25, actions=None, seed=0):
    venv = make_vec(n, scenario=SHORT, autoreset_mode=autoreset_mode)
    acts = random_actions(steps, n, seed=5) if actions is None else actions
    out = [venv.reset(seed=seed)[0]]
    results = []
    for k in range(steps):
        results.append(venv.step(acts[k]))
        out.append(results[-1][0])
    return venv, np.array(out), results


def test_next_step_autoreset():
    venv, obs, results = run_short(AutoresetMode.NEXT_STEP)
    reset_obs = obs[0]
    # steps 1..10 ride the first episode; step 10 ends it
    for k in range(9):
        _, r, te, tr, info = results[k]
        assert not (te.any() or tr.any()) and "episode_metrics" not in info and np.all(r < 0)
    _, r, te, tr, info = results[9]
    assert tr.all() and not te.any()
    assert info["_episode_metrics"].all()
    assert all(info["episode_metrics"]["scenario"] == "short")
    assert np.allclose(info["episode_metrics"]["duration_s"], 0.1)
    assert not np.array_equal(obs[10], reset_obs)  # the last observation of the episode
    # step 11 resets: reset obs, zero reward, not done, the action ignored
    o, r, te, tr, info = results[10]
    np.testing.assert_array_equal(o, reset_obs)
    np.testing.assert_array_equal(r, 0.0)
    assert not (te.any() or tr.any()) and "episode_metrics" not in info
    # ... then the second episode rides as the first (fixed scenario) under the same actions
    acts = random_actions(25, 2, seed=5)
    replay = acts.copy()
    replay[11:21] = acts[0:10]
    replay[10] = -acts[10]  # a different ignored action on the reset step changes nothing
    _, obs2, results2 = run_short(AutoresetMode.NEXT_STEP, actions=replay)
    np.testing.assert_array_equal(obs2[11], reset_obs)
    np.testing.assert_array_equal(obs2[12:22], obs[1:11])
    assert results2[20][3].all()  # truncated again after ten more steps
    np.testing.assert_array_equal([r[1] for r in results2[11:21]], [r[1] for r in results[0:10]])


def test_same_step_autoreset():
    acts = random_actions(25, 2, seed=5)
    _, obs_next, res_next = run_short(AutoresetMode.NEXT_STEP, actions=acts)
    # SAME_STEP has no ignored reset step: drop NEXT_STEP's step 11 to align the second episode
    same_acts = np.concatenate([acts[:10], acts[11:], acts[:1]])
    _, obs_same, res_same = run_short(AutoresetMode.SAME_STEP, actions=same_acts)
    for k in range(9):
        np.testing.assert_array_equal(obs_same[k + 1], obs_next[k + 1])
        assert "final_obs" not in res_same[k][4]
    o, r, te, tr, info = res_same[9]
    assert tr.all() and not te.any()
    np.testing.assert_array_equal(r, res_next[9][1])
    # the returned observation is already the reset one; the episode's last is in final_obs
    np.testing.assert_array_equal(o, obs_same[0])
    assert info["_final_obs"].all() and info["_final_info"].all()
    for i in range(2):
        np.testing.assert_array_equal(info["final_obs"][i], obs_next[10][i])
    final = info["final_info"]
    assert final["_episode_metrics"].all()
    for name in METRIC_NAMES:
        np.testing.assert_array_equal(final["episode_metrics"][name], res_next[9][4]["episode_metrics"][name])
    assert list(final["failure"]) == ["", ""]
    # the next step is the first step of the second episode, which ends ten steps later
    for k in range(10, 19):
        np.testing.assert_array_equal(obs_same[k + 1], obs_next[k + 2])
        np.testing.assert_array_equal(res_same[k][1], res_next[k + 1][1])
    o, r, te, tr, info = res_same[19]
    assert tr.all() and res_next[20][3].all()
    np.testing.assert_array_equal(np.stack(info["final_obs"]), obs_next[21])
    np.testing.assert_array_equal(o, obs_same[0])


def test_same_step_second_episode_matches_single_env():
    """With the training sampler, the auto-reset draws the next scenario from the sub-env's stream,
    as a single env's unseeded reset() does."""
    seed = 21
    acts = random_actions(1000, seed=8)
    venv = make_vec(1, autoreset_mode=AutoresetMode.SAME_STEP)
    v_obs = [venv.reset(seed=seed)[0][0]]
    for k in range(1000):
        obs, r, te, tr, info = venv.step(acts[k][None])
        v_obs.append(info["final_obs"][0] if (te[0] or tr[0]) else obs[0])
        if k == 499:
            assert tr[0]
            second_reset = obs[0]
    env = gymnasium.make(ENV_ID)
    e_obs = [env.reset(seed=seed)[0]]
    for k in range(500):
        e_obs.append(env.step(acts[k])[0])
    np.testing.assert_array_equal(np.array(e_obs), np.array(v_obs[:501]))
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs, second_reset)
    for k in range(500, 1000):
        np.testing.assert_array_equal(env.step(acts[k])[0], v_obs[k + 1])


# ---------------------------------------------------------------------------------- SB3 adapter
def test_sb3_adapter_episode_end():
    venv = make_sb3_vec_env(3, seed=0, scenario=SHORT)
    assert isinstance(venv, SB3VecEnvAdapter) and venv.num_envs == 3
    ref = make_vec(3, scenario=SHORT)  # NEXT_STEP reference for the final observation
    obs = venv.reset()
    ref_obs, _ = ref.reset(seed=0)
    np.testing.assert_array_equal(obs, ref_obs)
    reset_obs = obs.copy()
    acts = random_actions(10, 3, seed=6)
    for k in range(10):
        obs, rewards, dones, infos = venv.step(acts[k])
        ref_obs, ref_r, *_ = ref.step(acts[k])
        assert obs.shape == (3, 16) and rewards.dtype == np.float32 and dones.dtype == bool
        np.testing.assert_allclose(rewards, ref_r.astype(np.float32))
        assert len(infos) == 3
        if k < 9:
            assert not dones.any()
            assert all("terminal_observation" not in i for i in infos)
            np.testing.assert_array_equal(obs, ref_obs)
    assert dones.all()
    for i, info in enumerate(infos):
        np.testing.assert_array_equal(info["terminal_observation"], ref_obs[i])
        assert info["TimeLimit.truncated"] is True
        assert info["failure"] == ""
        assert set(METRIC_NAMES) <= set(info["episode_metrics"])
        assert not any(k.startswith("_") for k in info["episode_metrics"])
        assert info["episode_metrics"]["duration_s"] == pytest.approx(0.1)
    np.testing.assert_array_equal(obs, reset_obs)  # obs after done is the reset obs
    venv.close()


def test_sb3_adapter_terminated_episode_is_not_time_limit():
    """A failed episode (runaway) ends terminated: TimeLimit.truncated is False."""
    venv = make_sb3_vec_env(2, seed=0, scenario="random_road", damper_delay_s=0.012, delay_model="thesis")
    venv.reset()
    for _ in range(200):
        _, _, dones, infos = venv.step(np.ones((2, 4), np.float32))  # stiffest damping, long delay
        if dones.any():
            break
    assert dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is False
        assert info["failure"] != ""
        assert np.all(np.isfinite(info["terminal_observation"]))


def test_sb3_adapter_seeding():
    a = make_sb3_vec_env(2, seed=3)
    b = make_sb3_vec_env(2)
    b.seed(3)
    np.testing.assert_array_equal(a.reset(), b.reset())
    assert a.get_attr("num_envs") == [2, 2]


@pytest.mark.slow
def test_subproc_vec_env_steps():
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    # "ridegym:" so the worker imports ridegym (and registers the id) itself
    env_fn = functools.partial(gymnasium.make, "ridegym:" + ENV_ID, scenario="braking", control_hz=250)
    sub = SubprocVecEnv([env_fn, env_fn], start_method="forkserver")
    dummy = DummyVecEnv([env_fn, env_fn])
    try:
        sub.seed(5)
        dummy.seed(5)
        o1, o2 = sub.reset(), dummy.reset()
        np.testing.assert_array_equal(o1, o2)
        acts = random_actions(900, 2, seed=7)
        for k in range(900):  # past the 875-step episode end: auto-reset in the workers
            o1, r1, d1, i1 = sub.step(acts[k])
            o2, r2, d2, i2 = dummy.step(acts[k])
            np.testing.assert_array_equal(o1, o2)
            np.testing.assert_array_equal(r1.astype(np.float32), r2)  # DummyVecEnv stores float32
            np.testing.assert_array_equal(d1, d2)
            if d1.any():
                assert k == 874
                for a, b in zip(i1, i2, strict=True):
                    np.testing.assert_array_equal(a["terminal_observation"], b["terminal_observation"])
                    assert a["TimeLimit.truncated"] and a["episode_metrics"] == b["episode_metrics"]
    finally:
        sub.close()
        dummy.close()


# ---------------------------------------------------------------------------------- soak
SOAK = [(name, 0) for name in ridegym.SCENARIO_NAMES] + [("training", s) for s in (0, 1, 2)]


@pytest.mark.parametrize("delay", [0.0, 0.003, 0.012])
@pytest.mark.parametrize("name, seed", SOAK)
def test_soak_random_and_bang_bang(name, seed, delay):
    env = gymnasium.make(ENV_ID, scenario=name, damper_delay_s=delay)
    space = env.observation_space
    rng = np.random.default_rng(seed)
    for kind in ("random", "bang-bang"):
        obs, _ = env.reset(seed=seed)
        assert space.contains(obs)
        k, done = 0, False
        while not done:
            if kind == "random":
                a = rng.uniform(-1, 1, 4).astype(np.float32)
            else:  # -1, +1, -1, ... on every coefficient
                a = np.full(4, (-1.0) ** (k + 1), np.float32)
            obs, r, terminated, truncated, info = env.step(a)
            k += 1
            done = terminated or truncated
            assert np.all(np.isfinite(obs)), (kind, k, obs)
            assert np.isfinite(r), (kind, k)
            assert space.contains(obs), (kind, k, obs[~((obs >= space.low) & (obs <= space.high))])
            for key in ("reward_front", "reward_rear", "reward_comfort"):
                assert np.isfinite(info[key])
        m = info["episode_metrics"]
        assert all(np.isfinite(m[n]) for n in METRIC_NAMES), m
        if truncated:
            assert m["duration_s"] == pytest.approx(env.unwrapped.scenario.duration_s)
        else:
            assert info["failure"] != ""


def test_soak_vector_env_1khz_bang_bang():
    """Bang-bang at 1 kHz control over every named scenario at once (training sampler)."""
    n = 8
    venv = make_vec(n, control_hz=1000, autoreset_mode=AutoresetMode.SAME_STEP, damper_delay_s=0.003)
    space = venv.observation_space
    obs, _ = venv.reset(seed=0)
    for k in range(5000):
        a = np.full((n, 4), (-1.0) ** (k + 1), np.float32)
        obs, r, te, tr, info = venv.step(a)
        assert np.all(np.isfinite(r))
        assert space.contains(obs)
        if "final_obs" in info:
            for i in np.flatnonzero(info["_final_obs"]):
                assert venv.single_observation_space.contains(info["final_obs"][i])


# ---------------------------------------------------------------------------------- PPO
@pytest.mark.slow  # about 8 s on a busy machine: SB3's whole loop; tests/test_ppo.py covers training in the default layer
def test_ppo_learns_on_native_vector_env():
    import torch
    from stable_baselines3 import PPO

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        venv = make_sb3_vec_env(8, seed=0)
        # one epoch per rollout: the SB3 loop (rollouts, updates, predict) on the native vector env,
        # not the optimiser, is what this checks
        model = PPO("MlpPolicy", venv, n_steps=64, batch_size=128, n_epochs=1, seed=0, device="cpu")
        model.learn(2048)
        assert model.num_timesteps == 2048
        obs = venv.reset()
        action, _ = model.predict(obs, deterministic=True)
        assert action.shape == (8, 4) and np.all(np.isfinite(action))
        venv.close()
    finally:
        torch.set_num_threads(threads)
