"""The bound table: per-episode passive floor, classic laws, ``mpc_state`` and the clairvoyant
``mpc_preview``, relative to the passive base, and how the bound converges with its settings.

:func:`passive_floor` is the floor of any damping schedule: the per-episode optimal passive
damping (:func:`ridegym.agents.optimise.optimise_passive`, which knows the whole episode). Every row is
one episode run by :func:`ridegym.simulate` at the settings of a benchmark run (delay model,
damper delay); ``scripts/mpc_bounds.py`` prints the tables and writes docs/BOUNDS.md.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from ridegym.agents.mpc import MPCPreview, MPCSettings, MPCState, SamplingMPC, passive_floor

from ridegym import make_scenario, simulate
from ridegym.controllers.semi_active import Groundhook, Skyhook
from ridegym.envs.evaluation import Controller
from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M
from ridegym.physics.metrics import episode_score
from ridegym.physics.scenarios import Scenario, TrainingSampler
from ridegym.physics.settings import RideSettings

__all__ = [
    "passive_floor",
    "bound_scenarios",
    "DELAY_SETTINGS",
    "BOUND_COLUMNS",
    "bound_rows",
    "convergence_rows",
    "markdown_table",
]

#: (label, settings) of the runs the table reports: no delay, and 3 ms under both delay models
DELAY_SETTINGS: tuple[tuple[str, RideSettings], ...] = (
    ("0 ms", RideSettings()),
    ("3 ms command", RideSettings(damper_delay_s=0.003, delay_model="command")),
    ("3 ms thesis", RideSettings(damper_delay_s=0.003, delay_model="thesis")),
)
#: the table's controllers, in order
BOUND_COLUMNS = ("passive_floor", "skyhook_1khz", "groundhook_1khz", "mpc_state", "mpc_preview")
CLASSIC_HZ = 1000.0


def bound_scenarios(duration_s: float = 3.0, held_out: int = 3, seed: int = 13) -> list[Scenario]:
    """random_road, braking, trail_braking and ``held_out`` draws of the held-out sampler
    (``seed``), all ``duration_s`` long."""
    named = [make_scenario(n, duration_s=duration_s) for n in ("random_road", "braking", "trail_braking")]
    sampler = TrainingSampler(split="held_out", duration_s=duration_s)
    rng = np.random.default_rng(seed)
    drawn = [sampler.sample(rng).replace(name=f"held_out_{k}") for k in range(held_out)]
    return named + drawn


def _episode(scenario: Scenario, settings: RideSettings, controller: Controller | None = None,
             control_hz: float | None = None, damping: np.ndarray | None = None) -> tuple[dict, float]:
    """One episode's metrics and wall time [s]; the plant runs at ``control_hz`` (default: an
    MPC's own decision rate, else 100 Hz)."""
    if control_hz is None:
        own = controller.settings.control_hz if isinstance(controller, SamplingMPC) else None
        control_hz = 100.0 if own is None else float(own)
    t0 = time.perf_counter()
    if controller is None:
        m = simulate(scenario, damping=damping, settings=settings, record_trace=False).metrics
    else:
        m = simulate(scenario, controller=controller, settings=settings.replace(control_hz=control_hz),
                     record_trace=False).metrics
    return m, time.perf_counter() - t0


def _cell(metrics: dict, base: float) -> dict:
    """Score over the passive base's (:func:`ridegym.physics.metrics.episode_score`: 0 for a failed
    episode; NaN when the base scored 0), the grip index, the failure."""
    score = episode_score(metrics)
    return {"ratio": score / base if base > 0 else float("nan"), "index": metrics["average_grip_index"],
            "failure": metrics["failure"]}


