"""Property-based fuzzing (hypothesis) of the env and the kernel.

Random vehicle parameters inside their valid ranges (masses, pitch inertia, springs, tyre rates,
tyre damping, bump stops and pad friction +-50 % around the thesis's defaults; CoG height and
caster +-20 %; wheelbase 0.84-1.68 m with the CoG at 35-50 % of it; both bank models, every
pitch inertia model, caster projection on and off), random scenarios (the seeded training sampler,
its held-out split and the named scenarios, shortened), random settings (control rate 50 /
100 / 250 / 1000 Hz, damper delay 0 / 3 / 12 ms, valve lag, both observation kinds, damping
ranges and mappings) and random action programmes (uniform, bang-bang -1/+1 at every step,
random extremes, constant -1 / +1, out-of-range values up to +-inf, hypothesis-drawn cycles).

Properties, checked at every step: observation, reward and reward components finite, the
observation inside ``env.observation_space``; a terminated episode names a known failure
reason and its last observation is finite; the end-of-episode metrics are finite. The kernel is
also fuzzed directly through ``ridegym.simulate`` with fixed damping of 0-50 000 N s/m.

Kept bounded: 15-40 examples per test, short episodes, no deadline (the whole file runs in
well under a minute on two cores). ``RIDEGYM_FUZZ_SCALE=50`` multiplies the example counts
for a long run (docs/RELIABILITY.md).
"""

from __future__ import annotations

import math
import os

import gymnasium
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import ridegym
from ridegym.physics.actions import DampingRange, action_to_damping
from ridegym.physics.dynamics import DELAY_MODELS, FAILURE_REASONS
from ridegym.physics.metrics import GRIP_FIELDS, METRIC_NAMES
from ridegym.physics.params import BANK_MODELS, PITCH_INERTIA_MODELS, VehicleParams

ENV_ID = ridegym.ENV_ID
KNOWN_FAILURES = frozenset(FAILURE_REASONS.values()) - {""}
DEFAULTS = VehicleParams()

# fields scaled by 0.5-1.5 around the thesis default
SCALED_50 = (
    "sprung_mass_kg", "front_unsprung_mass_kg", "rear_unsprung_mass_kg",
    "thesis_pitch_inertia_kg_m2", "pitch_radius_of_gyration_m",
    "fork_spring_left_n_per_m", "fork_spring_right_n_per_m", "rear_spring_n_per_m",
    "front_tyre_stiffness_n_per_m", "rear_tyre_stiffness_n_per_m",
    "front_tyre_damping_n_s_per_m", "rear_tyre_damping_n_s_per_m",
    "bump_stop_stiffness_n_per_m", "bump_stop_damping_n_s_per_m",
    "brake_pad_friction",
)
# geometry scaled by 0.8-1.2 (the wheelbase separately, see vehicle_params)
SCALED_20 = ("cog_height_m", "caster_angle_deg")
# wheelbase 0.84-1.68 m (0.6-1.2 x the thesis's 1.4 m): short bikes once let the pitch rate pass
# its observation bound (see test_short_wheelbase_pitch_rate_stays_in_observation_space)
WHEELBASE_FACTOR = (0.6, 1.2)

# RIDEGYM_FUZZ_SCALE=50 multiplies every example count (a long fuzz run; see docs/RELIABILITY.md)
SCALE = max(1, int(os.environ.get("RIDEGYM_FUZZ_SCALE", "1")))


def bounded(n: int) -> settings:
    return settings(max_examples=n * SCALE, deadline=None, suppress_health_check=[HealthCheck.too_slow])


FUZZ = bounded(40)
KERNEL_FUZZ = bounded(30)


# ---------------------------------------------------------------------------------- strategies
@st.composite
def vehicle_params(draw) -> VehicleParams:
    changes: dict[str, object] = {}
    for name in SCALED_50:
        changes[name] = getattr(DEFAULTS, name) * draw(st.floats(0.5, 1.5))
    for name in SCALED_20:
        changes[name] = getattr(DEFAULTS, name) * draw(st.floats(0.8, 1.2))
    wheelbase = DEFAULTS.wheelbase_m * draw(st.floats(*WHEELBASE_FACTOR))
    front_share = draw(st.floats(0.35, 0.5))  # thesis: 0.6 / 1.4 = 0.43
    changes["cog_to_front_axle_m"] = wheelbase * front_share
    changes["cog_to_rear_axle_m"] = wheelbase * (1.0 - front_share)
    changes["bank_model"] = draw(st.sampled_from(BANK_MODELS))
    changes["pitch_inertia_model"] = draw(st.sampled_from(PITCH_INERTIA_MODELS))
    changes["caster_projection"] = draw(st.booleans())
    changes["brake_pro_dive"] = draw(st.booleans())
    changes["tyre_contact"] = draw(st.sampled_from(("point", "enveloping")))
    return DEFAULTS.replace(**changes)


