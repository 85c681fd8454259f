"""Lookup-table damping: the thesis's bank angle x brake pressure tables as controllers.

The thesis (section 4.9.1) proposes a "reactive" active suspension that reads bank angle and
brake pressure and looks the damping up in its optimised tables: Appendix B (Tables 7-1 to 7-6,
no damper delay) and Appendix D (Tables 7-8 to 7-13, 3 ms delay), both bank 0-50 deg by 10 x
brake 0-14 bar by 1. :class:`ThesisLookupTable` does that in two ways:

* ``mode="grid"``: bilinear interpolation in the appendix grid, in ``|bank angle|`` (the table
  is for lean either way) and brake pressure, clamped at the grid edges;
* ``mode="bank_plus_brake"``: the construction the thesis describes (4.8.9, 4.9.1): the bank
  optimum (Table 4-18 without delay, Table 4-20 with 3 ms) interpolated in ``|bank|``, plus the
  change per bar of Table 4-19 (= Table 4-22) accumulated up to the brake pressure. At the grid
  nodes this reproduces the appendix to within the tables' print rounding (<= 0.002 N s/mm).

:class:`RegeneratedLookupTable` is the same controller on a table that ridegym regenerated on
its own model (``lookup_tables/ridegym_*.csv``, written by ``ridegym lookup --write``).

All tables hold damping in N s/mm as the thesis prints it; it is converted to N s/m once, in
:func:`load_lookup_csv`. A table file may start with ``#`` comment lines; lines of the form
``# key: <JSON value>`` are its provenance (:attr:`LookupGrid.provenance`).
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ridegym.controllers.base import DampingController, DampingRange
from ridegym.controllers.passive import N_S_PER_M_PER_N_S_PER_MM, THESIS_DAMPING_COLUMNS
from ridegym.lookup_tables import TABLE_DIR
from ridegym.physics.observation import OBS_BANK, OBS_BRAKE
from ridegym.physics.roads import csv_numbers, repeated_header_names

__all__ = [
    "LookupGrid",
    "load_lookup_csv",
    "ThesisLookupTable",
    "RegeneratedLookupTable",
    "THESIS_GRID_FILES",
    "REGENERATED_GRID_FILES",
    "bank_plus_brake_damping",
    "read_table_with_provenance",
]

BANK_COLUMN = "bank_angle_deg"
BRAKE_COLUMN = "brake_pressure_bar"
REQUIRED_COLUMNS = (BANK_COLUMN, BRAKE_COLUMN) + THESIS_DAMPING_COLUMNS
CHANGE_COLUMNS = tuple(c.replace("_nsmm", "_change_nsmm") for c in THESIS_DAMPING_COLUMNS)

# delay [ms] -> appendix grid (Appendix B: no delay; Appendix D: 3 ms)
THESIS_GRID_FILES = {0: "thesis_appendix_b_no_delay.csv", 3: "thesis_appendix_d_delay_3ms.csv"}
# delay [ms] -> bank optimum of the bank_plus_brake construction (Table 4-18 / Table 4-20)
THESIS_BANK_FILES = {0: "thesis_table_4_18.csv", 3: "thesis_table_4_20.csv"}
# change in damping per bar (Table 4-19; Table 4-22 prints the same numbers)
THESIS_BRAKE_CHANGE_FILE = "thesis_table_4_19.csv"
REGENERATED_GRID_FILES = {0: "ridegym_no_delay.csv", 3: "ridegym_delay_3ms.csv"}


@dataclass(frozen=True)
class LookupGrid:
    """A complete bank x brake damping grid.

    :ivar bank_angles_deg: (nb,) ascending grid of bank angles [deg].
    :ivar brake_pressures_bar: (np,) ascending grid of brake pressures [bar].
    :ivar damping_n_s_per_m: (nb, np, 4) damping [N s/m] in ``DAMPING_ORDER``.
    :ivar frame: the table as read (all columns, damping still in N s/mm).
    :ivar provenance: ``# key: value`` header lines of the file.
    """

    path: Path
    bank_angles_deg: np.ndarray
    brake_pressures_bar: np.ndarray
    damping_n_s_per_m: np.ndarray
    frame: pd.DataFrame = field(repr=False)
    provenance: dict = field(default_factory=dict, repr=False)

    def damping_at(self, bank_angle_deg: float, brake_pressure_bar: float) -> np.ndarray:
        """Bilinear damping [N s/m] at ``|bank_angle_deg|`` and ``brake_pressure_bar``, clamped
        to the grid's edges (beyond 50 deg or 14 bar the edge values hold)."""
        return bilinear(self.bank_angles_deg, self.brake_pressures_bar, self.damping_n_s_per_m,
                        abs(float(bank_angle_deg)), float(brake_pressure_bar))