def bound_rows(scenarios: Sequence[Scenario], delays: Sequence[tuple[str, RideSettings]] = DELAY_SETTINGS,
               mpc: MPCSettings | None = None, passive_options: dict | None = None) -> list[dict]:
    """One row per (delay setting, scenario): each :data:`BOUND_COLUMNS` controller's average grip
    index relative to the passive base, its failure, and the wall time of its episode [s] (the
    preview's includes computing the floor, its base policy; the floor's is that computation)."""
    mpc = mpc if mpc is not None else MPCSettings()
    rows = []
    for label, settings in delays:
        for scenario in scenarios:
            base, _ = _episode(scenario, settings, damping=BASE_DAMPING_N_S_PER_M)
            b = episode_score(base)
            row: dict = {"delay": label, "scenario": scenario.name, "passive_base": b,
                         "passive_base_failure": base["failure"]}
            preview = MPCPreview(mpc)
            bound = _episode(scenario, settings, preview)  # computes the floor, its base policy
            floor = getattr(preview, "floor", None)
            if floor is None:  # a preview on another base policy: the floor on its own
                floor = passive_floor(scenario, settings, **(passive_options or {}))
            runs: dict[str, tuple[dict, float]] = {
                "passive_floor": (floor.metrics, floor.time_s),
                "skyhook_1khz": _episode(scenario, settings, Skyhook(), CLASSIC_HZ),
                "groundhook_1khz": _episode(scenario, settings, Groundhook(), CLASSIC_HZ),
                "mpc_state": _episode(scenario, settings, MPCState(mpc)),
                "mpc_preview": bound,
            }
            for name, (m, wall_s) in runs.items():
                row[name] = _cell(m, b)
                row[f"{name}_time_s"] = wall_s
            rows.append(row)
    return rows


def convergence_rows(scenario: Scenario, settings: RideSettings, base: MPCSettings,
                     sweeps: dict[str, Sequence[object]], variant: type[SamplingMPC] = MPCPreview) -> list[dict]:
    """The bound as one MPC setting varies at a time around ``base`` (``sweeps``: setting ->
    values; a dict value is a set of changes made together): grip relative to the passive base,
    failure, wall time of the episode [s]."""
    b = episode_score(_episode(scenario, settings, damping=BASE_DAMPING_N_S_PER_M)[0])
    rows = []
    for field, values in sweeps.items():
        for value in values:
            cfg = base.replace(**(value if isinstance(value, dict) else {field: value}))
            m, wall_s = _episode(scenario, settings, variant(cfg))
            rows.append({"setting": field, "value": value, "horizon_steps": cfg.horizon_steps,
                         "samples": cfg.samples, "iterations": cfg.iterations, "method": cfg.method,
                         "verify": cfg.verify, "tail_s": cfg.tail_s, "control_hz": cfg.control_hz,
                         **_cell(m, b), "time_s": wall_s})
    return rows


def _fmt(cell: dict) -> str:
    text = f"{cell['ratio']:.3f}"
    return f"{text} (failed: {cell['failure']})" if cell["failure"] else text


def markdown_table(rows: Sequence[dict]) -> str:
    """The bound table as markdown: ratios to the passive base, and the wall time per episode."""
    head = ["delay", "scenario", "passive base (grip)", *BOUND_COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        base = f"{r['passive_base']:.3f}" + (f" (failed: {r['passive_base_failure']})" if r["passive_base_failure"]
                                             else "")
        lines.append("| " + " | ".join([r["delay"], r["scenario"], base, *(_fmt(r[c]) for c in BOUND_COLUMNS)])
                     + " |")
    times = {c: float(np.mean([r[f"{c}_time_s"] for r in rows])) for c in BOUND_COLUMNS}
    lines += ["", "Wall time per episode [s], mean over the rows: "
              + ", ".join(f"{c} {t:.1f}" for c, t in times.items())]
    return "\n".join(lines)


def convergence_markdown(rows: Sequence[dict]) -> str:
    """The convergence rows as markdown."""
    lines = ["| varied | rate [Hz] | horizon | samples | iterations | method | verify | tail [s] "
             "| mpc / passive base | wall time per episode [s] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['setting']} | {r['control_hz']:g} | {r['horizon_steps']} | {r['samples']} "
                     f"| {r['iterations']} | {r['method']} | {r['verify']} | {r['tail_s']:g} | {_fmt(r)} "
                     f"| {r['time_s']:.1f} |")
    return "\n".join(lines)