@st.composite
def scenarios(draw, max_duration_s: float = 2.0):
    """A Scenario: from the training sampler (either split, seeded) or a named one, shortened."""
    duration = draw(st.floats(0.2, max_duration_s))
    source = draw(st.sampled_from(("training", "held_out", "named")))
    if source == "named":
        name = draw(st.sampled_from(ridegym.SCENARIO_NAMES))
        return ridegym.make_scenario(name, duration_s=duration)
    seed = draw(st.integers(0, 2**32 - 1))
    sampler = ridegym.TrainingSampler(duration_s=duration, split="train" if source == "training" else "held_out")
    return sampler.sample(np.random.default_rng(seed))


ACTION_KINDS = ("uniform", "bang_bang", "extremes", "min", "max", "out_of_range", "cycle")


@st.composite
def action_programmes(draw):
    """(kind, seed, cycle): how actions are generated step by step (see :func:`action_at`)."""
    kind = draw(st.sampled_from(ACTION_KINDS))
    seed = draw(st.integers(0, 2**31 - 1))
    cycle = None
    if kind == "cycle":
        value = st.one_of(st.floats(-1.0, 1.0), st.sampled_from([-1.0, 1.0, -2.5, 7.0, math.inf, -math.inf]))
        cycle = draw(st.lists(st.lists(value, min_size=4, max_size=4), min_size=1, max_size=8))
        cycle = np.array(cycle, dtype=np.float64)
    return kind, seed, cycle


def action_at(kind: str, k: int, rng: np.random.Generator, cycle: np.ndarray | None) -> np.ndarray:
    if kind == "uniform":
        return rng.uniform(-1.0, 1.0, 4).astype(np.float32)
    if kind == "bang_bang":  # every coefficient switches -1 <-> +1 at every step
        return np.full(4, -1.0 if k % 2 == 0 else 1.0, np.float32)
    if kind == "extremes":  # each coefficient at a random end of the range
        return rng.choice(np.array([-1.0, 1.0], np.float32), 4)
    if kind == "min":
        return np.full(4, -1.0, np.float32)
    if kind == "max":
        return np.full(4, 1.0, np.float32)
    if kind == "out_of_range":  # clipped by the env
        a = rng.uniform(-50.0, 50.0, 4)
        a[rng.random(4) < 0.1] = np.inf
        a[rng.random(4) < 0.1] = -np.inf
        return a
    assert cycle is not None
    return cycle[k % len(cycle)]


env_settings = st.fixed_dictionaries({
    "control_hz": st.sampled_from([50, 100, 250, 1000]),
    "damper_delay_s": st.sampled_from([0.0, 0.003, 0.012]),
    "delay_model": st.sampled_from(DELAY_MODELS),
    "valve_lag_s": st.sampled_from([0.0, 0.001, 0.005]),
    "observation": st.sampled_from(["sensors", "full"]),
    "objective": st.sampled_from(["average", "front", "rear"]),
    "comfort_weight": st.sampled_from([0.0, 0.5]),
    "damping_range": st.one_of(
        st.just(DampingRange()),
        st.builds(DampingRange, st.floats(50.0, 1000.0), st.floats(5_000.0, 50_000.0),
                  st.sampled_from(["log", "linear"])),
    ),
})


# ---------------------------------------------------------------------------------- helpers
def assert_finite_metrics(m: dict) -> None:
    """Every metric finite; a failed episode as ``simulate()`` marks it (the one failure rule:
    ``failed``, ``score`` 0, grip indexes 0 and their raw figures ``*_before_failure``) too."""
    if m.get("failed") is True:
        assert m["score"] == 0.0 and all(m[k] == 0.0 for k in GRIP_FIELDS), m
        assert all(np.isfinite(m[k + "_before_failure"]) for k in GRIP_FIELDS), m
    bad = {k: m[k] for k in METRIC_NAMES if not np.isfinite(m[k])}
    assert not bad, f"non-finite metrics {bad}"


