"""Semi-active laws run inside the kernel's control step (ridegym.physics.laws, dynamics._law_command).

* ``simulate(controller=law)`` runs a shared law in the kernel (:func:`ridegym.envs.evaluation.kernel_plan`);
  its metrics equal, bit for bit, the same law driven from Python one call per control step;
* a subclass with its own rule falls back to Python;
* the env's ``action_mode="law_residual"`` / ``"law_gains"``: zero actions are the law, +-1 scale
  its output / its gains by ``residual_ratio`` within the damping range, the checkers pass, the
  vector env equals the single envs;
* invalid settings and NaN actions are refused, the latter without changing the engine.
"""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ridegym
from ridegym import make_scenario
from ridegym.controllers.semi_active import SEMI_ACTIVE_LAWS, Skyhook
from ridegym.envs.episodes import EnvSettings
from ridegym.envs.evaluation import KERNEL_LAW_STEP_HZ, kernel_plan
from ridegym.envs.vector_env import Motorcycle5DOFVectorEnv
from ridegym.physics import dynamics as dyn
from ridegym.physics.actions import DampingRange
from ridegym.physics.metrics import METRIC_NAMES
from ridegym.physics.settings import RideSettings

ENV_ID = ridegym.ENV_ID
SCENARIO = "random_road"  # 5 s
#: the road of the comparisons at 1 kHz and above: its first second. A law driven from Python costs
#: one call per control step, so this is 1000 steps at 1 kHz (more than the whole road's 500 at
#: 100 Hz, with more switching of every law: groundhook_continuous 37 front changes against 24)
SHORT = make_scenario(SCENARIO, duration_s=1.0)
DELAYS = {"none": {}, "command": dict(damper_delay_s=0.003, delay_model="command")}
LO, HI = DampingRange().min_n_s_per_m, DampingRange().max_n_s_per_m


def make_law(key):
    cls, form = SEMI_ACTIVE_LAWS[key]
    return cls(form=form)


class PythonOnly:
    """The law behind a plain reset()/act(): no kernel_law, no act_batch, so drive() calls act
    once per control step; counts the calls."""

    def __init__(self, law):
        self.law, self.calls = law, 0

    def reset(self):
        self.law.reset()

    def act(self, observation):
        self.calls += 1
        return self.law.act(observation)


def kernel_only(key):
    """The law, with its Python act/act_batch made to fail: it can only run inside the kernel."""
    law = make_law(key)

    def refuse(*args):
        raise AssertionError("the law's Python act ran: the kernel path was not taken")

    law.act = law.act_batch = refuse
    return law


def run(controller, scenario=SHORT, **kwargs):
    return ridegym.simulate(scenario, controller=controller, record_trace=False, **kwargs).metrics


def assert_same_metrics(a, b):
    assert a["failure"] == b["failure"] == ""
    diff = {k: (a[k], b[k]) for k in METRIC_NAMES if a[k] != b[k]}
    assert not diff, diff


def damping_obs(obs):
    return np.asarray(obs[12:16], dtype=np.float64)


# ---------------------------------------------------------------------------------- simulate
@pytest.mark.parametrize("delay", sorted(DELAYS))
@pytest.mark.parametrize("hz", [100, 1000])
@pytest.mark.parametrize("key", sorted(SEMI_ACTIVE_LAWS))
def test_kernel_law_equals_python_law_bit_for_bit(key, hz, delay):
    road = make_scenario(SCENARIO) if hz == 100 else SHORT
    wrapped = PythonOnly(make_law(key))
    python = run(wrapped, road, control_hz=hz, **DELAYS[delay])
    kernel = run(kernel_only(key), road, control_hz=hz, **DELAYS[delay])
    assert wrapped.calls == road.duration_s * hz  # one Python call per control step on that path
    assert_same_metrics(kernel, python)


def test_kernel_law_equals_python_law_under_thesis_delay_model():
    kw = dict(control_hz=1000, damper_delay_s=0.003, delay_model="thesis")
    assert_same_metrics(run(kernel_only("groundhook_on_off"), **kw), run(PythonOnly(make_law("groundhook_on_off")), **kw))


