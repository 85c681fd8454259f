"""Benchmark ridegym's environments: single env vs Gymnasium classics, the native vector env vs
the bare physics loop, and SB3 PPO training throughput on the native vector env vs DummyVecEnv.

Prints three tables (stdout only, no files); every figure comes from this one run, and each is
also given as a ratio to its reference measured in the same run:

1. single env steps per second (100 Hz control, 10 kHz physics, ``gymnasium.make``) beside
   ``Pendulum-v1`` and ``CartPole-v1`` (also ``gymnasium.make``). Every env steps through the same
   number of pre-generated random actions (``action_space.sample()`` drawn before the timed loop)
   in blocks of 1000 steps, the envs taking turns, and is reset when an episode ends; figures
   with and without the reset time. Target: ridegym
   >= 1.0 x Pendulum-v1. Below target, where the time of one step goes (component timings and a
   cProfile listing).
2. the native vector env (NEXT_STEP autoreset, training sampler) at N = 1, 16, 64, 256: env steps
   and physics substeps per second over two whole episodes, beside the kernel alone
   (``RideEngine.advance``: no actions, rewards, observations or resets) and the bare minimal
   numba loop of ``scripts/bench_physics.py`` (same equations and road lookup, nothing else), both
   called once per 100 Hz control step like the env, on one thread; the env also with
   ``num_threads=2`` (``--vector-threads``), whose ratio is also given per core.
3. SB3 PPO (``MlpPolicy``, the same settings) learning on ``make_sb3_vec_env(8)`` against a
   ``DummyVecEnv`` of 8 ``gymnasium.make`` envs, torch on one thread.

Usage: ``python scripts/bench_env.py [--repeats 5] [--single-steps 20000] [--ppo-steps 4096]``.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import platform
import pstats
import statistics
import sys
import time
from dataclasses import dataclass

import gymnasium
import numpy as np

import ridegym
from ridegym.physics.actions import action_to_damping
from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M, RideEngine
from ridegym.physics.roads import ROAD_DX_M


@dataclass
class Args:
    repeats: int = 5
    """timed repeats of the vector-env measurements (round-robin over N)"""
    single_steps: int = 20_000
    """steps per single env (timed in blocks of 1000, the envs taking turns)"""
    vector_sizes: str = "1,16,64,256"
    """numbers of sub-envs of the native vector env"""
    vector_threads: str = "1,2"
    """numba threads of the native vector env (num_threads); each count > 1 is run beside 1"""
    vector_steps: int = 1000
    """control steps per vector-env measurement (1000 = two 5 s episodes at 100 Hz)"""
    ppo_steps: int = 4096
    """PPO timesteps per training measurement"""
    ppo_repeats: int = 2
    """PPO measurements per VecEnv kind (alternating)"""
    ppo_num_envs: int = 8
    """sub-envs in both PPO VecEnvs"""
    statistic: str = "best"
    """which repeat each figure reports: best (shortest time: robust on a shared machine) or median"""
    seed: int = 0
    """seed of the envs, the actions and PPO"""
    profile: str = "auto"
    """where the single env's step time goes: auto (only below the Pendulum target), always, never"""
    skip_ppo: bool = False
    """leave out the PPO table"""


def parse_args() -> Args:
    from ridegym.core.field_flags import add_field_flags

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_field_flags(parser, Args)  # help: the string under each field
    return Args(**vars(parser.parse_args()))


args = parse_args()
ENV_ID = ridegym.ENV_ID
import torch  # noqa: E402  (after argparse so --help is quick)

torch.set_num_threads(1)
affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
print(f"ridegym {ridegym.__version__}, gymnasium {gymnasium.__version__}, numpy {np.__version__}, "
      f"torch {torch.__version__} ({torch.get_num_threads()} thread); python {platform.python_version()}, "
      f"{platform.machine()}, {affinity} cores available")
if args.statistic not in ("best", "median"):
    raise SystemExit(f"--statistic must be 'best' or 'median', got {args.statistic!r}")
pick = min if args.statistic == "best" else statistics.median  # applied to times
print(f"each figure: the {args.statistic} of its round-robin repeats (blocks); all figures from this run; "
      f"load average at start {os.getloadavg()[0]:.1f}\n")

# the bare minimal numba loop (another script); fall back to the kernel itself if it is absent
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
try:
    from bench_physics import bare_advance, bare_advance_plain

    BARE_NAME = "bare numba loop (scripts/bench_physics.py; with the kernel's fastmath flags, and as plain @njit)"
except ImportError:
    bare_advance = bare_advance_plain = None
    BARE_NAME = "dynamics.advance on a RideEngine (bench_physics.py absent: kernel is the reference)"


