"""The baselines' grip table: every baseline controller (the registry's ``"baselines"`` group) on
the named scenarios at 0 and 3 ms damper delay, relative to the thesis's base passive setting
(base = 1.00); ``ridegym reproduce`` appends it to docs/REPRODUCTION.md.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from ridegym.controllers import BASE

if TYPE_CHECKING:
    import pandas as pd

    from ridegym.physics.scenarios import Scenario

__all__ = ["baseline_grip_table", "format_baseline_table"]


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
    from ridegym.agents.optimise import run_controllers

    from ridegym.controllers.registry import CONTROLLERS, RunSettings, controller_names, make_controller
    from ridegym.physics.scenarios import SCENARIO_NAMES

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