def test_law_at_physics_rate_runs_in_kernel_and_rate_matters():
    road = make_scenario(SCENARIO, duration_s=0.5)  # 5000 control steps at 10 kHz, one Python call each
    fast = run(kernel_only("skyhook_on_off"), road, control_hz=10_000)
    slow = run(kernel_only("skyhook_on_off"), road, control_hz=1000)
    for m in (fast, slow):
        assert m["failure"] == "" and all(math.isfinite(m[k]) for k in METRIC_NAMES)
    assert fast["average_grip_index"] != slow["average_grip_index"]
    assert_same_metrics(fast, run(PythonOnly(make_law("skyhook_on_off")), road, control_hz=10_000))
    # the engine steps at KERNEL_LAW_STEP_HZ and the law updates every substep
    settings, action_map, _, reward_scale = kernel_plan([make_law("skyhook_on_off")], RideSettings(control_hz=10_000))
    assert settings.control_hz == KERNEL_LAW_STEP_HZ and action_map[0] == dyn.MAP_LAW_RESIDUAL and action_map[2] == 1
    assert reward_scale == 10_000 / KERNEL_LAW_STEP_HZ


def test_kernel_law_return_is_the_one_summed_at_its_rate():
    from ridegym.envs.episodes import EnvSettings
    from ridegym.envs.evaluation import evaluate_controllers

    law = make_law("skyhook_on_off")
    settings = EnvSettings(control_hz=1000)
    kernel = evaluate_controllers(lambda: law, [SHORT], settings)[0]
    python = evaluate_controllers(lambda: PythonOnly(law), [SHORT], settings)[0]
    assert kernel["average_grip_index"] == python["average_grip_index"]
    assert kernel["return"] == pytest.approx(python["return"], rel=1e-9)


def test_subclass_with_its_own_rule_runs_in_python():
    class Inverted(Skyhook):
        def is_on(self, r, v_w, v_b, a_b):
            return v_b * (v_b - v_w) < 0.0

    law = Inverted(form="on_off")
    assert law.kernel_law() is None and make_law("skyhook_on_off").kernel_law() is not None
    assert kernel_plan([law], RideSettings())[1] is None
    own = run(law, control_hz=1000)
    assert_same_metrics(own, run(PythonOnly(Inverted(form="on_off")), control_hz=1000))
    assert own["average_grip_index"] != run(make_law("skyhook_on_off"), control_hz=1000)["average_grip_index"]


# ---------------------------------------------------------------------------------- env: law modes
def episode(env, action, seed=0):
    """Observations (first: the reset's) and the final info of one episode at a fixed action."""
    obs, _ = env.reset(seed=seed)
    observations, done, info = [obs], False, {}
    while not done:
        obs, _, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
        observations.append(obs)
        done = terminated or truncated
    return np.array(observations), info


@pytest.mark.parametrize("mode", ["law_residual", "law_gains"])
def test_zero_actions_are_the_law_itself(mode):
    env = gymnasium.make(ENV_ID, scenario=SCENARIO, action_mode=mode, inner_law="skyhook_on_off", inner_law_hz=1000)
    _, info = episode(env, np.zeros(4))
    assert info["failure"] == ""
    assert_same_metrics(info["episode_metrics"], run(make_law("skyhook_on_off"), SCENARIO, control_hz=1000))
    assert env.unwrapped.episode_metrics()["average_grip_index"] == info["episode_metrics"]["average_grip_index"]


@pytest.mark.parametrize("key", ["skyhook_on_off", "groundhook_continuous"])
def test_residual_actions_scale_the_laws_damping(key):
    """Law once per control step (inner_law_hz = control_hz), so each step's command is the law's
    from the previous observation: 0 gives it exactly, +1 gives min(4 c, hi), -1 max(c / 4, lo)."""
    law = make_law(key)
    env = gymnasium.make(ENV_ID, scenario=SCENARIO, action_mode="law_residual", inner_law=key, inner_law_hz=100)
    scale = env.unwrapped.engine.packed[dyn.P_DAMPSCALE]
    corner_scale = np.array([scale, scale, 1.0, 1.0])
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    firmer = 0
    for step in range(300):
        a = np.full(4, float(step % 3 - 1)) if step < 90 else rng.choice([-1.0, 0.0, 1.0], 4)  # each damper its own
        c = law.act(obs)
        obs, _, terminated, truncated, _ = env.step(a.astype(np.float32))
        assert not (terminated or truncated)
        expected = np.clip(c * 4.0 ** a, LO, HI)
        command = env.unwrapped.engine.command[0]
        np.testing.assert_allclose(command, expected, rtol=1e-12)
        np.testing.assert_array_equal(damping_obs(obs), np.float32(command * corner_scale))
        np.testing.assert_array_equal(command[a == 0.0], c[a == 0.0])
        firm = a == 1.0
        assert np.all(command[firm] >= c[firm]) and np.all(damping_obs(obs)[firm] >= np.float32(c * corner_scale)[firm])
        firmer += int(np.any(command[firm] > c[firm]))
    assert firmer > 0