def run_episode(env, scenario, programme, seed):
    """Run one episode to its end, checking the per-step properties; return (steps, info, terminated)."""
    kind, action_seed, cycle = programme
    space = env.observation_space
    obs, info = env.reset(seed=seed, options={"scenario": scenario})
    assert np.all(np.isfinite(obs)), obs
    assert space.contains(obs), obs
    rng = np.random.default_rng(action_seed)
    k = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(action_at(kind, k, rng, cycle))
        k += 1
        assert obs.dtype == np.float32 and obs.shape == space.shape
        assert np.all(np.isfinite(obs)), (k, obs)
        outside = ~((obs >= space.low) & (obs <= space.high))
        assert space.contains(obs), (k, np.flatnonzero(outside), obs[outside], space.high[outside])
        assert isinstance(reward, float) and math.isfinite(reward), (k, reward)
        assert reward <= 0.0
        for key in ("reward_front", "reward_rear", "reward_comfort"):
            assert math.isfinite(info[key]), (k, key, info[key])
        assert not (terminated and truncated)
        if terminated or truncated:
            return k, info, terminated
        assert k < 100_000, "episode never ended"


# ---------------------------------------------------------------------------------- env fuzz
@FUZZ
@given(params=vehicle_params(), scenario=scenarios(), programme=action_programmes(), kw=env_settings,
       seed=st.integers(0, 2**31 - 1))
@pytest.mark.slow
def test_env_episode_properties(params, scenario, programme, kw, seed):
    env = gymnasium.make(ENV_ID, params=params, scenario=scenario, **kw)
    try:
        steps, info, terminated = run_episode(env, scenario, programme, seed)
    finally:
        env.close()
    event(f"end: {info['failure'] or 'truncated'}")
    event(f"actions: {programme[0]}")
    metrics = info["episode_metrics"]
    assert_finite_metrics(metrics)
    assert metrics["failure"] == info["failure"]
    if terminated:
        assert info["failure"] in KNOWN_FAILURES, info["failure"]
    else:
        assert info["failure"] == ""
        # the episode covers the scenario exactly: round(duration * 10 kHz) substeps, the last
        # control step cut short if the duration is not a whole number of control periods
        assert metrics["duration_s"] == pytest.approx(scenario.duration_s, abs=0.5e-4 + 1e-9)
    assert metrics["duration_s"] <= scenario.duration_s + 0.5e-4 + 1e-9


@FUZZ
@given(params=vehicle_params(), programme=action_programmes(), kw=env_settings, seed=st.integers(0, 2**31 - 1))
def test_env_training_sampler_properties(params, programme, kw, seed):
    """The env's own training sampler draws the scenario from the reset seed (short episodes)."""
    sampler = ridegym.TrainingSampler(duration_s=1.0)
    env = gymnasium.make(ENV_ID, params=params, scenario=sampler, **kw)
    try:
        kind, action_seed, cycle = programme
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(action_seed)
        k, done = 0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(action_at(kind, k, rng, cycle))
            k += 1
            assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs), (k, obs)
            assert math.isfinite(reward)
            done = terminated or truncated
        event(f"end: {info['failure'] or 'truncated'}")
        assert_finite_metrics(info["episode_metrics"])
        assert (info["failure"] in KNOWN_FAILURES) if terminated else info["failure"] == ""
    finally:
        env.close()


@bounded(20)
@given(params=vehicle_params(), seed=st.integers(0, 2**31 - 1), delay=st.sampled_from([0.0, 0.003, 0.012]),
       control_hz=st.sampled_from([50, 100, 250, 1000]), n=st.integers(2, 8))
def test_vector_env_bang_bang_properties(params, seed, delay, control_hz, n):
    """The native vector env (SAME_STEP autoreset) under bang-bang and random extremes."""
    from gymnasium.vector import AutoresetMode

    venv = gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", params=params,
                              scenario=ridegym.TrainingSampler(duration_s=0.5), damper_delay_s=delay,
                              control_hz=control_hz, autoreset_mode=AutoresetMode.SAME_STEP)
    single = venv.single_observation_space
    rng = np.random.default_rng(seed)
    obs, _ = venv.reset(seed=seed)
    ends = 0
    for k in range(int(1.2 * 0.5 * control_hz)):  # past the first episode end
        a = np.full((n, 4), -1.0 if k % 2 == 0 else 1.0, np.float32)
        a[1::2] = rng.choice(np.array([-1.0, 1.0], np.float32), (len(a[1::2]), 4))
        obs, reward, terminated, truncated, info = venv.step(a)
        assert np.all(np.isfinite(obs)) and venv.observation_space.contains(obs), k
        assert np.all(np.isfinite(reward))
        for i in np.flatnonzero(terminated | truncated):
            ends += 1
            final = info["final_info"]
            assert np.all(np.isfinite(info["final_obs"][i])) and single.contains(info["final_obs"][i])
            assert (final["failure"][i] in KNOWN_FAILURES) if terminated[i] else final["failure"][i] == ""
            assert all(np.isfinite(final["episode_metrics"][m][i]) for m in METRIC_NAMES)
    assert ends >= n
    venv.close()


