"""Optimisers for damping: the thesis's passive optimisation, and gain tuning for controllers.

The thesis optimised the four damping coefficients with Excel's Solver, between 0.2 and
30 N s/mm (docs/MODEL.md section 11), for the average grip index (or the front grip index under
braking, sections 4.8.7-4.8.9). :func:`optimise_passive` does the same on ridegym's model,
reproducibly:

1. screening: the base setting, any given starts and a scrambled Sobol set (fixed ``seed``) in
   log-damping space, evaluated in batches of one kernel call each (:func:`ridegym.simulate_batch`
   on a reusable :class:`~ridegym.physics.engine.RideEngine`);
2. refinement: L-BFGS-B (scipy) in log-damping space from the best screened point, the
   objective and its central-difference gradient evaluated together in one kernel call
   (``2 n + 1`` candidates).

Everything is deterministic: the same inputs give the same damping to the last bit.

Runs that end early (a ``failure`` such as a wheel airborne too long) are scored
``completed_fraction - 1`` (in [-1, 0)), below every completed run, so the optimiser first
keeps the bike on the road and then maximises grip.

:func:`run_controllers` runs many controllers over one scenario in one engine (one kernel
call per control step), with exactly the stepping of :func:`ridegym.simulate`;
:func:`tune_gains` tunes a controller's parameters with scipy's differential evolution
(vectorised over a generation, fixed seed) on top of it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import differential_evolution, minimize
from scipy.stats import qmc

from ridegym.envs.evaluation import Controller, attach_plant, controller_decider, drive
from ridegym.envs.simulate import simulate_batch
from ridegym.physics.actions import DampingRange
from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M, RideEngine
from ridegym.physics.metrics import grip_key, measure_of
from ridegym.physics.params import VehicleParams
from ridegym.physics.scenarios import Scenario, TrainingSampler, resolve_scenario, shared_inputs
from ridegym.physics.settings import RideSettings

__all__ = [
    "OBJECTIVES",
    "PASSIVE_BOUNDS_N_S_PER_M",
    "PassiveOptimum",
    "GainTuningResult",
    "objective_score",
    "optimise_passive",
    "maximise_batched",
    "worst_if_nan",
    "run_controllers",
    "tune_gains",
    "passive_batch_width",
    "run_provenance",
]

#: objective name -> metric maximised under the thesis's grip measure (thesis 4.6.1-4.6.3); under
#: another measure, :func:`ridegym.physics.metrics.grip_key` names it
OBJECTIVES = {"average": "average_grip_index", "front": "front_grip_index", "rear": "rear_grip_index"}
#: the thesis optimiser's search range, 0.2-30 N s/mm (docs/MODEL.md section 11) [N s/m]
PASSIVE_BOUNDS_N_S_PER_M = (200.0, 30_000.0)
N_DAMPERS = 4


def passive_batch_width(n_parameters: int = N_DAMPERS) -> int:
    """Candidates per kernel call in the refinement: the point and its 2 n central differences."""
    return 2 * n_parameters + 1


def objective_score(metrics: dict, objective: str, duration_s: float) -> float:
    """The value maximised: the objective's figure under the grip measure the metrics name
    (:func:`ridegym.physics.metrics.grip_key`; the thesis's index by default) for a completed run,
    else ``completed_fraction - 1`` (< 0, below any completed run)."""
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {sorted(OBJECTIVES)}, got {objective!r}")
    if metrics.get("failure"):
        return min(float(metrics["duration_s"]) / duration_s, 1.0) - 1.0 - 1e-9
    return float(metrics[grip_key(objective, measure_of(metrics))])


def _as_scenario(scenario: object, scenario_seed: int | None) -> Scenario:
    spec = resolve_scenario(scenario)
    if isinstance(spec, TrainingSampler):
        return spec.sample(np.random.default_rng(scenario_seed))
    return spec


@dataclass
class PassiveOptimum:
    """Result of :func:`optimise_passive`.

    ``index`` is the objective's grip figure under ``grip_measure`` (the thesis's grip index by
    default) at ``damping_n_s_per_m`` [N s/m] (``score`` equals it for a completed run); ``metrics``
    are all metrics there; ``base_index`` is the objective with the thesis base setting (2.5 / 3.0
    N s/mm) on the optimised dampers; ``time_s`` the wall time taken.
    """

    scenario: str
    objective: str
    damping_n_s_per_m: np.ndarray
    index: float
    score: float
    metrics: dict
    base_index: float
    evaluations: int
    kernel_calls: int
    time_s: float
    physics_hz: float
    damper_delay_s: float
    message: str = ""
    settings: dict = field(default_factory=dict)
    delay_model: str = "command"
    grip_measure: str = "thesis"

    def to_dict(self) -> dict:
        """JSON-ready summary (damping in N s/m and, for reading, N s/mm)."""
        return {
            "scenario": self.scenario,
            "objective": self.objective,
            "damper_delay_ms": round(self.damper_delay_s * 1e3, 6),
            "delay_model": self.delay_model,
            "physics_hz": self.physics_hz,
            "damping_n_s_per_m": [round(float(c), 3) for c in self.damping_n_s_per_m],
            "damping_n_s_per_mm": [round(float(c) / 1000.0, 4) for c in self.damping_n_s_per_m],
            "grip_measure": self.grip_measure,
            "index": self.index,
            "base_index": self.base_index,
            "failure": self.metrics.get("failure", ""),
            "front_grip_index": self.metrics["front_grip_index"],
            "rear_grip_index": self.metrics["rear_grip_index"],
            "average_grip_index": self.metrics["average_grip_index"],
            "evaluations": self.evaluations,
            "kernel_calls": self.kernel_calls,
            "time_s": round(self.time_s, 3),
            "message": self.message,
            "settings": self.settings,
        }


def worst_if_nan(values: object) -> np.ndarray:
    """``values`` as float64 with NaN (a run that gave no number) replaced by ``-inf``, the worst
    value: ``np.argmax`` and ``max`` would otherwise let a NaN win, or hide the best."""
    v = np.asarray(values, dtype=np.float64)
    return np.where(np.isnan(v), -np.inf, v)


def maximise_batched(
    evaluate: Callable[[np.ndarray], np.ndarray],
    lower: np.ndarray,
    upper: np.ndarray,
    starts: np.ndarray | None = None,
    n_screen: int = 8,
    seed: int = 0,
    fd_step: float = 0.02,
    max_iterations: int = 60,
    local_starts: int = 1,
    ftol: float = 1e-6,
) -> tuple[np.ndarray, float, dict]:
    """Maximise a batched function of ``x`` in the box ``[lower, upper]``; deterministic.

    ``evaluate(X)`` takes (k, n) points and returns (k,) values. Screening evaluates ``starts``
    and ``n_screen`` scrambled Sobol points (``seed``) in one call; L-BFGS-B then refines the
    ``local_starts`` best with central-difference gradients (step ``fd_step``), each value and
    gradient in one call of ``2 n + 1`` points. Returns the best point ever evaluated, its value
    and counters (``evaluations``, ``calls``, ``message``).
    """
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    n = lower.size
    counters = {"evaluations": 0, "calls": 0}
    best_x: np.ndarray | None = None
    best_f = -math.inf

    def run(points: np.ndarray) -> np.ndarray:
        nonlocal best_x, best_f
        values = worst_if_nan(evaluate(points))
        counters["evaluations"] += points.shape[0]
        counters["calls"] += 1
        k = int(np.argmax(values))
        if values[k] > best_f:
            best_x, best_f = points[k].copy(), float(values[k])
        return values

    screen = [] if starts is None else [np.clip(np.atleast_2d(starts), lower, upper)]
    if n_screen > 0:
        unit = qmc.Sobol(n, scramble=True, rng=seed).random(n_screen)
        screen.append(lower + unit * (upper - lower))
    points = np.vstack(screen)
    values = run(points)
    order = np.argsort(-values, kind="stable")
    messages = []

    def value_and_gradient(x: np.ndarray) -> tuple[float, np.ndarray]:
        # central differences, each probe kept inside the box (one-sided at a bound)
        plus = np.minimum(x + fd_step, upper)
        minus = np.maximum(x - fd_step, lower)
        probe = np.tile(x, (2 * n + 1, 1))
        for i in range(n):
            probe[1 + 2 * i, i] = plus[i]
            probe[2 + 2 * i, i] = minus[i]
        f = run(probe)
        gradient = (f[1::2] - f[2::2]) / (plus - minus)
        return -float(f[0]), -gradient

    for k in order[:local_starts]:
        result = minimize(
            value_and_gradient, points[k], jac=True, method="L-BFGS-B", bounds=list(zip(lower, upper, strict=True)),
            options={"maxiter": max_iterations, "maxfun": 3 * max_iterations, "maxls": 10, "ftol": ftol,
                     "gtol": 1e-5},
        )
        messages.append(str(result.message))
    if best_x is None:
        raise ValueError("evaluate returned no value above -inf (every value -inf or NaN)")
    return best_x, best_f, counters | {"message": "; ".join(messages)}


def optimise_passive(
    scenario: object,
    objective: str = "average",
    params: VehicleParams | None = None,
    physics_hz: float | None = None,
    damper_delay_s: float | None = None,
    valve_lag_s: float = 0.0,
    engine: RideEngine | None = None,
    starts_n_s_per_m: Sequence[Sequence[float]] | None = None,
    bounds_n_s_per_m: tuple[float, float] = PASSIVE_BOUNDS_N_S_PER_M,
    n_screen: int = 8,
    seed: int = 0,
    local_starts: int = 1,
    max_iterations: int = 60,
    scenario_seed: int | None = None,
    free_dampers: Sequence[int] | None = None,
    fixed_n_s_per_m: Sequence[float] | None = None,
    delay_model: str | None = None,
    grip_measure: str | None = None,
) -> PassiveOptimum:
    """Optimise the four passive coefficients for ``scenario`` and ``objective``.

    :param scenario: a name, a :class:`~ridegym.physics.scenarios.Scenario` or a sampler (drawn with
        ``scenario_seed``).
    :param objective: ``"average"``, ``"front"`` or ``"rear"`` grip (thesis 4.6.1), as the grip
        measure ``grip_measure`` has it (default the thesis's index; ``"capacity"``: the tyres' force
        capacity, docs/MODEL.md section 8; with ``engine``, the engine's).
    :param engine: a reusable engine (``n_envs`` = :func:`passive_batch_width`, its physics rate,
        damper delay and delay model are used); built here when None (default 10 kHz, no delay).
    :param starts_n_s_per_m: extra start points [N s/m] screened with the base setting.
    :param bounds_n_s_per_m: search box for every coefficient (default 200-30 000 N s/m).
    :param free_dampers: indices (``DAMPING_ORDER``) of the coefficients optimised, e.g. ``(0, 1)``
        for the front damper only (thesis Table 4-4, 4-16); the others stay at ``fixed_n_s_per_m``
        (default: the base setting). None: all four.
    :returns: damping [N s/m], index and wall time; deterministic for fixed arguments.
    """
    t0 = time.perf_counter()
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {sorted(OBJECTIVES)}, got {objective!r}")
    lo, hi = bounds_n_s_per_m
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ValueError(f"bounds_n_s_per_m must be 0 < low < high, got {bounds_n_s_per_m!r}")
    scen = _as_scenario(scenario, scenario_seed)
    duration_s = scen.duration_s
    assert duration_s is not None  # resolved at construction
    width = passive_batch_width()
    if engine is None:
        engine = RideEngine(width, params, 10_000 if physics_hz is None else physics_hz,
                            10_000 if physics_hz is None else physics_hz,
                            0.0 if damper_delay_s is None else damper_delay_s, valve_lag_s, delay_model=delay_model,
                            settings=None if grip_measure is None else RideSettings(grip_measure=grip_measure))
    else:
        for name, asked, have in (("physics_hz", physics_hz, engine.physics_hz),
                                  ("damper_delay_s", damper_delay_s, engine.damper_delay_s)):
            if asked is not None and not math.isclose(asked, have, abs_tol=1e-12):
                raise ValueError(f"{name}={asked!r} differs from the engine's {have!r}")
        if delay_model is not None and delay_model != engine.delay_model:
            raise ValueError(f"delay_model={delay_model!r} differs from the engine's {engine.delay_model!r}")
        if grip_measure is not None and grip_measure != engine.settings.grip_measure:
            raise ValueError(f"grip_measure={grip_measure!r} differs from the engine's {engine.settings.grip_measure!r}")
        if params is not None and params != engine.params:
            raise ValueError("params differ from the engine's params")
    chunk = engine.n_envs
    free = np.arange(N_DAMPERS) if free_dampers is None else np.unique(np.asarray(free_dampers, dtype=np.int64))
    if free.size == 0 or free.min() < 0 or free.max() >= N_DAMPERS:
        raise ValueError(f"free_dampers must be indices 0-3, got {free_dampers!r}")
    fixed = np.asarray(BASE_DAMPING_N_S_PER_M if fixed_n_s_per_m is None else fixed_n_s_per_m, dtype=np.float64)
    if fixed.shape != (N_DAMPERS,) or not np.all(np.isfinite(fixed)) or np.any(fixed < 0):
        raise ValueError(f"fixed_n_s_per_m must be 4 finite values >= 0 N s/m, got {fixed_n_s_per_m!r}")
    metrics_of: dict[bytes, dict] = {}

    def full(log_free: np.ndarray) -> np.ndarray:
        damping = np.tile(fixed, (log_free.shape[0], 1))
        damping[:, free] = np.exp(log_free)
        return damping

    def evaluate(log_free: np.ndarray) -> np.ndarray:
        damping = full(log_free)
        scores = np.empty(damping.shape[0])
        for s in range(0, damping.shape[0], chunk):
            for k, m in enumerate(simulate_batch(scen, damping[s:s + chunk], engine=engine)):
                scores[s + k] = objective_score(m, objective, duration_s)
                metrics_of[log_free[s + k].tobytes()] = m
        return scores

    base = np.clip(BASE_DAMPING_N_S_PER_M, lo, hi)
    starts = [base] + ([] if starts_n_s_per_m is None else [np.asarray(s, dtype=np.float64)
                                                            for s in starts_n_s_per_m])
    start_points = np.log(np.clip(np.vstack(starts), lo, hi))[:, free]
    lower = np.full(free.size, math.log(lo))
    upper = np.full(free.size, math.log(hi))
    x, f, info = maximise_batched(evaluate, lower, upper, start_points, n_screen, seed,
                                  max_iterations=max_iterations, local_starts=local_starts)
    base_metrics = metrics_of[start_points[0].tobytes()]
    best_metrics = metrics_of[x.tobytes()]
    damping = full(x[None, :])[0]
    key = grip_key(objective, engine.settings.grip_measure)
    return PassiveOptimum(
        scenario=scen.name,
        objective=objective,
        damping_n_s_per_m=damping,
        index=float(best_metrics[key]),
        score=f,
        metrics=best_metrics,
        base_index=float(base_metrics[key]),
        evaluations=info["evaluations"],
        kernel_calls=info["calls"],
        time_s=time.perf_counter() - t0,
        physics_hz=engine.physics_hz,
        damper_delay_s=engine.damper_delay_s,
        delay_model=engine.delay_model,
        grip_measure=engine.settings.grip_measure,
        message=info["message"],
        settings={"n_screen": n_screen, "seed": seed, "local_starts": local_starts,
                  "free_dampers": free.tolist(), "fixed_n_s_per_m": fixed.tolist(),
                  "max_iterations": max_iterations, "bounds_n_s_per_m": [lo, hi],
                  "method": "Sobol screening + L-BFGS-B in log damping, batched central differences"},
    )


# ---------------------------------------------------------------------------- controllers
def run_controllers(
    scenario: object,
    controllers: Sequence[Controller],
    params: VehicleParams | None = None,
    physics_hz: float = 10_000,
    control_hz: float = 100,
    damper_delay_s: float = 0.0,
    valve_lag_s: float = 0.0,
    damping_range: DampingRange | None = None,
    observation: str = "sensors",
    scenario_seed: int | None = None,
    names: Sequence[str] | None = None,
    delay_model: str | None = None,
) -> list[dict]:
    """Metrics of each controller over ``scenario``, all advanced together in one engine.

    (Many controllers on one scenario; :func:`ridegym.envs.evaluation.evaluate_controllers` is the
    converse, one controller on many scenarios. Both run :func:`ridegym.envs.evaluation.drive`.)

    Same stepping as ``simulate(scenario, controller=c, ...)`` (commands checked and clipped to
    ``damping_range``, a failed slot stops being driven), so the metrics match it exactly.
    ``names`` (registry names, one per controller) label a controller's bad output.
    """
    if len(controllers) == 0:
        return []
    scen = _as_scenario(scenario, scenario_seed)
    p = params if params is not None else VehicleParams()
    rng = damping_range if damping_range is not None else DampingRange()
    n = len(controllers)
    engine = RideEngine(n, p, physics_hz, control_hz, damper_delay_s, valve_lag_s, observation=observation,
                        delay_model=delay_model)
    inputs = shared_inputs(scen, p.wheelbase_m)
    for i, controller in enumerate(controllers):
        controller.reset()
        engine.load(i, inputs)
    attach_plant(controllers, engine)
    drive(engine, controller_decider(list(controllers), names), rng)
    return [engine.metrics(i) for i in range(n)]


@dataclass
class GainTuningResult:
    """Result of :func:`tune_gains`: best parameter vector ``x``, its index and metrics."""

    x: np.ndarray
    index: float
    score: float
    metrics: dict
    evaluations: int
    time_s: float
    settings: dict

    def to_dict(self) -> dict:
        return {"x": [float(v) for v in self.x], "index": self.index, "score": self.score,
                "failure": self.metrics.get("failure", ""), "evaluations": self.evaluations,
                "time_s": round(self.time_s, 2), "settings": self.settings}


def tune_gains(
    make_controller: Callable[[np.ndarray], Controller],
    bounds: Sequence[tuple[float, float]],
    scenario: object = "random_road",
    objective: str = "average",
    x0: Sequence[float] | np.ndarray | None = None,
    params: VehicleParams | None = None,
    physics_hz: float = 10_000,
    control_hz: float = 1_000,
    damper_delay_s: float = 0.0,
    valve_lag_s: float = 0.0,
    damping_range: DampingRange | None = None,
    seed: int = 0,
    popsize: int = 5,
    maxiter: int = 12,
    scenario_seed: int | None = None,
    delay_model: str | None = None,
) -> GainTuningResult:
    """Tune the parameters ``x`` of ``make_controller(x)`` for ``objective`` on ``scenario``.

    scipy's differential evolution (``best1bin``, Sobol initial population, ``rng=seed``,
    deferred updating, no polish), each generation evaluated in one :func:`run_controllers`
    batch. ``x0`` (e.g. a passive-equivalent setting) joins the initial population. The caller
    chooses the parameterisation (log gains keep a 150:1 range well scaled).
    """
    t0 = time.perf_counter()
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {sorted(OBJECTIVES)}, got {objective!r}")
    scen = _as_scenario(scenario, scenario_seed)
    duration_s = scen.duration_s
    assert duration_s is not None  # resolved at construction
    evaluated: list[tuple[float, np.ndarray, dict]] = []

    def batch(x_columns: np.ndarray) -> np.ndarray:
        xs = np.atleast_2d(np.asarray(x_columns, dtype=np.float64).T)
        metrics = run_controllers(scen, [make_controller(x) for x in xs], params, physics_hz, control_hz,
                                       damper_delay_s, valve_lag_s, damping_range, delay_model=delay_model)
        scores = worst_if_nan([objective_score(m, objective, duration_s) for m in metrics])
        evaluated.extend((float(s), x.copy(), m) for s, x, m in zip(scores, xs, metrics, strict=True))
        return -scores

    differential_evolution(
        batch, list(bounds), rng=seed, popsize=popsize, maxiter=maxiter, init="sobol", polish=False,
        updating="deferred", vectorized=True, x0=None if x0 is None else np.asarray(x0, dtype=np.float64),
        tol=1e-6,
    )
    score, x, metrics = max(evaluated, key=lambda e: e[0])
    return GainTuningResult(
        x=x, index=float(metrics[OBJECTIVES[objective]]), score=score, metrics=metrics,
        evaluations=len(evaluated), time_s=time.perf_counter() - t0,
        settings={"method": "scipy differential_evolution (best1bin, Sobol init, deferred, vectorised)",
                  "seed": seed, "popsize": popsize, "maxiter": maxiter, "scenario": scen.name,
                  "objective": objective, "physics_hz": physics_hz, "control_hz": control_hz,
                  "damper_delay_s": damper_delay_s, "bounds": [list(b) for b in bounds]},
    )


def run_provenance(command: Sequence[str] | None = None, **settings: object) -> dict:
    """Where a generated result came from: command, settings, date (UTC), ridegym version and
    the git commit of the working tree (with ``-dirty`` when it has local changes)."""
    import datetime
    import subprocess
    import sys
    from pathlib import Path

    from ridegym import __version__

    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                                check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "ridegym"], cwd=root, capture_output=True,
                               text=True, check=True, timeout=10).stdout.strip()
        commit += "-dirty" if dirty else ""
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    return {
        "command": " ".join(command if command is not None else sys.argv),
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "ridegym_version": __version__,
        "git_commit": commit,
        **settings,
    }