# ----------------------------------------------------------------------------- 1. single env
def single_env_block(env, actions) -> tuple[float, float, int]:
    """Step through ``actions`` (the episode carries on from the last block), resetting at
    episode ends: (total s, of which reset s, resets)."""
    reset_s, resets = 0.0, 0
    step = env.step
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            t1 = time.perf_counter()
            env.reset()
            reset_s += time.perf_counter() - t1
            resets += 1
    return time.perf_counter() - t0, reset_s, resets


def pre_generated_actions(env, n: int, seed: int) -> list:
    env.action_space.seed(seed)
    return [env.action_space.sample() for _ in range(n)]


# every env runs the same number of steps in blocks of BLOCK, the envs taking turns block by
# block (so a slow patch of a shared machine hits them alike); a block of 1000 steps holds two
# whole ridegym episodes (500 steps) and five Pendulum ones (200), so resets are in proportion
BLOCK = 1000
n_blocks = max(1, args.single_steps // BLOCK)
single_envs = {
    "ridegym (gymnasium.make)": gymnasium.make(ENV_ID),
    "ridegym (env.unwrapped, no wrappers)": gymnasium.make(ENV_ID).unwrapped,
    "Pendulum-v1": gymnasium.make("Pendulum-v1"),
    "CartPole-v1": gymnasium.make("CartPole-v1"),
}
single_actions = {name: pre_generated_actions(env, n_blocks * BLOCK, args.seed) for name, env in single_envs.items()}
for name, env in single_envs.items():  # warm-up (numba kernels from the cache, first resets)
    env.reset(seed=args.seed)
    single_env_block(env, single_actions[name][:BLOCK])
    env.reset(seed=args.seed)
single_blocks: dict[str, list] = {name: [] for name in single_envs}
for b in range(n_blocks):
    for name, env in single_envs.items():
        single_blocks[name].append(single_env_block(env, single_actions[name][b * BLOCK:(b + 1) * BLOCK]))

single = {}
for name, blocks in single_blocks.items():
    total = pick(t for t, _, _ in blocks)
    step_only = pick(t - rs for t, rs, _ in blocks)
    resets = sum(n for _, _, n in blocks)
    reset_ms = sum(rs for _, rs, _ in blocks) / max(resets, 1) * 1000
    single[name] = (BLOCK / total, BLOCK / step_only, resets, reset_ms)
ref = single["Pendulum-v1"]
print(f"1. Single env, {n_blocks * BLOCK} pre-generated random actions each, timed in {n_blocks} blocks of {BLOCK} "
      f"steps taken in turn ({args.statistic} block); ridegym: default training scenario, 100 Hz control, "
      f"10 kHz physics")
print(f"{'env':38} {'steps/s':>10} {'x Pendulum':>11} {'steps/s excl. reset':>20} {'x Pendulum':>11} "
      f"{'resets':>7} {'ms/reset':>9}")
for name, (sps, sps_step, resets, reset_ms) in single.items():
    print(f"{name:38} {sps:>10,.0f} {sps / ref[0]:>11.2f} {sps_step:>20,.0f} {sps_step / ref[1]:>11.2f} "
          f"{resets:>7} {reset_ms:>9.3f}")
ratio = single["ridegym (gymnasium.make)"][0] / ref[0]
print(f"target: ridegym >= 1.0 x Pendulum-v1 -> {'met' if ratio >= 1.0 else 'NOT met'} ({ratio:.2f} x)\n")


# ----------------------------------------------------------------------------- 1b. where the time goes
def per_call_us(parts: dict, n: int, setup=None, chunk: int = 400) -> dict:
    """Microseconds per call of each ``parts[label]()``, timed round-robin in chunks of ``chunk``
    calls (``setup()`` untimed before each chunk), ``n`` calls each; ``--statistic`` over chunks."""
    times: dict = {label: [] for label in parts}
    for _ in range(max(1, n // chunk)):
        for label, fn in parts.items():
            if setup is not None:
                setup()
            t0 = time.perf_counter()
            for _ in range(chunk):
                fn()
            times[label].append((time.perf_counter() - t0) / chunk * 1e6)
    return {label: pick(t) for label, t in times.items()}


if args.profile == "always" or (args.profile == "auto" and ratio < 1.0):
    wrapped = gymnasium.make(ENV_ID, scenario="random_road")
    raw = wrapped.unwrapped
    batch, engine = raw._batch, raw.engine
    a = np.full(4, 0.1, np.float32)
    a2 = a.astype(np.float64).reshape(1, 4)
    command = action_to_damping(a2, raw.settings.damping_range)
    n = min(args.single_steps, 20_000)

    def reset_env():
        wrapped.reset(seed=0)

    parts = {
        "env.step via gymnasium.make (OrderEnforcing, PassiveEnvChecker)": lambda: wrapped.step(a),
        "env.unwrapped.step": lambda: raw.step(a),
        "EpisodeBatch.step (actions -> damping, kernel, reward, end flags)": lambda: batch.step(a2),
        "RideEngine.advance (the kernel call alone, 100 substeps)": lambda: engine.advance(command),
        "call overhead (RideEngine.advance, 0 substeps)": lambda: engine.advance(
            command, substeps=0),
        "RideEngine.observe + copy": lambda: engine.observe()[0].copy(),
        "for scale: ridegym.physics.actions.action_to_damping (numpy) on one action": lambda: action_to_damping(
            a2, raw.settings.damping_range),
    }
    print(f"1b. Where one single-env step goes (ridegym random_road; {args.statistic} us per call, "
          f"{n} calls in chunks of 100, env reset between chunks)")
    us = per_call_us(parts, n, reset_env, chunk=100)
    (l_wrapped, l_raw, l_batch, l_kernel, l_dispatch, l_observe, _) = parts
    rows = [
        (l_wrapped, us[l_wrapped]),
        ("  wrappers (gymnasium.make minus unwrapped)", us[l_wrapped] - us[l_raw]),
        ("  " + l_raw, us[l_raw]),
        ("    " + l_batch, us[l_batch]),
        ("      " + l_kernel, us[l_kernel]),
        ("        of which " + l_dispatch, us[l_dispatch]),
        ("      rest of EpisodeBatch.step (action map, reward, flags)", us[l_batch] - us[l_kernel]),
        ("    " + l_observe, us[l_observe]),
        ("    rest of env.step (action check, info dict, conversions)", us[l_raw] - us[l_batch] - us[l_observe]),
        (list(parts)[-1], us[list(parts)[-1]]),
    ]
    total_us = us[l_wrapped]
    for label, value in rows:
        print(f"  {label:80} {value:>7.2f} us  {value / total_us:>6.1%}")
    print(f"  (Pendulum-v1 step via gymnasium.make, excl. resets, from table 1: {1e6 / ref[1]:.2f} us)")
    # one reset, part by part (the training sampler)
    training_env = gymnasium.make(ENV_ID)  # default scenario: the training sampler
    sampler = training_env.unwrapped.settings.scenario
    reset_rng = np.random.default_rng(args.seed)
    drawn = [sampler.sample(reset_rng) for _ in range(50)]
    built = [d.build(raw.settings.params.wheelbase_m) for d in drawn]
    reset_parts = per_call_us({
        "TrainingSampler.sample": lambda: sampler.sample(reset_rng),
        "Scenario.build (ISO 8608 road by FFT, input series)": lambda: drawn[0].build(
            raw.settings.params.wheelbase_m),
        "RideEngine.load (copy road, static offsets)": lambda: engine.load(0, built[0]),
        "env.reset via gymnasium.make, whole": training_env.reset,
    }, 400, chunk=20)
    print("  one reset (training sampler):")
    for label, us in reset_parts.items():
        print(f"    {label:74} {us / 1000:>7.3f} ms")
    prof_env = gymnasium.make(ENV_ID)
    prof_actions = single_actions["ridegym (gymnasium.make)"]
    profiler = cProfile.Profile()
    profiler.enable()
    prof_env.reset(seed=args.seed)
    single_env_block(prof_env, prof_actions)
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(12)
    listing = out.getvalue().strip().splitlines()
    start = next(i for i, line in enumerate(listing) if line.strip().startswith("ncalls"))
    print(f"  cProfile of one {len(prof_actions)}-step run (top 12 by own time; profiler overhead inflates "
          "small calls):")
    for line in listing[start:]:
        print("    " + line.replace(os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + "/", "")
              .replace(sys.prefix + "/", ""))
    print()


# ----------------------------------------------------------------------------- 2. native vector env
from ridegym.envs.vector_env import Motorcycle5DOFVectorEnv  # noqa: E402

sizes = [int(s) for s in args.vector_sizes.split(",")]
rng = np.random.default_rng(args.seed)
vec_actions = {n: rng.uniform(-1.0, 1.0, (args.vector_steps, n, 4)).astype(np.float32) for n in sizes}
random_road = ridegym.make_scenario("random_road")


def vector_env_run(venv, actions: np.ndarray, seed: int) -> tuple[float, float]:
    """(total s, s of the steps that auto-reset sub-envs)."""
    venv.reset(seed=seed)
    step = venv.step
    resetting = False
    reset_s = 0.0
    start = time.perf_counter()
    for a in actions:
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = step(a)
        if resetting:
            reset_s += time.perf_counter() - t0
        resetting = bool(terminated.any() or truncated.any())
    return time.perf_counter() - start, reset_s


def kernel_engine(n: int) -> RideEngine:
    engine = RideEngine(n)
    inputs = random_road.build(engine.params.wheelbase_m)
    for i in range(n):
        engine.load(i, inputs, BASE_DAMPING_N_S_PER_M)
    return engine


def timed_blocks(step, reload, steps: int, per_episode: int, block: int = 100) -> list[float]:
    """Seconds per call of ``step()`` in each block of ``block`` calls, ``steps`` calls in all;
    ``reload()`` (untimed) at the start and at each episode end. (No resets happen inside the
    kernel-only and bare loops, so their blocks are alike and the best block is a fair figure.)"""
    out, done = [], 0
    while done < steps:
        if done % per_episode == 0:
            reload()
        k = min(block, steps - done, per_episode - done % per_episode)
        t0 = time.perf_counter()
        for _ in range(k):
            step()
        out.append((time.perf_counter() - t0) / k)
        done += k
    return out


def kernel_run(engine: RideEngine, steps: int) -> list[float]:
    """The kernel alone, one call per control step on the random road (reloaded every 5 s)."""
    inputs = engine.inputs[0]

    def reload():
        for i in range(engine.n_envs):
            engine.load(i, inputs, BASE_DAMPING_N_S_PER_M)

    per_episode = int(round(random_road.duration_s * engine.control_hz))
    return timed_blocks(engine.advance, reload, steps, per_episode)


def bare_run(engine: RideEngine, steps: int, plain: bool = False) -> list[float]:
    """The bare loop over the same roads, one call per control step like the env."""
    loop = bare_advance_plain if plain else bare_advance
    if loop is None:
        return kernel_run(engine, steps)
    state0 = engine.state.copy()
    state = state0.copy()
    command = np.tile(BASE_DAMPING_N_S_PER_M, (engine.n_envs, 1))
    out = np.zeros(engine.n_envs)
    speed = random_road.speed_mps

    def reload():
        state[:] = state0

    def step():
        loop(state, command, engine.packed, engine.road, engine.road_start, ROAD_DX_M, speed,
             engine.dt_s, engine.substeps, out)

    per_episode = int(round(random_road.duration_s * engine.control_hz))
    return timed_blocks(step, reload, steps, per_episode)


thread_counts = sorted({int(t) for t in args.vector_threads.split(",")} | {1})
venvs = {(n, th): Motorcycle5DOFVectorEnv(n, num_threads=th) for n in sizes for th in thread_counts
         if th == 1 or n >= 2 * th}
engines = {n: kernel_engine(n) for n in sizes}
substeps = engines[sizes[0]].substeps
for (n, _), venv in venvs.items():  # warm-up
    vector_env_run(venv, vec_actions[n][:10], args.seed)
for n in sizes:
    kernel_run(engines[n], 10)
    bare_run(engines[n], 10)
    bare_run(engines[n], 10, plain=True)
env_runs: dict[tuple, list] = {key: [] for key in venvs}
ref_runs: dict[int, list] = {n: [] for n in sizes}
for r in range(args.repeats):
    for n in sizes:
        for key in [k for k in venvs if k[0] == n]:
            env_runs[key].append(vector_env_run(venvs[key], vec_actions[n], args.seed + r))
        ref_runs[n].append((kernel_run(engines[n], args.vector_steps), bare_run(engines[n], args.vector_steps),
                            bare_run(engines[n], args.vector_steps, plain=True)))
print(f"2. Native vector env (NEXT_STEP autoreset, training sampler, random actions), {args.vector_steps} control "
      f"steps per run; {substeps} physics substeps per control step")
print(f"   kernel alone = RideEngine.advance per control step (no episode logic); bare = {BARE_NAME},")
print("   both on the random_road scenario's road, one call per control step as the env makes, timed in blocks")
print("   of 100 steps (the env: whole runs, as its runs hold the auto-resets); kernel and bare loops on one thread")
print("   'reset share': time of the steps that auto-reset sub-envs (new road per sub-env) over the env's total;")
print("   'per core': env/bare divided by the env's threads (the bare loop runs on one core)")
print(f"{'N':>4} {'threads':>7} {'env steps/s':>12} {'env substeps/s':>15} {'kernel substeps/s':>18} {'bare substeps/s':>16} "
      f"{'env/bare':>9} {'per core':>9} {'kernel/bare':>12} {'env/kernel':>11} {'reset share':>12} {'plain bare':>12} "
      f"{'env/plain':>10}")
ratios: dict[tuple, tuple[float, float]] = {}
for (n, th) in venvs:
    t_env = pick(r[0] for r in env_runs[n, th])
    t_reset = pick(r[1] for r in env_runs[n, th])
    # kernel and bare: the chosen 100-step block, scaled to the run's length
    t_kernel = pick(b for r in ref_runs[n] for b in r[0]) * args.vector_steps
    t_bare = pick(b for r in ref_runs[n] for b in r[1]) * args.vector_steps
    t_plain = pick(b for r in ref_runs[n] for b in r[2]) * args.vector_steps
    env_sps = n * args.vector_steps / t_env
    work = n * args.vector_steps * substeps
    print(f"{n:>4} {th:>7} {env_sps:>12,.0f} {work / t_env / 1e6:>13.2f} M {work / t_kernel / 1e6:>16.2f} M "
          f"{work / t_bare / 1e6:>14.2f} M {t_bare / t_env:>9.2f} {t_bare / t_env / th:>9.2f} {t_bare / t_kernel:>12.2f} "
          f"{t_kernel / t_env:>11.2f} {t_reset / t_env:>12.1%} {work / t_plain / 1e6:>10.2f} M {t_plain / t_env:>10.2f}")
    if n >= 64:
        ratios[n, th] = (t_bare / t_env, t_plain / t_env)
for (n, th), (fast, plain) in ratios.items():
    print(f"target N={n}, {th} thread{'s' if th > 1 else ''}: env >= 0.5 x bare loop -> fastmath bare {fast:.2f} "
          f"({'met' if fast >= 0.5 else 'NOT met'}), plain bare {plain:.2f} ({'met' if plain >= 0.5 else 'NOT met'})"
          + (f"; per core {fast / th:.2f}" if th > 1 else ""))
print()


# ----------------------------------------------------------------------------- 3. PPO training
if not args.skip_ppo:
    from ridegym.agents.sb3_adapter import make_sb3_vec_env
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make_single():
        return gymnasium.make(ENV_ID)

    kinds = {
        f"native: make_sb3_vec_env({args.ppo_num_envs})": lambda: make_sb3_vec_env(args.ppo_num_envs),
        f"DummyVecEnv of {args.ppo_num_envs} gymnasium.make envs": lambda: DummyVecEnv(
            [make_single] * args.ppo_num_envs),
    }
    ppo_kwargs = dict(n_steps=64, batch_size=128, seed=args.seed, device="cpu", verbose=0)

    def ppo_run(make_venv) -> tuple[float, float]:
        """(seconds to learn ppo_steps, seconds of it spent stepping the VecEnv)."""
        venv = make_venv()
        stepping = [0.0]
        inner = venv.step

        def timed_step(actions, _inner=inner):
            t0 = time.perf_counter()
            out = _inner(actions)
            stepping[0] += time.perf_counter() - t0
            return out

        venv.step = timed_step
        model = PPO("MlpPolicy", venv, **ppo_kwargs)
        t0 = time.perf_counter()
        model.learn(args.ppo_steps)
        elapsed = time.perf_counter() - t0
        venv.close()
        return elapsed, stepping[0]

    ppo_run(lambda: make_sb3_vec_env(args.ppo_num_envs))  # warm-up (torch, first PPO update)
    ppo_runs: dict[str, list] = {k: [] for k in kinds}
    for _ in range(args.ppo_repeats):
        for name, make_venv in kinds.items():
            ppo_runs[name].append(ppo_run(make_venv))
    print(f"3. SB3 PPO('MlpPolicy', n_steps=64, batch_size=128, 10 epochs), {args.ppo_steps} timesteps per run, "
          f"torch 1 thread, {affinity} cores; {args.statistic} of {args.ppo_repeats}")
    print(f"{'VecEnv':46} {'timesteps/s':>12} {'x Dummy':>8} {'s total':>8} {'s in env.step':>14} {'env share':>10}")
    dummy_t = pick(r[0] for r in list(ppo_runs.values())[1])
    for name, runs in ppo_runs.items():
        t = pick(r[0] for r in runs)
        t_env = pick(r[1] for r in runs)
        print(f"{name:46} {args.ppo_steps / t:>12,.0f} {dummy_t / t:>8.2f} {t:>8.2f} {t_env:>14.2f} {t_env / t:>10.1%}")