# ---------------------------------------------------------------------------------- kernel fuzz
damping_values = st.lists(st.floats(0.0, 50_000.0), min_size=4, max_size=4)


@KERNEL_FUZZ
@given(params=vehicle_params(), scenario=scenarios(max_duration_s=5.0), damping=damping_values,
       delay=st.sampled_from([0.0, 0.0001, 0.003, 0.012]), valve_lag=st.sampled_from([0.0, 0.002]),
       physics_hz=st.sampled_from([10_000, 20_000]), delay_model=st.sampled_from(DELAY_MODELS))
@pytest.mark.slow
def test_kernel_fixed_damping_properties(params, scenario, damping, delay, valve_lag, physics_hz, delay_model):
    result = ridegym.simulate(scenario, damping=damping, params=params, physics_hz=physics_hz,
                              damper_delay_s=delay, valve_lag_s=valve_lag, record_trace=False, delay_model=delay_model)
    m = result.metrics
    event(f"end: {m['failure'] or 'full duration'}")
    assert_finite_metrics(m)
    assert m["failure"] in FAILURE_REASONS.values()
    # simulate() runs round(duration * physics_hz) substeps: within half a step of the duration
    assert 0.0 <= m["duration_s"] <= scenario.duration_s + 0.5 / physics_hz + 1e-9
    if m["failure"] == "":
        assert m["duration_s"] == pytest.approx(scenario.duration_s, abs=0.5 / physics_hz + 1e-9)


@bounded(15)
@given(params=vehicle_params(), scenario=scenarios(max_duration_s=1.0), damping=damping_values,
       delay_model=st.sampled_from(DELAY_MODELS))
def test_kernel_trace_is_finite_and_matches_metrics(params, scenario, damping, delay_model):
    """With a trace: every recorded row is finite; the trace stops where a failure stopped the run;
    a seated spring never pulls (its force is >= 0 at every recorded substep)."""
    result = ridegym.simulate(scenario, damping=damping, params=params, damper_delay_s=0.003, delay_model=delay_model)
    trace = result.trace
    assert np.all(np.isfinite(trace.to_numpy()))
    assert len(trace) == round(result.metrics["duration_s"] * 10_000)
    assert trace["front_spring_force_n"].min() >= 0.0 and trace["rear_spring_force_n"].min() >= 0.0


@bounded(20)
@given(params=vehicle_params(), scenario=scenarios(max_duration_s=2.0), damping=damping_values,
       delay=st.sampled_from([0.0, 0.003, 0.012]), delay_model=st.sampled_from(DELAY_MODELS),
       bank_deg=st.floats(-45.0, 45.0), brake_bar=st.floats(0.0, 14.0))
def test_no_spring_force_below_zero(params, scenario, damping, delay, delay_model, bank_deg, brake_bar):
    """Seated springs (the default) never pull, over the whole property space, a braked and banked
    start included; the start is in equilibrium wherever the statics have a solution."""
    import dataclasses

    from ridegym.physics.engine import RideEngine

    inputs = scenario.build(params.wheelbase_m)
    series = inputs.series.copy()
    series[0, 0], series[0, 1] = brake_bar, math.radians(bank_deg)  # the inputs at t = 0
    inputs = dataclasses.replace(inputs, series=series)
    n = int(round(scenario.duration_s * 10_000))
    engine = RideEngine(1, params, damper_delay_s=delay, delay_model=delay_model, trace_steps=n)
    try:
        engine.load(0, inputs, np.asarray(damping))
    except ValueError as exc:  # a start the bike cannot hold (it would flip under the brake)
        assert "no static equilibrium" in str(exc)
        return
    engine.advance(np.asarray(damping)[None, :], substeps=n)
    trace = engine.trace_frame(0)
    assert trace["front_spring_force_n"].min() >= 0.0
    assert trace["rear_spring_force_n"].min() >= 0.0


@bounded(20)
@given(seed=st.integers(0, 2**32 - 1), damping=damping_values)
def test_simulate_training_draws_are_sound(seed, damping):
    """``simulate("training", seed=...)``: the sampler's scenarios through the one-call path."""
    m = ridegym.simulate("training", damping=damping, seed=seed, record_trace=False).metrics
    assert_finite_metrics(m)
    assert m["failure"] in FAILURE_REASONS.values()


