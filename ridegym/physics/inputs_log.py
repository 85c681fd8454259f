"""Inputs from a data log: brake pressure, bank angle and speed against time, read from a CSV.

A data logger's export with a header line and the columns

============================ ====================================== =============
column                       meaning                                 allowed
============================ ====================================== =============
``time_s``                   time of the sample [s]                  finite, strictly increasing
``brake_pressure_bar``       front brake line pressure [bar]         0 to 20
``bank_angle_deg``           bank (lean) angle [deg]                 -60 to 60
``speed_mps``                road speed [m/s]                        1 to 100
============================ ====================================== =============

Other columns (a logger's further channels) are ignored; the order of the columns is free.
Times are shifted so the first sample is t = 0 (a logger's clock rarely starts at zero); the log
must span 0.05 s to ``MAX_LOG_DURATION_S`` and hold at most ``MAX_LOG_ROWS`` rows. Every fault
raises :class:`ValueError` naming the file, the data row, the file line and the column (the
reader is :func:`ridegym.physics.roads.read_csv_columns`, the one behind road CSVs).

:func:`read_inputs_log` returns the log as read; :meth:`InputsLog.resample` puts it on the
kernel's input grid (linear interpolation, ends held).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ridegym.physics.roads import MAX_DURATION_S, read_csv_columns

__all__ = ["LOG_COLUMNS", "MAX_LOG_ROWS", "MAX_LOG_DURATION_S", "InputsLog", "read_inputs_log"]

LOG_COLUMNS = ("time_s", "brake_pressure_bar", "bank_angle_deg", "speed_mps")
MAX_LOG_ROWS = 2_000_000  # rows of a log (600 s at 1 kHz is 600,000)
MAX_LOG_BYTES = 256 * 1024 * 1024  # size of a log file [bytes]
MAX_LOG_DURATION_S = MAX_DURATION_S  # the longest scenario [s]
MIN_LOG_DURATION_S = 0.05  # the shortest scenario [s]
# allowed ranges of the channels (the Scenario field rules)
LOG_RANGES = {
    "brake_pressure_bar": (0.0, 20.0),
    "bank_angle_deg": (-60.0, 60.0),
    "speed_mps": (1.0, 100.0),
}


@dataclass(frozen=True, eq=False)
class InputsLog:
    """A validated log: times from 0 [s] and the three channels, all read-only float64 arrays."""

    path: Path
    time_s: np.ndarray
    brake_pressure_bar: np.ndarray
    bank_angle_deg: np.ndarray
    speed_mps: np.ndarray

    @property
    def duration_s(self) -> float:
        """Time of the last sample [s]."""
        return float(self.time_s[-1])

    def resample(self, dt_s: float, n: int) -> np.ndarray:
        """(n, 3) brake [bar], bank [rad], speed [m/s] at ``k * dt_s``, linear between the logged
        samples and held beyond the last."""
        t = np.arange(n) * dt_s
        out = np.empty((n, 3))
        out[:, 0] = np.interp(t, self.time_s, self.brake_pressure_bar)
        out[:, 1] = np.radians(np.interp(t, self.time_s, self.bank_angle_deg))
        out[:, 2] = np.interp(t, self.time_s, self.speed_mps)
        return out


def read_inputs_log(path: str | Path) -> InputsLog:
    """Read and validate a data-log CSV (see the module table); :class:`ValueError` names the
    file, data row, line and column of the first fault."""
    what = "inputs CSV"
    table = read_csv_columns(path, LOG_COLUMNS, what, min_rows=2, max_bytes=MAX_LOG_BYTES)
    path = table.path
    time = table.values["time_s"]
    if time.size > MAX_LOG_ROWS:
        raise ValueError(f"{what} {path} has {time.size} rows, more than {MAX_LOG_ROWS}")
    steps = np.diff(time)
    if np.any(steps <= 0):
        raise table.error(int(np.flatnonzero(steps <= 0)[0]) + 1, "time_s", "must strictly increase")
    for column, (lo, hi) in LOG_RANGES.items():
        v = table.values[column]
        outside = (v < lo) | (v > hi)
        if outside.any():
            row = int(np.flatnonzero(outside)[0])
            raise table.error(row, column, f"must be in [{lo:g}, {hi:g}] (got {float(v[row])!r})")
    time = time - time[0]
    if not MIN_LOG_DURATION_S <= time[-1] <= MAX_LOG_DURATION_S:
        raise ValueError(f"{what} {path}: the log spans {time[-1]:g} s; it must span "
                         f"{MIN_LOG_DURATION_S:g} to {MAX_LOG_DURATION_S:g} s")
    arrays = [time] + [table.values[c] for c in LOG_COLUMNS[1:]]
    for a in arrays:
        a.setflags(write=False)
    return InputsLog(path, *arrays)
