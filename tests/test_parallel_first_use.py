"""Several processes compiling the numba kernels at once on an EMPTY cache neither crash nor
corrupt the cache.

Each child gets ``NUMBA_CACHE_DIR`` set to a fresh folder, imports ridegym, waits at a barrier
(so all of them compile and write the cache at the same moment), then runs a short
``simulate`` and a few env steps and prints its metrics, observations, rewards and numba's
cache statistics as JSON. Round 1 (empty cache): all succeed with identical results; every
kernel was compiled by at least one of them (a process may load a small kernel that a sibling
finished first). Round 2 (the cache round 1 wrote): all succeed with the same results and load every
kernel from the cache, compiling nothing. Last, an SB3 ``SubprocVecEnv`` (2 workers,
``forkserver``) started on another empty cache matches a ``DummyVecEnv``.

A corrupt cache file is fatal to numba (it raises while unpickling, it does not recompile), so
"not corrupting the cache" is checked by round 2 loading it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.heavy  # minutes each (numba compiles on an empty cache): pytest -m heavy

REPO = Path(__file__).resolve().parent.parent
N_PROCESSES = 3
KERNELS = ("advance", "control_step", "write_observations")

CHILD = r"""
import json, os, sys, time
t0 = time.perf_counter()
import numpy as np
import gymnasium
import ridegym
from ridegym.physics import dynamics as dyn

ready, go = sys.argv[1], sys.argv[2]
open(ready, "w").close()
while not os.path.exists(go):  # barrier: every process compiles at the same moment
    time.sleep(0.01)
t1 = time.perf_counter()
scenario = ridegym.make_scenario("braking", duration_s=0.5)
metrics = ridegym.simulate(scenario, damping=[2500.0, 3000.0, 2500.0, 3000.0], damper_delay_s=0.003,
                           record_trace=False).metrics
env = gymnasium.make(ridegym.ENV_ID, scenario="braking", control_hz=250, damper_delay_s=0.003)
obs, _ = env.reset(seed=0)
rewards = []
for k in range(40):
    obs, r, terminated, truncated, info = env.step(np.full(4, 0.3 if k % 2 else -0.6, np.float32))
    rewards.append(r)
cache = {}
for name in KERNELS_HERE:
    stats = getattr(dyn, name).stats
    cache[name] = {"hits": sum(stats.cache_hits.values()), "misses": sum(stats.cache_misses.values()),
                   "path": stats.cache_path}
print(json.dumps({"metrics": metrics, "obs": obs.tolist(), "rewards": rewards, "cache": cache,
                  "import_s": t1 - t0, "run_s": time.perf_counter() - t1}))