def _bracket_many(grid: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_bracket` for an array of ``x``."""
    x = np.clip(x, grid[0], grid[-1])
    if grid.size == 1:
        zeros = np.zeros(x.shape, dtype=np.int64)
        return zeros, zeros, np.zeros(x.shape)
    hi = np.clip(np.searchsorted(grid, x, side="right"), 1, grid.size - 1)
    lo = hi - 1
    return lo, hi, np.clip((x - grid[lo]) / (grid[hi] - grid[lo]), 0.0, 1.0)


def _bracket(grid: np.ndarray, x: float) -> tuple[int, int, float]:
    """Indices (lo, hi) and weight of ``x`` on ``grid`` (ascending), clamped to its ends."""
    if grid.size == 1 or x <= grid[0]:
        return 0, 0, 0.0
    if x >= grid[-1]:
        return grid.size - 1, grid.size - 1, 0.0
    hi = int(np.searchsorted(grid, x, side="right"))
    lo = hi - 1
    return lo, hi, (x - grid[lo]) / (grid[hi] - grid[lo])


def bilinear_many(xs: np.ndarray, ys: np.ndarray, values: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """:func:`bilinear` at arrays of points: (N,) x and y -> (N, ...) values."""
    i0, i1, wx = _bracket_many(xs, np.asarray(x, dtype=np.float64))
    j0, j1, wy = _bracket_many(ys, np.asarray(y, dtype=np.float64))
    wx, wy = wx[:, None], wy[:, None]
    top = (1.0 - wy) * values[i0, j0] + wy * values[i0, j1]
    bottom = (1.0 - wy) * values[i1, j0] + wy * values[i1, j1]
    return (1.0 - wx) * top + wx * bottom


def bilinear(xs: np.ndarray, ys: np.ndarray, values: np.ndarray, x: float, y: float) -> np.ndarray:
    """Bilinear interpolation of ``values[(i, j), ...]`` at (x, y), clamped to the grid."""
    i0, i1, wx = _bracket(xs, x)
    j0, j1, wy = _bracket(ys, y)
    top = (1.0 - wy) * values[i0, j0] + wy * values[i0, j1]
    bottom = (1.0 - wy) * values[i1, j0] + wy * values[i1, j1]
    return (1.0 - wx) * top + wx * bottom


def read_table_with_provenance(path: str | Path) -> tuple[pd.DataFrame, dict]:
    """A CSV whose leading ``#`` lines are comments; ``# key: <JSON>`` lines become provenance.

    No validation beyond parsing (see :func:`load_lookup_csv`) and a header naming a column
    twice, refused with :class:`ValueError`.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except UnicodeDecodeError as exc:
        raise ValueError(f"lookup table {path} is not a UTF-8 text CSV: {exc}") from exc
    lines = text.splitlines(keepends=True)
    provenance: dict = {}
    n_header = 0
    for line in lines:
        if not line.startswith("#"):
            break
        n_header += 1
        body = line[1:].strip()
        key, sep, value = body.partition(":")
        if sep and key and " " not in key.strip():
            try:
                provenance[key.strip()] = json.loads(value)
            except json.JSONDecodeError:
                provenance[key.strip()] = value.strip()
    rest = "".join(lines[n_header:])
    if not rest.strip():
        raise ValueError(f"lookup table {path} has no header row and no data")
    try:
        frame = pd.read_csv(io.StringIO(rest))
    except pd.errors.ParserError as exc:
        raise ValueError(f"lookup table {path} is not a valid CSV: {exc}") from exc
    repeated = repeated_header_names(io.StringIO(rest))
    if repeated:
        raise ValueError(f"lookup table {path}: column {repeated[0]!r} appears more than once in the header")
    return frame, provenance


def load_lookup_csv(path: str | Path) -> LookupGrid:
    """Read and validate a bank x brake table in the Appendix B format.

    Required columns: ``bank_angle_deg``, ``brake_pressure_bar`` and the four ``*_nsmm`` damping
    columns (N s/mm, converted to N s/m here). Every (bank, brake) pair of the grid spanned by
    the distinct values must appear exactly once with four finite, non-negative values.

    :raises ValueError: naming the file and the missing column, the missing or duplicated cell,
        or the bad value.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"lookup table {path} " + ("is a folder, not a file" if path.is_dir() else "does not exist"))
    frame, provenance = read_table_with_provenance(path)
    missing = [c for c in REQUIRED_COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"lookup table {path} is missing column(s) {missing} (has {list(frame.columns)})")
    if frame.empty:
        raise ValueError(f"lookup table {path} has no data rows")
    numeric = {}
    for column in REQUIRED_COLUMNS:
        values = csv_numbers(frame[column])[0]  # NaN for text, booleans and blanks
        bad = ~np.isfinite(values)
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            where = ""
            if column not in (BANK_COLUMN, BRAKE_COLUMN):
                where = f" (cell bank_angle_deg={frame[BANK_COLUMN].iloc[row]}, " \
                        f"brake_pressure_bar={frame[BRAKE_COLUMN].iloc[row]})"
            raise ValueError(f"lookup table {path}: data row {row}{where} has no valid {column}: "
                             f"{frame[column].iloc[row]!r}")
        numeric[column] = values
    banks = np.unique(numeric[BANK_COLUMN])
    brakes = np.unique(numeric[BRAKE_COLUMN])
    if np.any(numeric[BRAKE_COLUMN] < 0):
        raise ValueError(f"lookup table {path}: brake_pressure_bar must be >= 0")
    cell_row: dict[tuple[float, float], int] = {}
    for row, key in enumerate(zip(numeric[BANK_COLUMN], numeric[BRAKE_COLUMN], strict=True)):
        if key in cell_row:
            raise ValueError(f"lookup table {path}: cell bank_angle_deg={key[0]:g}, brake_pressure_bar={key[1]:g} "
                             f"appears twice (data rows {cell_row[key]} and {row})")
        cell_row[key] = row
    holes = [(b, p) for b in banks for p in brakes if (b, p) not in cell_row]
    if holes:
        listed = ", ".join(f"(bank_angle_deg={b:g}, brake_pressure_bar={p:g})" for b, p in holes[:5])
        more = f" and {len(holes) - 5} more" if len(holes) > 5 else ""
        raise ValueError(f"lookup table {path} has a hole in its grid: missing cell(s) {listed}{more}")
    damping = np.empty((banks.size, brakes.size, 4))
    for i, b in enumerate(banks):
        for j, p in enumerate(brakes):
            row = cell_row[(b, p)]
            damping[i, j] = [numeric[c][row] for c in THESIS_DAMPING_COLUMNS]
    if np.any(damping < 0):
        i, j, k = (int(v[0]) for v in np.nonzero(damping < 0))
        raise ValueError(f"lookup table {path}: negative {THESIS_DAMPING_COLUMNS[k]} at bank_angle_deg="
                         f"{banks[i]:g}, brake_pressure_bar={brakes[j]:g}")
    damping *= N_S_PER_M_PER_N_S_PER_MM
    for a in (banks, brakes, damping):
        a.setflags(write=False)
    return LookupGrid(path, banks, brakes, damping, frame, provenance)


def bank_plus_brake_damping(delay_ms: int) -> LookupGrid:
    """The thesis's construction on the appendix grid: bank optimum (Table 4-18 / 4-20 at each
    bank angle) plus the Table 4-19 changes accumulated from 0 bar up to each pressure."""
    if delay_ms not in THESIS_BANK_FILES:
        raise ValueError(f"delay_ms must be one of {sorted(THESIS_BANK_FILES)}, got {delay_ms!r}")
    bank_path = TABLE_DIR / THESIS_BANK_FILES[delay_ms]
    change_path = TABLE_DIR / THESIS_BRAKE_CHANGE_FILE
    bank_table = pd.read_csv(bank_path)
    change_table = pd.read_csv(change_path)
    for table, p, columns in ((bank_table, bank_path, (BANK_COLUMN,) + THESIS_DAMPING_COLUMNS),
                              (change_table, change_path, (BRAKE_COLUMN,) + CHANGE_COLUMNS)):
        missing = [c for c in columns if c not in table.columns]
        if missing:
            raise ValueError(f"table {p} is missing column(s) {missing}")
    bank_table = bank_table.sort_values(BANK_COLUMN)
    change_table = change_table.sort_values(BRAKE_COLUMN)
    brakes = change_table[BRAKE_COLUMN].to_numpy(dtype=np.float64)
    if brakes[0] != 0 or np.any(np.diff(brakes) != 1):
        raise ValueError(f"table {change_path} must list every brake pressure from 0 bar in 1 bar steps")
    cumulative = np.cumsum(change_table[list(CHANGE_COLUMNS)].to_numpy(dtype=np.float64), axis=0)
    banks = bank_table[BANK_COLUMN].to_numpy(dtype=np.float64)
    bank_damping = bank_table[list(THESIS_DAMPING_COLUMNS)].to_numpy(dtype=np.float64)
    damping = (bank_damping[:, None, :] + cumulative[None, :, :]) * N_S_PER_M_PER_N_S_PER_MM
    frame = pd.DataFrame(
        [(b, p, *(damping[i, j] / N_S_PER_M_PER_N_S_PER_MM)) for i, b in enumerate(banks)
         for j, p in enumerate(brakes)],
        columns=list(REQUIRED_COLUMNS),
    )
    provenance = {"construction": f"{bank_path.name} + cumulative {change_path.name}"}
    return LookupGrid(bank_path, banks, brakes, damping, frame, provenance)


class _GridController(DampingController):
    """Damping from a :class:`LookupGrid` at the observed |bank angle| and brake pressure."""

    def __init__(self, grid: LookupGrid, damping_range: DampingRange | None = None) -> None:
        super().__init__(damping_range)
        self.grid = grid

    def damping_at(self, bank_angle_deg: float, brake_pressure_bar: float) -> np.ndarray:
        """Damping [N s/m] (4,) at ``|bank_angle_deg|`` [deg] and ``brake_pressure_bar`` [bar],
        bilinear in the grid and clamped at its edges."""
        return self.grid.damping_at(bank_angle_deg, brake_pressure_bar)

    def act(self, observation: np.ndarray) -> np.ndarray:
        obs = np.asarray(observation)
        return self.saturate(self.damping_at(float(obs[OBS_BANK]), float(obs[OBS_BRAKE])))

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """:meth:`act` for (N, n_obs) observations: (N, 4) damping [N s/m]."""
        o = np.asarray(observations, dtype=np.float64)
        g = self.grid
        return self.saturate(bilinear_many(g.bank_angles_deg, g.brake_pressures_bar, g.damping_n_s_per_m,
                                           np.abs(o[:, OBS_BANK]), o[:, OBS_BRAKE]))


class ThesisLookupTable(_GridController):
    """The thesis's lookup table (4.9.1) as a controller.

    :param delay_ms: 0 (Appendix B; Table 4-18 in ``bank_plus_brake``) or 3 (Appendix D;
        Table 4-20). The tables were optimised for these damper delays; run them with the
        matching ``damper_delay_s`` for a like-for-like comparison.
    :param mode: ``"grid"`` (bilinear in the appendix grid) or ``"bank_plus_brake"`` (bank
        optimum + accumulated Table 4-19 change per bar, the thesis's own construction).
    """

    name = "thesis_lookup"

    def __init__(self, delay_ms: int = 0, mode: str = "grid", damping_range: DampingRange | None = None) -> None:
        if delay_ms not in THESIS_GRID_FILES:
            raise ValueError(f"delay_ms must be one of {sorted(THESIS_GRID_FILES)}, got {delay_ms!r}")
        if mode == "grid":
            grid = load_lookup_csv(TABLE_DIR / THESIS_GRID_FILES[delay_ms])
        elif mode == "bank_plus_brake":
            grid = bank_plus_brake_damping(delay_ms)
        else:
            raise ValueError(f"mode must be 'grid' or 'bank_plus_brake', got {mode!r}")
        super().__init__(grid, damping_range)
        self.delay_ms = delay_ms
        self.mode = mode

    def describe(self) -> dict:
        return {"name": self.name, "delay_ms": self.delay_ms, "mode": self.mode}


class RegeneratedLookupTable(_GridController):
    """A lookup table regenerated on ridegym's model (``lookup_tables/ridegym_*.csv``).

    :param source: a path to a table in the Appendix B format, or a delay [ms] (0 or 3) to pick
        ``ridegym_no_delay.csv`` / ``ridegym_delay_3ms.csv`` in ``lookup_tables/``.
    """

    name = "regenerated_lookup"

    def __init__(self, source: str | Path | int = 0, damping_range: DampingRange | None = None) -> None:
        if isinstance(source, (int, np.integer)) and not isinstance(source, bool):
            if int(source) not in REGENERATED_GRID_FILES:
                raise ValueError(f"delay_ms must be one of {sorted(REGENERATED_GRID_FILES)}, got {source!r}")
            path = TABLE_DIR / REGENERATED_GRID_FILES[int(source)]
            if not path.is_file():
                raise ValueError(f"{path} does not exist: run `ridegym lookup --write`")
        elif isinstance(source, (str, os.PathLike)):
            path = Path(source)
        else:
            raise ValueError(f"source must be a table's path or a delay [ms] in {sorted(REGENERATED_GRID_FILES)}, "
                             f"got {source!r}")
        super().__init__(load_lookup_csv(path), damping_range)
        self.source = str(path)

    def describe(self) -> dict:
        return {"name": self.name, "source": Path(self.source).name,
                "damper_delay_ms": self.grid.provenance.get("damper_delay_ms")}
