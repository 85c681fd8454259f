"""Soak test: a long run of the native vector env, watching memory and every value it returns.

    python scripts/soak.py                       # 1,000,000 env steps, N=64, 3 ms delay
    python scripts/soak.py --steps 20000 --sample-every 5000 --warmup 5000   # quick

The vector env (``autoreset_mode`` SAME_STEP, as the SB3 adapter uses it) runs the training
sampler with a damper delay; each sub-env gets an action programme by its index: uniform
random, bang-bang (-1/+1 on every coefficient at every step), random extremes (each coefficient
at -1 or +1), out-of-range values (uniform in [-3, 3], clipped by the env), and the soft
half of the range (uniform in [-1, 0], bang-bang -1/0). With a damper delay, stiff damping
drives the wheel-hop mode unstable within a few steps (the kernel ends those episodes with
"velocity runaway"), so the first four make reset churn and the soft two make episodes that
run to their end (docs/RELIABILITY.md). Every step checks
that observations, rewards and reward components are finite and inside the observation space;
every episode end checks the final observation, the failure reason and the metrics.

The process's resident memory (psutil if installed, else ``VmRSS`` of /proc/self/status) is
sampled every ``--sample-every`` env steps. Reported: RSS at the start (after the first reset,
kernels compiled), at the end of the warm-up, its peak and at the end, and the growth after the
warm-up = (max RSS after warm-up - RSS at warm-up) / RSS at warm-up. The last line is
``PASS`` when the growth stays below ``--max-growth`` (5 %) and no check failed, else ``FAIL``
(exit code 1). ``--json`` writes the report.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

ACTION_MODES = ("uniform", "bang_bang", "extremes", "out_of_range", "soft_uniform", "soft_bang_bang")


def rss_bytes() -> int:
    """Resident set size of this process [bytes]."""
    try:
        import psutil
    except ImportError:
        psutil = None
    if psutil is not None:
        return int(psutil.Process().memory_info().rss)
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("cannot read the resident set size (no psutil, no /proc/self/status)")


def rss_source() -> str:
    try:
        import psutil  # noqa: F401
    except ImportError:
        return "/proc/self/status VmRSS"
    return "psutil"


def actions_for(k: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """Actions (n, 4) at vector step ``k``: sub-env i follows ACTION_MODES[i % 6]."""
    a = np.empty((n, 4), np.float32)
    mode = np.arange(n) % len(ACTION_MODES)

    def count(m: int) -> tuple[int, int]:
        return int(np.sum(mode == m)), 4

    a[mode == 0] = rng.uniform(-1.0, 1.0, count(0))
    a[mode == 1] = -1.0 if k % 2 == 0 else 1.0
    a[mode == 2] = rng.choice(np.array([-1.0, 1.0], np.float32), count(2))
    a[mode == 3] = rng.uniform(-3.0, 3.0, count(3))
    a[mode == 4] = rng.uniform(-1.0, 0.0, count(4))
    a[mode == 5] = -1.0 if k % 2 == 0 else 0.0
    return a


def run_soak(steps: int = 1_000_000, num_envs: int = 64, damper_delay_s: float = 0.003, control_hz: float = 100,
             sample_every: int = 50_000, warmup: int = 100_000, max_growth: float = 0.05, seed: int = 0,
             log=print, delay_model: str = "thesis") -> dict:
    """Run the soak; return the report (see the module docstring)."""
    import gymnasium
    from gymnasium.vector import AutoresetMode

    import ridegym
    from ridegym.physics.dynamics import FAILURE_REASONS
    from ridegym.physics.metrics import METRIC_NAMES

    known = set(FAILURE_REASONS.values()) - {""}
    venv = gymnasium.make_vec(
        ridegym.ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", scenario="training",
        damper_delay_s=damper_delay_s, delay_model=delay_model, control_hz=control_hz,
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    space, single = venv.observation_space, venv.single_observation_space
    rng = np.random.default_rng(seed)
    obs, _ = venv.reset(seed=seed)
    venv.step(actions_for(0, num_envs, rng))  # compile / load the kernels before the first sample
    obs, _ = venv.reset(seed=seed)
    gc.collect()
    samples: list[dict] = [{"env_steps": 0, "rss_mb": rss_bytes() / 2**20, "gc_objects": len(gc.get_objects()),
                            "wall_s": 0.0}]
    log(f"soak: {steps:,} env steps, {num_envs} sub-envs, training sampler, delay {damper_delay_s * 1e3:g} ms, "
        f"control {control_hz:g} Hz, RSS from {rss_source()}")
    log(f"  {0:>10,} steps  RSS {samples[0]['rss_mb']:8.1f} MB")
    problems: list[str] = []
    episodes, truncations = 0, 0
    failures: dict[str, int] = {}
    env_steps, k = 0, 0
    next_sample = sample_every
    t0 = time.perf_counter()
    while env_steps < steps:
        k += 1
        obs, reward, terminated, truncated, info = venv.step(actions_for(k, num_envs, rng))
        env_steps += num_envs
        if not (np.all(np.isfinite(obs)) and space.contains(obs)):
            problems.append(f"step {k}: observation non-finite or outside the space")
        if not np.all(np.isfinite(reward)):
            problems.append(f"step {k}: non-finite reward")
        for key in ("reward_front", "reward_rear", "reward_comfort"):
            if not np.all(np.isfinite(info[key])):
                problems.append(f"step {k}: non-finite {key}")
        done = terminated | truncated
        if done.any():
            final, final_obs = info["final_info"], info["final_obs"]
            for i in np.flatnonzero(done):
                episodes += 1
                reason = str(final["failure"][i])
                if terminated[i]:
                    failures[reason] = failures.get(reason, 0) + 1
                    if reason not in known:
                        problems.append(f"step {k} env {i}: terminated with unknown reason {reason!r}")
                else:
                    truncations += 1
                    if reason != "":
                        problems.append(f"step {k} env {i}: truncated with failure {reason!r}")
                if not (np.all(np.isfinite(final_obs[i])) and single.contains(final_obs[i])):
                    problems.append(f"step {k} env {i}: final observation non-finite or outside the space")
                em = final["episode_metrics"]
                if not all(np.isfinite(em[m][i]) for m in METRIC_NAMES):
                    problems.append(f"step {k} env {i}: non-finite episode metrics")
        if len(problems) > 100:
            break
        if env_steps >= next_sample or env_steps >= steps:
            next_sample += sample_every
            gc.collect()
            s = {"env_steps": env_steps, "rss_mb": rss_bytes() / 2**20, "gc_objects": len(gc.get_objects()),
                 "wall_s": time.perf_counter() - t0}
            samples.append(s)
            log(f"  {env_steps:>10,} steps  RSS {s['rss_mb']:8.1f} MB  gc objects {s['gc_objects']:,}  "
                f"{s['wall_s']:6.1f} s  episodes {episodes:,}")
    wall = time.perf_counter() - t0
    venv.close()

    rss = np.array([s["rss_mb"] for s in samples])
    after = [s for s in samples if s["env_steps"] >= warmup]
    if not after:
        after = samples[-1:]
    base = after[0]["rss_mb"]
    peak_after = max(s["rss_mb"] for s in after)
    growth = (peak_after - base) / base
    end_growth = (samples[-1]["rss_mb"] - base) / base
    ok = growth < max_growth and not problems
    report = {
        "env_steps": env_steps,
        "num_envs": num_envs,
        "damper_delay_s": damper_delay_s,
        "delay_model": delay_model,
        "control_hz": control_hz,
        "seed": seed,
        "wall_s": round(wall, 1),
        "env_steps_per_s": round(env_steps / wall),
        "episodes": episodes,
        "truncated": truncations,
        "failures": failures,
        "problems": problems[:20],
        "n_problems": len(problems),
        "rss_source": rss_source(),
        "rss_start_mb": round(float(rss[0]), 1),
        "rss_at_warmup_mb": round(base, 1),
        "warmup_env_steps": after[0]["env_steps"],
        "rss_peak_mb": round(float(rss.max()), 1),
        "rss_end_mb": round(float(rss[-1]), 1),
        "growth_after_warmup": growth,
        "end_growth_after_warmup": end_growth,
        "gc_objects_start": samples[0]["gc_objects"],
        "gc_objects_end": samples[-1]["gc_objects"],
        "max_growth": max_growth,
        "samples": samples,
        "passed": ok,
    }
    log(f"episodes {episodes:,} ({truncations:,} ran to the end, failures {failures}), "
        f"{env_steps / wall:,.0f} env steps/s, {wall:.1f} s")
    log(f"RSS start {report['rss_start_mb']} MB, at warm-up ({report['warmup_env_steps']:,} steps) "
        f"{report['rss_at_warmup_mb']} MB, peak {report['rss_peak_mb']} MB, end {report['rss_end_mb']} MB; "
        f"growth after warm-up {100 * growth:.2f} % (peak), {100 * end_growth:.2f} % (end)")
    for p in problems[:20]:
        log(f"problem: {p}")
    verdict = "PASS" if ok else "FAIL"
    log(f"{verdict}: memory growth after warm-up {100 * growth:.2f} % (limit {100 * max_growth:g} %), "
        f"{len(problems)} failed checks over {env_steps:,} env steps")
    return report


def main(argv: list[str] | None = None) -> int:
    class Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
        pass

    p = argparse.ArgumentParser(description=__doc__, formatter_class=Formatter)
    p.add_argument("--steps", type=int, default=1_000_000, help="env steps (vector steps x sub-envs)")
    p.add_argument("--num-envs", type=int, default=64, help="sub-envs of the native vector env")
    from ridegym.core.field_flags import add_field_flags
    from ridegym.envs.episodes import EnvSettings

    add_field_flags(p, EnvSettings, names=("damper_delay_s", "control_hz"), defaults={"damper_delay_s": 0.003})
    p.add_argument("--sample-every", type=int, default=50_000, help="env steps between RSS samples")
    p.add_argument("--warmup", type=int, default=100_000, help="env steps before the memory baseline")
    p.add_argument("--max-growth", type=float, default=0.05, help="allowed RSS growth after warm-up (fraction)")
    p.add_argument("--seed", type=int, default=0, help="seed of the resets and the random actions")
    p.add_argument("--json", type=Path, default=None, help="write the report here")
    a = p.parse_args(argv)
    report = run_soak(a.steps, a.num_envs, a.damper_delay_s, a.control_hz, a.sample_every, a.warmup,
                      a.max_growth, a.seed)
    if a.json is not None:
        try:
            from ridegym.core.files import atomic_write_bytes
        except ImportError:  # before ridegym.core.files existed
            from ridegym.agents.ppo import atomic_write_bytes

        atomic_write_bytes(a.json, json.dumps(report, indent=2).encode())
    return 0 if report["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