@bounded(25)
@given(action=st.lists(st.one_of(st.floats(allow_nan=False), st.sampled_from([-1.0, 1.0])), min_size=4, max_size=4),
       rng=st.one_of(st.just(DampingRange()),
                     st.builds(DampingRange, st.floats(1.0, 1000.0), st.floats(2_000.0, 1e5),
                               st.sampled_from(["log", "linear"]))))
def test_action_mapping_is_clipped_and_matches_the_kernel(action, rng):
    """Any non-NaN action (incl. +-inf) maps into the damping range, and the kernel's in-loop map
    gives the same damping as ``ridegym.action_to_damping``."""
    c = action_to_damping(np.array(action), rng)
    assert np.all(np.isfinite(c))
    assert np.all(c >= rng.min_n_s_per_m * (1 - 1e-12)) and np.all(c <= rng.max_n_s_per_m * (1 + 1e-12))
    env = gymnasium.make(ENV_ID, scenario=ridegym.make_scenario("step", duration_s=0.05), damping_range=rng)
    env.reset(seed=0)
    env.step(np.array(action))
    np.testing.assert_allclose(env.unwrapped.engine.command[0], c, rtol=1e-12)
    env.close()


# ---------------------------------------------------------------------------------- found by fuzzing
# found by this file's fuzz before commit 4748706: the observation space bounded the pitch rate at
# 20 rad/s while the kernel only ended an episode at |pitch rate| * wheelbase > 25 m/s, so a bike
# with a wheelbase under 1.25 m could end on an observation outside the space (20.18 rad/s here,
# L = 1.225 m); fixed in 4748706 (MAX_PITCH_RATE_RAD_PER_S checked by the kernel)
def test_short_wheelbase_pitch_rate_stays_in_observation_space():
    params = VehicleParams(cog_to_front_axle_m=0.525, cog_to_rear_axle_m=0.7,
                           pitch_inertia_model="radius_of_gyration", pitch_radius_of_gyration_m=0.275)
    env = gymnasium.make(ENV_ID, params=params, scenario=ridegym.TrainingSampler(duration_s=1.0), control_hz=50,
                         damper_delay_s=0.012)
    space = env.observation_space
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(rng.uniform(-1.0, 1.0, 4).astype(np.float32))
        done = terminated or truncated
        assert space.contains(obs), f"pitch rate {obs[7]} rad/s outside +-{space.high[7]}"
    env.close()


@bounded(20)
@given(wheelbase=st.floats(0.8, 1.25), front_share=st.floats(0.35, 0.5), k=st.floats(0.2, 0.35),
       programme=action_programmes(), delay=st.sampled_from([0.003, 0.012]),
       control_hz=st.sampled_from([50, 100, 1000]), seed=st.integers(0, 2**31 - 1))
def test_short_light_bikes_stay_in_observation_space(wheelbase, front_share, k, programme, delay, control_hz, seed):
    """Where the pitch-rate bug lived: short wheelbase, small pitch inertia, long damper delay."""
    params = VehicleParams(cog_to_front_axle_m=wheelbase * front_share, cog_to_rear_axle_m=wheelbase * (1 - front_share),
                           pitch_inertia_model="radius_of_gyration", pitch_radius_of_gyration_m=k)
    scenario = ridegym.TrainingSampler(duration_s=1.0).sample(np.random.default_rng(seed))
    env = gymnasium.make(ENV_ID, params=params, scenario=scenario, control_hz=control_hz, damper_delay_s=delay)
    try:
        _, info, terminated = run_episode(env, scenario, programme, seed)
    finally:
        env.close()
    event(f"end: {info['failure'] or 'truncated'}")
    assert_finite_metrics(info["episode_metrics"])
    assert (info["failure"] in KNOWN_FAILURES) if terminated else info["failure"] == ""


# found by this file before commit 4748706: the env always stepped whole control periods, so a 0.333 s
# episode at 50 Hz ran 0.34 s while simulate() stopped at 0.333 s; fixed in 4748706 (end_step)
def test_env_and_simulate_cover_the_same_duration():
    scenario = ridegym.make_scenario("random_road", duration_s=0.333)

    class Zero:
        def reset(self):
            pass

        def act(self, observation):
            return action_to_damping(np.zeros(4))

    env = gymnasium.make(ENV_ID, scenario=scenario, control_hz=50)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(4, np.float32))
        done = terminated or truncated
    sim = ridegym.simulate(scenario, controller=Zero(), control_hz=50, record_trace=False).metrics
    assert info["episode_metrics"]["duration_s"] == pytest.approx(sim["duration_s"])
    assert info["episode_metrics"]["average_grip_index"] == pytest.approx(sim["average_grip_index"])