def test_gain_actions_scale_the_laws_gains_within_the_damping_range():
    """law_gains: actions (gain_f, off_f, gain_r, off_r) scale the law's own gains by
    residual_ratio ** a, clipped to the range; the law then runs on them. Law once per step
    (inner_law_hz = control_hz), so each step's command is the law's from the previous observation."""
    g_f, g_r, o_f, o_r = 2259.5, 1721.8, 790.1, 836.4
    env = gymnasium.make(ENV_ID, scenario=SCENARIO, action_mode="law_gains", inner_law="skyhook_on_off",
                         inner_law_hz=100, inner_law_settings=(g_f, g_r, o_f, o_r, 1.0))
    scale = env.unwrapped.engine.packed[dyn.P_DAMPSCALE]
    corner_scale = np.array([scale, scale, 1.0, 1.0])
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=0)
    for _ in range(300):
        a = rng.uniform(-1.0, 1.0, 4).astype(np.float32)
        f = np.exp(a.astype(np.float64) * math.log(4.0))
        law = Skyhook(np.clip([g_f * f[0], g_r * f[2]], LO, HI), np.clip([o_f * f[1], o_r * f[3]], LO, HI), "on_off")
        expected = law.act(obs)
        obs, _, terminated, truncated, _ = env.step(a)
        assert not (terminated or truncated)
        command = env.unwrapped.engine.command[0]
        np.testing.assert_allclose(command, expected, rtol=1e-12)
        np.testing.assert_array_equal(damping_obs(obs), np.float32(command * corner_scale))
        assert LO <= command.min() and command.max() <= HI


@pytest.mark.parametrize(("a", "value"), [(-1.0, LO), (1.0, HI)])
def test_extreme_gain_actions_saturate_at_the_range(a, value):
    """With residual_ratio 100 every gain and off value of the law lands beyond the range at
    +-1: whatever the law decides, all four dampers sit at the bound (front times the caster factor)."""
    env = gymnasium.make(ENV_ID, scenario=SCENARIO, action_mode="law_gains", inner_law="groundhook_on_off",
                         residual_ratio=100.0)
    scale = env.unwrapped.engine.packed[dyn.P_DAMPSCALE]
    observations, info = episode(env, np.full(4, a))
    assert info["failure"] == ""
    expected = np.float32(np.array([scale, scale, 1.0, 1.0]) * value)
    np.testing.assert_array_equal(observations[1:, 12:16], np.broadcast_to(expected, (len(observations) - 1, 4)))


def test_equal_front_gain_and_off_hold_the_front_constant():
    """A law whose front gain equals its front off value, under equal front actions: the front is
    that one scaled value however the law switches; the rear still switches."""
    env = gymnasium.make(ENV_ID, scenario=SCENARIO, action_mode="law_gains", inner_law="skyhook_on_off",
                         inner_law_settings=(3000.0, 2500.0, 3000.0, 600.0, 1.0))
    scale = env.unwrapped.engine.packed[dyn.P_DAMPSCALE]
    c_front = min(max(3000.0 * math.exp(float(np.float32(0.3)) * math.log(4.0)), LO), HI)
    rear = set()
    env.reset(seed=0)
    for _ in range(300):
        obs, *_ = env.step(np.array([0.3, 0.3, 0.0, 0.0], dtype=np.float32))
        command = env.unwrapped.engine.command[0]
        assert command[0] == command[1] and obs[12] == obs[13]
        np.testing.assert_allclose(command[:2], c_front, rtol=1e-12)
        assert obs[12] == np.float32(command[0] * scale)
        rear.add(float(command[2]))
    assert rear == {2500.0, 600.0}


