"""ridegym's damping controllers: the thesis's passive settings and lookup tables, ridegym's own
optima and tables, and the classic semi-active laws.

:mod:`agents.registry` names them all (one name per controller, read by the benchmark too);
:func:`baseline_controllers` gives the baselines' factories, :func:`baseline_grip_table` runs them over the
named scenarios and reports the average grip index relative to the thesis base setting
(base passive = 1.00), at 0 and 3 ms damper delay. Nothing here imports torch (the PPO agent
lives in :mod:`agents.ppo`, behind the training extra).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from .base import DampingController, DampingRange, action_to_damping, damping_to_action
from .semi_active import (
    AccelerationDrivenDamper,
    Groundhook,
    HybridSkyhookGroundhook,
    Skyhook,
)

__all__ = [
    "DampingController",
    "DampingRange",
    "action_to_damping",
    "damping_to_action",
    "PassiveController",
    "ThesisLookupTable",
    "RegeneratedLookupTable",
    "load_lookup_csv",
    "Skyhook",
    "Groundhook",
    "HybridSkyhookGroundhook",
    "AccelerationDrivenDamper",
    "baseline_controllers",
    "baseline_grip_table",
    "format_baseline_table",
]

BASE = "passive_base"

if TYPE_CHECKING:
    import pandas as pd

    from ridegym.scenarios import Scenario

    from .lookup import RegeneratedLookupTable, ThesisLookupTable, load_lookup_csv
    from .passive import PassiveController
    from .registry import RegisteredController

# the tables and passive settings read their CSV files with pandas: imported when first named, so
# that the laws (an env's inner law, a kernel law) come without pandas
_LAZY = {"RegeneratedLookupTable": ".lookup", "ThesisLookupTable": ".lookup", "load_lookup_csv": ".lookup",
         "PassiveController": ".passive"}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def baseline_controllers(delay_ms: int = 0,
                         control_hz: float = 1_000) -> dict[str, Callable[[], RegisteredController]]:
    """Factories of the baselines (:mod:`agents.registry`, group ``"baselines"``) for a run at
    ``delay_ms`` damper delay and ``control_hz``.

    Tables and optima are taken for the run's delay where the thesis or ridegym has one (the
    thesis's Appendix B / D, ridegym's ``ridegym_no_delay`` / ``ridegym_delay_3ms`` tables and
    passive optima), so each baseline is compared like for like.
    """
    from .registry import RunSettings, controller_names, make_controller

    run = RunSettings(damper_delay_ms=delay_ms, control_hz=control_hz)
    return {name: (lambda n: lambda: make_controller(n, run))(name) for name in controller_names("baselines")}


def baseline_grip_table(
    scenarios: Sequence[str | Scenario] | None = None,
    delays_ms: Sequence[int] = (0, 3),
    control_hz: float = 1_000,
    semi_active_rates_hz: Sequence[float] = (1_000, 100),
    physics_hz: float = 10_000,
    baselines: Sequence[str] | None = None,
    delay_model: str = "thesis",
) -> pd.DataFrame:
    """Average grip index of every baseline on ``scenarios`` (names or Scenarios; default: the
    named scenarios).

    Passive and lookup controllers run at ``control_hz``; the semi-active laws at each rate of
    ``semi_active_rates_hz`` (the rate matters: they chase the ~26 Hz wheel hop, docs/MODEL.md section 4). ``relative_to_base`` is
    the ratio to the thesis base setting on the same scenario and delay. A non-zero delay runs under
    ``delay_model`` (default the thesis's, whose studies this table redoes; docs/MODEL.md section 10).

    :returns: long table: baseline, control_hz, scenario, damper_delay_ms, the grip indexes,
        ``relative_to_base``, ``failure``.
    """
    import pandas as pd

    from ridegym.optimise import run_controllers
    from ridegym.scenarios import SCENARIO_NAMES

    from .registry import CONTROLLERS, RunSettings, controller_names, make_controller

    names = list(scenarios) if scenarios is not None else list(SCENARIO_NAMES)
    known = controller_names("baselines")
    if baselines is not None and set(baselines) - set(known):
        raise ValueError(f"unknown baseline(s) {sorted(set(baselines) - set(known))}; known: {', '.join(known)}")
    chosen = [b for b in known if baselines is None or b in baselines]
    rows = []
    for delay_ms in delays_ms:
        groups: dict[float, list[str]] = {}
        for b in chosen:
            rates = semi_active_rates_hz if CONTROLLERS[b].feedback else (control_hz,)
            for hz in rates:
                groups.setdefault(float(hz), []).append(b)
        for scenario in names:
            for hz, group in groups.items():
                run = RunSettings(damper_delay_ms=delay_ms, control_hz=hz, delay_model=delay_model)
                metrics = run_controllers(scenario, [make_controller(b, run) for b in group], physics_hz=physics_hz,
                                          control_hz=hz, damper_delay_s=delay_ms / 1e3, names=group,
                                          delay_model=delay_model)
                label = scenario if isinstance(scenario, str) else scenario.name
                for b, m in zip(group, metrics, strict=True):
                    rows.append({"baseline": b, "control_hz": hz, "scenario": label, "damper_delay_ms": delay_ms,
                                 "average_grip_index": m["average_grip_index"],
                                 "front_grip_index": m["front_grip_index"], "rear_grip_index": m["rear_grip_index"],
                                 "failure": m["failure"]})
    table = pd.DataFrame(rows)
    base = table[table.baseline == BASE].set_index(["scenario", "damper_delay_ms"])["average_grip_index"]
    if not base.empty:
        key = list(zip(table.scenario, table.damper_delay_ms, strict=True))
        table["relative_to_base"] = [table.average_grip_index.iloc[i] / base.loc[k] for i, k in enumerate(key)]
    return table


def format_baseline_table(table: pd.DataFrame, value: str = "relative_to_base", digits: int = 3) -> str:
    """A markdown pivot of :func:`baseline_grip_table`: one row per (baseline, rate), one column
    per (scenario, delay). A run that ended early is marked with a dagger: its index covers only
    the part that ran and does not compare with the others."""
    frame = table.assign(
        row=table.baseline + table.control_hz.map(lambda hz: f" @{hz:g} Hz"),
        column=table.scenario + " " + table.damper_delay_ms.map(lambda d: f"{d:g} ms"),
        cell=[f"{v:.{digits}f}" + ("\u2020" if f else "") for v, f in zip(table[value], table.failure, strict=True)],
    )
    pivot = frame.pivot_table(index="row", columns="column", values="cell", aggfunc="first", sort=False)
    lines = ["| baseline | " + " | ".join(pivot.columns) + " |", "|" + "---|" * (len(pivot.columns) + 1)]
    for row, cells in pivot.iterrows():
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    if table.failure.astype(bool).any():
        lines += ["", "\u2020 the run ended early (`failure`); the index covers only the part that ran."]
    return "\n".join(lines)
