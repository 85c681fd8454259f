"""Does the env's return rank controllers as the grip index and the benchmark's score do?

Reads the benchmark's per-episode rows (``ridegym benchmark`` writes them; the committed copy is
docs/benchmark_results.csv) and, per delay configuration and scenario, takes the controllers run
at one control rate (the return sums one reward per control step, so only runs at one rate share
a scale): the Spearman rank correlation of the episode return with the episode's average grip
index and with its benchmark score (the index, 0 for a failed episode).

    PYTHONPATH=$PWD .venv/bin/python scripts/reward_check.py [--csv docs/benchmark_results.csv] [--control-hz 100]

Prints a markdown table: per delay configuration, the correlation's quartiles over the scenarios
and the scenarios where it is lowest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from ridegym.agents.benchmark_runs import scored
from scipy.stats import spearmanr

from ridegym.core.field_flags import parse_into


@dataclass
class Args:
    csv: str = "docs/benchmark_results.csv"
    """the benchmark's per-episode rows"""
    control_hz: int = 100
    """the control rate whose runs are ranked [Hz]"""
    lowest: int = 3
    """scenarios listed with the lowest correlation"""


def correlations(df: pd.DataFrame, control_hz: int) -> pd.DataFrame:
    """Per (delay, scenario): the runs at ``control_hz``, their number, and the rank correlations
    of ``return`` with ``average_grip_index`` and with ``score`` (:func:`scored`)."""
    df = scored(df[df.control_hz == control_hz].reset_index(drop=True))
    rows = []
    for (delay, scenario), g in df.groupby(["delay", "scenario"]):
        if g["return"].nunique() < 3:
            continue
        rows.append({"delay": delay, "scenario": scenario, "family": g.family.iloc[0], "runs": len(g),
                     "rho_grip": float(spearmanr(g["return"], g["average_grip_index"]).statistic),
                     "rho_score": float(spearmanr(g["return"], g["score"]).statistic)})
    return pd.DataFrame(rows)


def markdown(r: pd.DataFrame, lowest: int) -> str:
    lines = ["| delay | scenarios | runs each | rho(return, grip): min / 25 % / median | rho(return, score): min / 25 % "
             "/ median | lowest (scenario: rho grip) |", "|---|---|---|---|---|---|"]
    def quartiles(values: pd.Series) -> str:
        return " / ".join(f"{v:.3f}" for v in np.quantile(values, [0.0, 0.25, 0.5]))

    for delay, g in r.groupby("delay"):
        worst = g.nsmallest(lowest, "rho_grip")
        lines.append(f"| {delay} | {len(g)} | {int(g.runs.median())} | {quartiles(g.rho_grip)} | {quartiles(g.rho_score)} | "
                     + ", ".join(f"{s}: {v:.3f}" for s, v in zip(worst.scenario, worst.rho_grip)) + " |")
    return "\n".join(lines) + "\n"


def main() -> int:
    args = parse_into(Args, __doc__)  # a flag per field, its help the string under it
    df = pd.read_csv(args.csv, dtype={"policy": str}, keep_default_na=False, na_values={"return": [""]})
    print(markdown(correlations(df, args.control_hz), args.lowest), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