@pytest.mark.parametrize("mode", ["law_gains", "law_residual"])
def test_gymnasium_env_checker_passes_in_law_modes(mode):
    env = gymnasium.make(ENV_ID, action_mode=mode, inner_law="hybrid_continuous", inner_law_hz=500)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def test_vector_env_equals_single_envs_in_law_gains_mode():
    n = 4
    venv = Motorcycle5DOFVectorEnv(n, action_mode="law_gains", scenario=SCENARIO)
    envs = [gymnasium.make(ENV_ID, action_mode="law_gains", scenario=SCENARIO) for _ in range(n)]
    obs, _ = venv.reset(seed=7)
    singles = [env.reset(seed=7 + i)[0] for i, env in enumerate(envs)]
    np.testing.assert_array_equal(obs, np.array(singles))
    rng = np.random.default_rng(2)
    for step in range(500):
        actions = rng.uniform(-1.0, 1.0, (n, 4)).astype(np.float32)
        obs, reward, terminated, truncated, info = venv.step(actions)
        for i, env in enumerate(envs):
            o, r, te, tr, single_info = env.step(actions[i])
            assert obs[i].tobytes() == o.tobytes() and reward[i] == r
            assert (terminated[i], truncated[i]) == (te, tr) == (False, step == 499)
            if tr:
                assert_same_metrics({k: info["episode_metrics"][k][i] for k in METRIC_NAMES} | {"failure": ""},
                                    single_info["episode_metrics"])
    assert truncated.all()


# ---------------------------------------------------------------------------------- refusals
@pytest.mark.parametrize(("kwargs", "field"), [
    (dict(action_mode="bogus"), "action_mode"),
    (dict(action_mode="law_gains", inner_law="nope"), "inner_law"),
    (dict(action_mode="law_gains", inner_law_hz=150), "inner_law_hz"),  # control_hz 100
    (dict(action_mode="law_residual", inner_law_hz=250), "inner_law_hz"),  # divides physics_hz, not a multiple
    (dict(action_mode="law_gains", inner_law_hz=20_000), "inner_law_hz"),  # above physics_hz
    (dict(action_mode="law_gains", inner_law_hz=50), "inner_law_hz"),  # below control_hz
    (dict(action_mode="law_residual", residual_ratio=1.0), "residual_ratio"),
    (dict(action_mode="law_residual", residual_ratio=200), "residual_ratio"),
    (dict(action_mode="law_residual", inner_law_settings=(2000.0, -1.0, 500.0, 500.0, 1.0)), "inner_law_settings"),
])
def test_invalid_law_settings_raise_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        EnvSettings(**kwargs)
    with pytest.raises(ValueError, match=field):
        gymnasium.make(ENV_ID, **kwargs)


def test_inner_law_rate_is_not_read_in_damping_mode():
    assert EnvSettings(action_mode="damping", inner_law_hz=150).inner_law_hz == 150
    gymnasium.make(ENV_ID, inner_law_hz=150).reset(seed=0)


@pytest.mark.parametrize("mode", ["law_gains", "law_residual"])
def test_nan_action_raises_and_changes_nothing(mode):
    env = gymnasium.make(ENV_ID, scenario=SCENARIO, action_mode=mode, damper_delay_s=0.003)
    twin = gymnasium.make(ENV_ID, scenario=SCENARIO, action_mode=mode, damper_delay_s=0.003)
    for e in (env, twin):
        e.reset(seed=0)
        for _ in range(3):
            e.step(np.full(4, 0.2, dtype=np.float32))
    engine = env.unwrapped.engine
    before = engine.snapshot(0)
    steps = env.unwrapped._batch.steps.copy()
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([0.1, np.nan, 0.0, 0.0], dtype=np.float32))
    after = engine.snapshot(0)
    for name in ("state", "command", "delay_buf", "wk_state", "acc", "block"):
        np.testing.assert_array_equal(getattr(after, name), getattr(before, name), err_msg=name)
    assert (after.status, after.delay_pos) == (before.status, before.delay_pos)
    np.testing.assert_array_equal(env.unwrapped._batch.steps, steps)
    # and the episode goes on as if the NaN had never been sent
    a = np.full(4, -0.4, dtype=np.float32)
    assert env.step(a)[0].tobytes() == twin.step(a)[0].tobytes()