""".replace("KERNELS_HERE", repr(KERNELS))


def child_env(cache_dir: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    return env | {"NUMBA_CACHE_DIR": str(cache_dir), "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}


def run_round(cache_dir: Path, work: Path, tag: str, n: int = N_PROCESSES) -> tuple[list[dict], float]:
    """Start ``n`` children, release them together, return their JSON reports and the wall time."""
    go = work / f"{tag}.go"
    procs, readies = [], []
    t0 = time.perf_counter()
    try:
        for i in range(n):
            ready = work / f"{tag}.{i}.ready"
            readies.append(ready)
            procs.append(subprocess.Popen(
                [sys.executable, "-c", CHILD, str(ready), str(go)], env=child_env(cache_dir), cwd=work,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            ))
        deadline = time.monotonic() + 120
        while not all(r.exists() for r in readies):
            assert all(p.poll() is None for p in procs), "a child died before the barrier"
            assert time.monotonic() < deadline, "children never reached the barrier"
            time.sleep(0.02)
        go.touch()
        outputs = [p.communicate(timeout=240) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.communicate()
    wall = time.perf_counter() - t0
    reports = []
    for p, (out, err) in zip(procs, outputs):
        assert p.returncode == 0, f"child failed ({p.returncode}):\n{err[-3000:]}"
        reports.append(json.loads(out.strip().splitlines()[-1]))
    return reports, wall


def results(report: dict) -> tuple:
    return report["metrics"], report["obs"], report["rewards"]


@pytest.fixture(scope="module")
def first_rounds(tmp_path_factory):
    work = tmp_path_factory.mktemp("first_use")
    cache = work / "numba_cache"
    cache.mkdir()
    assert not any(cache.iterdir())
    round1, wall1 = run_round(cache, work, "round1")
    files = sorted(p.name for p in cache.rglob("*") if p.is_file())
    round2, wall2 = run_round(cache, work, "round2")
    return cache, round1, wall1, files, round2, wall2


def test_parallel_compile_on_an_empty_cache(first_rounds):
    cache, round1, wall1, files, _, _ = first_rounds
    for r in round1:
        for name in KERNELS:
            stats = r["cache"][name]
            assert stats["path"].startswith(str(cache)), stats["path"]
            # compiled, or loaded what a faster sibling had just written (both are fine)
            assert stats["misses"] + stats["hits"] >= 1, (name, stats)
    for name in KERNELS:  # the cache started empty: somebody compiled every kernel
        assert sum(r["cache"][name]["misses"] for r in round1) >= 1, name
    first = results(round1[0])
    assert first[0]["failure"] == "" and first[0]["average_grip_index"] > 0
    for r in round1[1:]:
        assert results(r) == first  # bit-identical across processes
    for name in KERNELS:  # every kernel left an index and its data in the cache
        assert any(f.startswith(f"dynamics.{name}-") and f.endswith(".nbi") for f in files), files
        assert any(f.startswith(f"dynamics.{name}-") and f.endswith(".nbc") for f in files), files
    assert not [f for f in files if f.endswith(".tmp") or "~" in f], files
    print(f"round 1: {len(round1)} processes compiling at once in {wall1:.1f} s")


def test_second_round_loads_the_cache_and_agrees(first_rounds):
    _, round1, wall1, _, round2, wall2 = first_rounds
    for r in round2:
        for name in KERNELS:
            assert r["cache"][name]["misses"] == 0, (name, r["cache"][name])  # nothing recompiled
            assert r["cache"][name]["hits"] >= 1, (name, r["cache"][name])
        assert results(r) == results(round1[0])
    print(f"round 2 (cached): {wall2:.1f} s against {wall1:.1f} s")
    assert wall2 < wall1


SUBPROC_CHILD = r"""
import functools, json, sys
import numpy as np
import gymnasium
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import ridegym

if __name__ == "__main__":
    env_fn = functools.partial(gymnasium.make, "ridegym:" + ridegym.ENV_ID, scenario="braking", control_hz=250,
                               damper_delay_s=0.003)
    sub = SubprocVecEnv([env_fn, env_fn], start_method="forkserver")  # workers compile on the empty cache
    try:
        sub.seed(3)
        obs_sub = [sub.reset().tolist()]
        acts = np.random.default_rng(0).uniform(-1.0, 0.0, (60, 2, 4)).astype(np.float32)
        rew_sub = []
        for a in acts:
            o, r, d, i = sub.step(a)
            obs_sub.append(o.tolist())
            rew_sub.append(r.tolist())
    finally:
        sub.close()
    dummy = DummyVecEnv([env_fn, env_fn])
    dummy.seed(3)
    obs_dummy = [dummy.reset().tolist()]
    rew_dummy = []
    for a in acts:
        o, r, d, i = dummy.step(a)
        obs_dummy.append(o.tolist())
        rew_dummy.append(r.tolist())
    dummy.close()
    print(json.dumps({"same_obs": obs_sub == obs_dummy,
                      "same_rewards": np.allclose(rew_sub, rew_dummy, rtol=1e-6, atol=0),
                      "steps": len(acts)}))
"""


def test_subproc_vec_env_forkserver_on_an_empty_cache(tmp_path):
    pytest.importorskip("stable_baselines3")
    cache = tmp_path / "numba_cache"
    cache.mkdir()
    script = tmp_path / "subproc_child.py"  # a file, so forkserver can re-import __main__
    script.write_text(SUBPROC_CHILD)
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, str(script)], env=child_env(cache), cwd=tmp_path, capture_output=True,
                          text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report == {"same_obs": True, "same_rewards": True, "steps": 60}
    assert any(p.suffix == ".nbi" for p in cache.rglob("*")), "the workers wrote no cache"
    print(f"SubprocVecEnv(2 workers, forkserver) on an empty cache: {time.perf_counter() - t0:.1f} s")
