"""Optimise passive damping per scenario (thesis 4.8), and tune the semi-active laws' gains.

Passive (default): for each named scenario (or ``--scenario``), optimise the four coefficients
(0.2-30 N s/mm) for the ``--objective`` grip index with :func:`ridegym.agents.optimise.optimise_passive`
and print the damping, the index, the base setting's index and the wall time (after a numba
warm-up). ``--write`` stores the optima in ``agents/gains/passive.json``.

``--semi-active``: tune every law of :mod:`ridegym.controllers.semi_active` on ``random_road`` for the
average grip index at ``--control-hz`` (default 1000) with :func:`ridegym.agents.optimise.tune_gains`,
starting from the passive optimum, using ``--workers`` processes; ``--write`` stores the gains
in ``agents/gains/semi_active.json``.

Results go to ``results/optimise/`` (or ``--out-dir``); ``--write`` also stores them in
``agents/gains/`` (tracked files).

    ridegym optimise
    ridegym optimise --scenario braking --objective front --delay-ms 3
    ridegym optimise --write --delay-ms 0 3
    ridegym optimise --semi-active --write
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from ridegym.agents.optimise import (
    optimise_passive,
    passive_batch_width,
    run_controllers,
    run_provenance,
    tune_gains,
)
from ridegym.agents.outputs import output_dir
from ridegym.agents.parallel import available_cpus

from ridegym import SCENARIO_NAMES, make_scenario
from ridegym.controllers.passive import PASSIVE_GAINS_PATH
from ridegym.controllers.semi_active import (
    SEMI_ACTIVE_GAINS_PATH,
    SEMI_ACTIVE_LAWS,
    make_law,
    passive_like_vector,
    settings_from_vector,
    tuning_bounds,
)
from ridegym.core.field_flags import add_field_flags
from ridegym.core.files import atomic_write_text
from ridegym.envs.episodes import EnvSettings
from ridegym.physics.engine import RideEngine
from ridegym.physics.metrics import grip_key
from ridegym.physics.settings import DEFAULT_DELAY_MODEL, GRIP_MEASURES, RideSettings

__all__ = ["main", "run_passive", "run_semi_active"]

TUNING_SCENARIO = "random_road"


def _write_json(path: Path, data: dict) -> None:
    """Write ``data`` atomically (temp file + rename)."""
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def run_passive(scenarios: list[str], objective: str, delays_ms: list[float], physics_hz: float,
                seed: int, delay_model: str = DEFAULT_DELAY_MODEL, grip_measure: str = "thesis") -> list[dict]:
    """Optimise each scenario at each delay for ``objective`` under ``grip_measure``; print one line
    each (naming the figure maximised); return the summaries."""
    rows = []
    print("Passive optimum per scenario: damping front comp / reb, rear comp / reb [N s/mm], the optimised index, "
          "the thesis base setting's index and their ratio", flush=True)
    for delay_ms in delays_ms:
        engine = RideEngine(passive_batch_width(), physics_hz=physics_hz, control_hz=physics_hz,
                            damper_delay_s=delay_ms / 1e3, delay_model=delay_model,
                            settings=RideSettings(grip_measure=grip_measure))
        optimise_passive(make_scenario("step", duration_s=0.1), objective, engine=engine, n_screen=0,
                         max_iterations=1)  # numba warm-up (cached kernel load), not timed
        for name in scenarios:
            result = optimise_passive(name, objective, engine=engine, seed=seed)
            row = result.to_dict()
            rows.append(row)
            c = ", ".join(f"{v:6.3f}" for v in row["damping_n_s_per_mm"])
            duration = make_scenario(name).duration_s
            print(f"{name:14s} delay {delay_ms:4.1f} ms  [{c}] N s/mm  {grip_key(objective, grip_measure)} "
                  f"{result.index:.4f} (base {result.base_index:.4f}, x{result.index / result.base_index:.3f})  "
                  f"{result.evaluations:4d} runs of {duration:g} s in {result.time_s:.2f} s"
                  + (f"  FAILURE: {row['failure']}" if row["failure"] else ""), flush=True)
    return rows


def _tune_one(job: tuple[str, list[float], float, float, int, int, int]) -> tuple[str, dict]:
    """Worker: tune one law (top level so multiprocessing can pickle it)."""
    key, passive_fr, physics_hz, control_hz, seed, popsize, maxiter = job
    x0 = passive_like_vector(key, passive_fr[0], passive_fr[1])
    result = tune_gains(lambda x: make_law(key, settings_from_vector(key, x)), tuning_bounds(key),
                        TUNING_SCENARIO, "average", x0=x0, physics_hz=physics_hz, control_hz=control_hz,
                        seed=seed, popsize=popsize, maxiter=maxiter)
    settings = settings_from_vector(key, result.x)
    entry = {k: [round(v, 1) for v in val] if isinstance(val, list) else round(val, 4)
             for k, val in settings.items()}
    entry |= {"average_grip_index": result.index, "front_grip_index": result.metrics["front_grip_index"],
              "rear_grip_index": result.metrics["rear_grip_index"], "failure": result.metrics["failure"],
              "evaluations": result.evaluations, "time_s": round(result.time_s, 1)}
    return key, entry


def run_semi_active(physics_hz: float, control_hz: float, seed: int, popsize: int, maxiter: int,
                    workers: int) -> dict:
    """Tune every law from the passive optimum of the tuning scenario; return the JSON content."""
    passive = optimise_passive(TUNING_SCENARIO, "average", physics_hz=physics_hz, seed=seed)
    c = passive.damping_n_s_per_m
    # one coefficient per corner: the geometric mean of the corner's compression and rebound
    passive_fr = [math.sqrt(c[0] * c[1]), math.sqrt(c[2] * c[3])]
    reference = run_controllers(TUNING_SCENARIO, [make_law("skyhook_on_off", {
        "gain_n_s_per_m": passive_fr, "off_n_s_per_m": passive_fr})], physics_hz=physics_hz, control_hz=control_hz)[0]
    print(f"passive optimum on {TUNING_SCENARIO}: {np.round(c).tolist()} N s/m, average grip "
          f"{passive.index:.4f}; per-corner equivalent {np.round(passive_fr).tolist()} -> {reference['average_grip_index']:.4f}")
    jobs = [(key, passive_fr, physics_hz, control_hz, seed, popsize, maxiter) for key in SEMI_ACTIVE_LAWS]
    t0 = time.perf_counter()
    print(f"tuning {len(jobs)} laws (differential evolution, popsize {popsize}, maxiter {maxiter}) on {workers} "
          "workers; one line as each finishes", flush=True)
    results = {}
    from ridegym.agents.parallel import parallel_map

    for _, (key, entry) in parallel_map(_tune_one, jobs, workers=workers, desc="gain tuning"):
        results[key] = entry
        print(f"[{time.perf_counter() - t0:6.0f} s] {key} done ({len(results)}/{len(jobs)})", flush=True)
    print("\nTuned semi-active gains (N s/m per corner, front, rear) and the average grip index on "
          f"{TUNING_SCENARIO} at {control_hz:g} Hz control:")
    for key in SEMI_ACTIVE_LAWS:
        e = results[key]
        print(f"{key:22s} gain {e['gain_n_s_per_m']} off {e['off_n_s_per_m']}"
              + (f" alpha {e['alpha']}" if "alpha" in e else "")
              + f"  average grip {e['average_grip_index']:.4f}  ({e['evaluations']} runs, {e['time_s']} s)", flush=True)
    print(f"tuned {len(jobs)} laws in {time.perf_counter() - t0:.0f} s on {workers} workers")
    return {
        "description": "Default gains of ridegym/controllers/semi_active.py: gain_n_s_per_m is c_on (two-state forms) or the "
                       "law's coefficient (continuous forms), off_n_s_per_m is c_off / the floor, per corner "
                       "(front, rear), N s/m.",
        "how": f"ridegym optimise --semi-active: ridegym.agents.optimise.tune_gains (scipy differential "
               f"evolution, seed {seed}, popsize {popsize}, maxiter {maxiter}) maximising the average grip index "
               f"on scenario '{TUNING_SCENARIO}' at control_hz={control_hz:g}, physics_hz={physics_hz:g}, no damper "
               f"delay, parameters in ridegym.controllers.semi_active.tuning_bounds, started from the passive optimum "
               f"(per-corner geometric mean of compression and rebound).",
        "provenance": run_provenance(scenario=TUNING_SCENARIO, objective="average", control_hz=control_hz,
                                     physics_hz=physics_hz, seed=seed, popsize=popsize, maxiter=maxiter),
        "passive_reference": {"damping_n_s_per_m": [round(float(v), 1) for v in c],
                              "average_grip_index": passive.index,
                              "per_corner_n_s_per_m": [round(v, 1) for v in passive_fr],
                              "per_corner_average_grip_index": reference["average_grip_index"]},
        "controllers": {key: results[key] for key in SEMI_ACTIVE_LAWS},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ridegym optimise", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--scenario", action="append", choices=SCENARIO_NAMES,
                        help="scenario to optimise (repeatable); None: all named scenarios")
    add_field_flags(parser, EnvSettings, names=("objective",), helps={"objective": "grip the optimum maximises"})
    parser.add_argument("--delay-ms", type=float, nargs="+", default=[0.0], help="damper delay(s) [ms]")
    add_field_flags(parser, EnvSettings, names=("delay_model", "physics_hz"),
                    helps={"delay_model": "delay model of a non-zero delay (docs/MODEL.md section 4)"})
    parser.add_argument("--grip-measure", default="thesis", choices=list(GRIP_MEASURES),
                        help="what the passive optimum maximises: the thesis's grip index or the tyres' force "
                             "capacity (docs/MODEL.md section 8; --semi-active tunes for the thesis's index)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the optimiser (differential evolution)")
    parser.add_argument("--write", action="store_true", help="also store the results in agents/gains/ (tracked)")
    parser.add_argument("--out-dir", default=None, help="output folder; None: results/optimise/")
    parser.add_argument("--semi-active", action="store_true", help="tune the semi-active laws instead")
    add_field_flags(parser, EnvSettings, names=("control_hz",), defaults={"control_hz": 1_000},
                    helps={"control_hz": "control rate for --semi-active [Hz]"})
    parser.add_argument("--popsize", type=int, default=5, help="differential evolution: population per parameter")
    parser.add_argument("--maxiter", type=int, default=12, help="differential evolution: generations")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (None: this process's CPUs)")
    args = parser.parse_args(argv)
    if args.workers is None:
        args.workers = available_cpus()
    if args.workers < 1 or args.popsize < 1 or args.maxiter < 1 or args.physics_hz <= 0 or args.control_hz <= 0:
        parser.error("--workers, --popsize, --maxiter must be >= 1 and the rates > 0")
    if args.write and args.grip_measure != "thesis":
        parser.error("--write stores the thesis's optima (what the passive controllers read): not with --grip-measure")
    out = output_dir("optimise", out_dir=args.out_dir)

    if args.semi_active:
        data = run_semi_active(args.physics_hz, args.control_hz, args.seed, args.popsize, args.maxiter,
                               args.workers)
        _write_json(out / SEMI_ACTIVE_GAINS_PATH.name, data)
        print(f"wrote {out / SEMI_ACTIVE_GAINS_PATH.name}")
        if args.write:
            _write_json(SEMI_ACTIVE_GAINS_PATH, data)
            print(f"wrote {SEMI_ACTIVE_GAINS_PATH}")
        return 0

    scenarios = args.scenario or list(SCENARIO_NAMES)
    rows = run_passive(scenarios, args.objective, args.delay_ms, args.physics_hz, args.seed, args.delay_model,
                       args.grip_measure)
    _write_json(out / PASSIVE_GAINS_PATH.name, {"provenance": run_provenance(physics_hz=args.physics_hz, seed=args.seed),
                                                "optima": rows})
    print(f"wrote {out / PASSIVE_GAINS_PATH.name}")
    if args.write:
        existing = json.loads(PASSIVE_GAINS_PATH.read_text()) if PASSIVE_GAINS_PATH.is_file() else {}
        keep = [e for e in existing.get("optima", [])
                if not any(e["scenario"] == r["scenario"] and e["objective"] == r["objective"]
                           and e["damper_delay_ms"] == r["damper_delay_ms"] for r in rows)]
        data = {
            "description": "ridegym's passive optima per named scenario (damping order: front compression, "
                           "front rebound, rear compression, rear rebound), from ridegym.agents.optimise.optimise_passive.",
            "provenance": run_provenance(physics_hz=args.physics_hz, seed=args.seed),
            "optima": keep + rows,
        }
        _write_json(PASSIVE_GAINS_PATH, data)
        print(f"wrote {PASSIVE_GAINS_PATH}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
