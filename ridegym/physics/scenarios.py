"""Scenarios: the thesis's studies as named, parameterised input programmes.

A :class:`Scenario` is a frozen description (road, speed, brake-pressure and bank-angle
programmes, duration). :meth:`Scenario.build` turns it into :class:`ScenarioInputs`: a road
profile on the distance grid and the time series the kernel reads (brake [bar], bank [rad],
speed [m/s]) sampled every ``INPUT_DT_S``. Named scenarios (docs/MODEL.md section 9):

============== =================================================================== =========
name           what                                                                 thesis
============== =================================================================== =========
step           0.1 m step on a flat road, rise time 0.2 s (``step_rise_time_s``)   4.6.4, 4.8.1
random_road    ISO 8608 road "road 2" (class B, seed 2)                            4.6.5, 4.8.4
road_step      random road 2 with the step laid over it                            4.8.4-4.8.5
braking        road 2, brake ramp 0.75 s / hold 1.25 s / release 1.5 s, 12 bar     4.8.6-4.8.7
banking        road 2, bank to 50 deg and back, peak at 2.5 s                      4.8.8
trail_braking  braking trailing into the bank (12 bar, 50 deg)                     4.8.9
============== =================================================================== =========

Beyond the thesis's programmes (fields of any scenario, named or not):

=================== ============================================================ ==================
field               what                                                         see
=================== ============================================================ ==================
``brake_points``    piecewise-linear brake pressure ((t_s, bar), ...) replacing  :mod:`.programmes`
                    the trapezoid: pulses, panic stops, several phases
``bank_points``     piecewise-linear bank angle ((t_s, deg), ...)
``speed_points``    piecewise-linear speed ((t_s, m/s), ...), e.g. falling under
                    braking
``inputs_csv``      a data log of time_s, brake_pressure_bar, bank_angle_deg,    :mod:`.inputs_log`
                    speed_mps; lasts the log's span (or a shorter duration_s)
=================== ============================================================ ==================

The road is sampled at the distance actually travelled (:func:`distance_travelled_m`).

:func:`study` gives the thesis's sweeps (step rise times, brake peaks, bank peaks) and
:class:`TrainingSampler` draws seeded random scenarios for training.
"""

from __future__ import annotations

import functools
import math
import threading
from collections import OrderedDict
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ridegym.core.checks import is_integer, is_number, is_real
from ridegym.physics.inputs_log import InputsLog, read_inputs_log
from ridegym.physics.roads import (
    MAX_DURATION_S,
    ROAD_DX_M,
    ROAD_MARGIN_M,
    RoadProfile,
    flat_road,
    iso8608_road,
    road_from_csv,
    step_road,
)

__all__ = [
    "INPUT_DT_S",
    "Scenario",
    "distance_travelled_m",
    "ScenarioInputs",
    "shared_inputs",
    "SHARED_INPUTS_MAX_BYTES",
    "SCENARIO_NAMES",
    "STUDY_NAMES",
    "TrainingSampler",
    "make_scenario",
    "study",
    "resolve_scenario",
]

INPUT_DT_S = 1e-3  # sample interval of the brake / bank / speed series [s]
DEFAULT_DURATION_S = 5.0  # duration of a scenario without a log, unless given [s]
MAX_POINTS = 10_000  # breakpoints of one programme (longer inputs: inputs_csv)
# allowed values of the breakpoint programmes: (low, high, unit), the ranges of the trapezoid fields
POINT_RANGES = {
    "brake_points": (0.0, 20.0, "bar"),
    "bank_points": (-60.0, 60.0, "deg"),
    "speed_points": (1.0, 100.0, "m/s"),
}
# the Scenario fields that take a number (a real number, finite; not a string or a bool)
NUMBER_FIELDS = ("duration_s", "speed_mps", "step_height_m", "step_rise_time_s", "step_time_s", "brake_peak_bar",
                 "brake_start_s", "brake_ramp_s", "brake_hold_s", "brake_release_s", "bank_peak_deg", "bank_start_s",
                 "bank_duration_s")
SERIES_COLUMNS = 5  # brake [bar], bank [rad], speed [m/s], cos(bank), 1 / cos(bank)
THESIS_ROAD_CLASS = "B"  # about 8 mm RMS over 0.011-10 cycle/m: the "about 10 mm" of the 2-DOF study
SHARED_INPUTS_MAX_BYTES = 256 * 2**20  # built inputs :func:`shared_inputs` keeps per process [bytes]


@dataclass(frozen=True)
class ScenarioInputs:
    """What the kernel reads for one episode."""

    road: RoadProfile
    series: np.ndarray  # (K, 3): brake [bar], bank [rad], speed [m/s] every INPUT_DT_S
    duration_s: float
    scenario: Scenario
    #: the checked (K, 5) :meth:`kernel_series` of shared (read-only) inputs, derived once
    #: (:func:`shared_inputs`); None: derived from ``series`` at every call
    derived_series: np.ndarray | None = field(default=None, compare=False, repr=False)

    def kernel_series(self, out: np.ndarray | None = None) -> np.ndarray:
        """(K, 5): the series with cos(bank) and 1/cos(bank) appended, sampled with the bank
        angle so the kernel needs no cos() per substep (derived here, never stored, except
        once for shared inputs); written into ``out`` (a (K, 5) view) when given."""
        if self.derived_series is not None:
            if out is None:
                return self.derived_series.copy()
            out[...] = self.derived_series
            return out
        s = np.asarray(self.series, dtype=np.float64)
        if s.ndim != 2 or s.shape[1] != 3 or s.shape[0] < 2:
            raise ValueError(f"series must have shape (K >= 2, 3), got {s.shape}")
        if not np.all(np.isfinite(s)):
            raise ValueError("series holds non-finite values")
        if out is None:
            out = np.empty((s.shape[0], 5))
        out[:, :3] = s
        if np.any(s[:, 1] != 0.0):
            np.cos(s[:, 1], out=out[:, 3])
            np.divide(1.0, out[:, 3], out=out[:, 4])
        else:
            out[:, 3:] = 1.0
        return out


def distance_travelled_m(speed_mps: np.ndarray, dt_s: float, t_s: float) -> float:
    """Distance [m] covered by ``t_s`` at the speeds ``speed_mps`` sampled every ``dt_s`` from
    t = 0: the trapezoidal integral on that grid (linear speed between samples, the last held
    beyond it), which the kernel's ``x += speed dt`` approximates. A constant speed gives
    ``speed * t_s`` exactly (so constant-speed roads are as before)."""
    v = np.asarray(speed_mps, dtype=np.float64)
    if v[0] == v[-1] and np.all(v == v[0]):
        return float(v[0] * t_s)
    k = min(int(t_s / dt_s), v.size - 1)
    covered = float(np.sum(0.5 * (v[1:k + 1] + v[:k])) * dt_s) if k > 0 else 0.0
    rest_s = t_s - k * dt_s  # into segment k (or beyond the last sample)
    v_k = v[k]
    if k < v.size - 1:
        slope = (v[k + 1] - v_k) / dt_s
        return covered + v_k * rest_s + 0.5 * slope * rest_s * rest_s
    return covered + v_k * rest_s


def _check_points(scenario: str, name: str, points: object, lo: float, hi: float,
                  unit: str) -> tuple[tuple[float, float], ...] | None:
    """``points`` as a tuple of (t_s, value) float pairs; ValueError naming the field otherwise."""
    if points is None:
        return None
    where = f"scenario {scenario!r}: {name}"
    try:
        given = tuple((t, v) for t, v in points)  # type: ignore[attr-defined]  # any object: TypeError caught below
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where} must be a sequence of (t_s, value) pairs, got {points!r}") from exc
    if not given:
        raise ValueError(f"{where} must hold at least one (t_s, value) pair")
    if len(given) > MAX_POINTS:
        raise ValueError(f"{where} holds {len(given)} points, more than {MAX_POINTS} (use inputs_csv)")
    for k, (t, v) in enumerate(given):
        if not (is_real(t) and is_real(v)):  # "2" or True is not a time nor a value
            raise ValueError(f"{where} must be a sequence of (t_s, value) pairs of numbers (not strings or bools), "
                             f"got point {k} {(t, v)!r}")
        if not (is_number(t) and is_number(v)):
            raise ValueError(f"{where} point {k} must be finite, got {(t, v)!r}")
    pairs = tuple((float(t), float(v)) for t, v in given)
    for k, (t, v) in enumerate(pairs):
        if t < 0.0:
            raise ValueError(f"{where} point {k}: time must be >= 0 s, got {t!r}")
        if not lo <= v <= hi:
            raise ValueError(f"{where} point {k}: value must be in [{lo:g}, {hi:g}] {unit}, got {v!r}")
        if k > 0 and t <= pairs[k - 1][0]:
            raise ValueError(f"{where} point {k}: times must strictly increase, got {t!r} after {pairs[k - 1][0]!r}")
    return pairs


def _interp_points(points: tuple[tuple[float, float], ...], t_s: np.ndarray) -> np.ndarray:
    """Piecewise-linear programme through ``points``, held before the first and after the last."""
    p = np.asarray(points, dtype=np.float64)
    return np.interp(np.asarray(t_s, dtype=np.float64), p[:, 0], p[:, 1])


def _log(path: str) -> InputsLog:
    """The log at ``path``, read once per file version (path, size and modification time)."""
    resolved = Path(path).resolve()
    try:
        stat = resolved.stat()
    except OSError:
        return read_inputs_log(path)  # (its error names the missing file)
    return _read_log_cached(str(resolved), stat.st_size, stat.st_mtime_ns, str(path))


@functools.lru_cache(maxsize=4)
def _read_log_cached(resolved: str, size: int, mtime_ns: int, given: str) -> InputsLog:
    return read_inputs_log(given)


@dataclass(frozen=True)
class Scenario:
    """A scripted episode. All times from the episode start [s].

    Road: ``road_class`` (ISO 8608 A-H, or None for a smooth road) with ``road_seed``, plus an
    optional step (``step_height_m`` reached over ``step_rise_time_s`` at ``speed_mps``, the
    front wheel reaching the ramp at ``step_time_s``), or ``road_csv`` (distance_m, height_m).
    Brake: trapezoid to ``brake_peak_bar`` (ramp, hold, release) from ``brake_start_s``, or
    ``brake_points`` ((t_s, bar), ...), a piecewise-linear programme that overrides the trapezoid.
    Bank: raised cosine from ``bank_start_s`` over ``bank_duration_s`` peaking at ``bank_peak_deg``,
    or ``bank_points`` ((t_s, deg), ...). Speed: ``speed_mps``, or ``speed_points`` ((t_s, m/s), ...).
    Breakpoint programmes are linear between points and hold their first and last values; their
    times must be >= 0 and strictly increase, their values obey the trapezoid fields' ranges.
    Or ``inputs_csv``, a data log (:mod:`ridegym.physics.inputs_log`) giving all three; the log is read
    and checked at construction, ``duration_s`` defaults to its span and may only be shorter,
    and no ``*_points`` may be given with it. Without a log ``duration_s`` defaults to 5 s.
    The road always reaches the distance actually travelled (integral of the speed).
    """

    name: str = "custom"
    duration_s: float | None = None  # None: 5 s, or the log's span with inputs_csv
    speed_mps: float = 20.0
    road_class: str | None = None
    road_seed: int = 0
    step_height_m: float = 0.0
    step_rise_time_s: float = 0.2
    step_time_s: float = 0.1
    road_csv: str | None = None
    brake_peak_bar: float = 0.0
    brake_start_s: float = 0.0
    brake_ramp_s: float = 0.75
    brake_hold_s: float = 1.25
    brake_release_s: float = 1.5
    bank_peak_deg: float = 0.0
    bank_start_s: float = 0.0
    bank_duration_s: float = 5.0
    brake_points: tuple[tuple[float, float], ...] | None = None  # ((t_s, bar), ...)
    bank_points: tuple[tuple[float, float], ...] | None = None  # ((t_s, deg), ...)
    speed_points: tuple[tuple[float, float], ...] | None = None  # ((t_s, m/s), ...)
    inputs_csv: str | None = None  # data log: time_s, brake_pressure_bar, bank_angle_deg, speed_mps
    tags: tuple[str, ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        def check(name: str, ok: bool, rule: str) -> None:
            if not ok:
                raise ValueError(f"scenario {self.name!r}: {name} {rule}, got {getattr(self, name)!r}")

        for name, (lo, hi, unit) in POINT_RANGES.items():
            object.__setattr__(self, name, _check_points(self.name, name, getattr(self, name), lo, hi, unit))
        if self.inputs_csv is not None:
            object.__setattr__(self, "inputs_csv", str(self.inputs_csv))  # a Path is kept as its text
            given = [n for n in POINT_RANGES if getattr(self, n) is not None]
            if given:
                raise ValueError(f"scenario {self.name!r}: {given[0]} cannot be combined with inputs_csv "
                                 "(the log gives brake, bank and speed)")
            span_s = _log(self.inputs_csv).duration_s
            if self.duration_s is None:
                object.__setattr__(self, "duration_s", span_s)
            elif is_real(self.duration_s) and self.duration_s > span_s:  # (numpy numbers too; a string: below)
                raise ValueError(f"scenario {self.name!r}: duration_s must not exceed the span of inputs_csv "
                                 f"{self.inputs_csv} ({span_s:g} s), got {self.duration_s!r}")
        elif self.duration_s is None:
            object.__setattr__(self, "duration_s", DEFAULT_DURATION_S)
        for name in NUMBER_FIELDS:
            value = getattr(self, name)
            if not is_real(value):  # "20" or True is not 20 m/s
                raise ValueError(f"scenario {self.name!r}: {name} must be a number (not a string or a bool), "
                                 f"got {value!r}")
            if not is_number(value):
                raise ValueError(f"scenario {self.name!r}: {name} must be finite, got {value!r}")
        assert self.duration_s is not None  # resolved above
        check("duration_s", 0.05 <= self.duration_s <= MAX_DURATION_S, f"must be in [0.05, {MAX_DURATION_S:g}] s")
        check("speed_mps", 1.0 <= self.speed_mps <= 100.0, "must be in [1, 100] m/s")
        if self.road_class is not None:
            check("road_class", isinstance(self.road_class, str) and self.road_class.upper() in "ABCDEFGH"
                  and len(self.road_class) == 1, "must be one of A-H or None")
        check("road_seed", is_integer(self.road_seed) and self.road_seed >= 0,
              "must be a non-negative integer")
        check("step_height_m", abs(self.step_height_m) <= 0.3, "must be within +-0.3 m")
        check("step_rise_time_s", 0.001 <= self.step_rise_time_s <= 5.0, "must be in [0.001, 5] s")
        check("step_time_s", self.step_time_s >= 0.0, "must be >= 0")
        check("brake_peak_bar", 0.0 <= self.brake_peak_bar <= 20.0, "must be in [0, 20] bar")
        for name in ("brake_start_s", "brake_ramp_s", "brake_hold_s", "brake_release_s", "bank_start_s"):
            check(name, getattr(self, name) >= 0.0, "must be >= 0")
        check("bank_peak_deg", abs(self.bank_peak_deg) <= 60.0, "must be within +-60 deg")
        check("bank_duration_s", self.bank_duration_s > 0.0, "must be > 0")

    def replace(self, **changes: Any) -> Scenario:
        """A copy with ``changes`` (validated)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)

    # ------------------------------------------------------------------ programmes
    def brake_pressure_bar(self, t_s: np.ndarray) -> np.ndarray:
        """Brake programme [bar]: ``brake_points`` (linear between them, ends held) when given,
        else the trapezoid (thesis 4.8.6: ramp 0.75 s, hold 1.25 s, release 1.5 s)."""
        if self.brake_points is not None:
            return _interp_points(self.brake_points, t_s)
        t = np.asarray(t_s, dtype=np.float64) - self.brake_start_s
        r, hold, rel = self.brake_ramp_s, self.brake_hold_s, self.brake_release_s
        up = np.clip(t / r, 0.0, 1.0) if r > 0 else (t >= 0).astype(np.float64)
        down = np.clip((t - r - hold) / rel, 0.0, 1.0) if rel > 0 else (t >= r + hold).astype(np.float64)
        return self.brake_peak_bar * np.where(t < 0, 0.0, up * (1.0 - down))

    def bank_angle_rad(self, t_s: np.ndarray) -> np.ndarray:
        """Bank programme [rad]: ``bank_points`` (given in deg; linear between them, ends held)
        when given, else a raised cosine peaking mid-way (thesis Figure 4-69: peak at 2.5 s of 5 s)."""
        if self.bank_points is not None:
            return np.radians(_interp_points(self.bank_points, t_s))
        u = (np.asarray(t_s, dtype=np.float64) - self.bank_start_s) / self.bank_duration_s
        shape = np.where((u > 0) & (u < 1), 0.5 - 0.5 * np.cos(2.0 * np.pi * u), 0.0)
        return np.radians(self.bank_peak_deg) * shape

    def speed_at_mps(self, t_s: np.ndarray) -> np.ndarray:
        """Speed programme [m/s]: ``speed_points`` (linear between them, ends held) when given,
        else the constant ``speed_mps``."""
        if self.speed_points is not None:
            return _interp_points(self.speed_points, t_s)
        return np.full(np.shape(t_s), float(self.speed_mps))

    def input_series(self) -> np.ndarray:
        """(K, 3) brake [bar], bank [rad], speed [m/s] every ``INPUT_DT_S`` from t = 0, covering
        ``duration_s`` (the log resampled linearly with ``inputs_csv``, else the programmes)."""
        assert self.duration_s is not None  # resolved by __post_init__
        n = int(math.ceil(self.duration_s / INPUT_DT_S)) + 2
        if self.inputs_csv is not None:
            return _log(self.inputs_csv).resample(INPUT_DT_S, n)
        t = np.arange(n) * INPUT_DT_S
        series = np.zeros((n, 3))
        if self.brake_peak_bar != 0.0 or self.brake_points is not None:  # (a zero programme is zero)
            series[:, 0] = self.brake_pressure_bar(t)
        if self.bank_peak_deg != 0.0 or self.bank_points is not None:
            series[:, 1] = self.bank_angle_rad(t)
        if self.speed_points is not None:
            series[:, 2] = self.speed_at_mps(t)
        else:
            series[:, 2] = self.speed_mps
        return series

    def build(self, wheelbase_m: float) -> ScenarioInputs:
        """Road profile and input series for a bike of wheelbase ``wheelbase_m``.

        The road reaches the distance travelled (:func:`distance_travelled_m` of the speed
        series) plus ``ROAD_MARGIN_M``; the step lies where the front wheel is at
        ``step_time_s`` and spans the distance covered in ``step_rise_time_s``.
        """
        assert self.duration_s is not None  # resolved by __post_init__
        series = self.input_series()
        distance = functools.partial(distance_travelled_m, series[:, 2], INPUT_DT_S)
        start = -wheelbase_m - ROAD_MARGIN_M
        end = distance(self.duration_s) + ROAD_MARGIN_M
        if self.road_csv is not None:
            road = road_from_csv(self.road_csv, ROAD_DX_M, (-wheelbase_m, distance(self.duration_s)))
        elif self.road_class is not None:
            road = iso8608_road(self.road_class, int(self.road_seed), start, end, ROAD_DX_M)
        else:
            road = flat_road(start, end, ROAD_DX_M)
        if self.step_height_m != 0.0:
            ramp_start_m = distance(self.step_time_s)
            ramp_length_m = distance(self.step_time_s + self.step_rise_time_s) - ramp_start_m
            if np.all(series[:, 2] == series[0, 2]):
                ramp_length_m = series[0, 2] * self.step_rise_time_s  # constant speed: speed x rise time
            step = step_road(self.step_height_m, ramp_start_m, ramp_length_m, road.start_m, road.end_m, ROAD_DX_M)
            road = RoadProfile(road.start_m, ROAD_DX_M, road.heights_m + step.heights_m[: road.heights_m.size],
                               f"{road.description} + {step.description}")
        return ScenarioInputs(road=road, series=series, duration_s=self.duration_s, scenario=self)


class _SharedInputs:
    """The per-process store behind :func:`shared_inputs`: least recently used first, bounded by
    the bytes of the arrays it holds."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self.bytes = 0
        self._items: OrderedDict[tuple[Scenario, float], tuple[ScenarioInputs, int]] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, scenario: Scenario, wheelbase_m: float) -> ScenarioInputs:
        key = (scenario, float(wheelbase_m))
        with self._lock:
            hit = self._items.get(key)
            if hit is not None:
                self._items.move_to_end(key)
        if hit is None:
            hit = self._build(scenario, float(wheelbase_m))
            with self._lock:
                if key not in self._items:
                    self._items[key] = hit
                    self.bytes += hit[1]
                while self.bytes > self.max_bytes and len(self._items) > 1:
                    self.bytes -= self._items.popitem(last=False)[1][1]
        inputs = hit[0]
        # the caller's own scenario object (an equal one may carry other tags)
        return inputs if inputs.scenario is scenario else replace(inputs, scenario=scenario)

    @staticmethod
    def _build(scenario: Scenario, wheelbase_m: float) -> tuple[ScenarioInputs, int]:
        built = scenario.build(wheelbase_m)
        derived = built.kernel_series()
        road = built.road
        arrays = (road.heights_m, built.series, derived)
        for a in arrays:
            a.flags.writeable = False  # shared by every batch of the process: by value only
        inputs = ScenarioInputs(road=road, series=built.series, duration_s=built.duration_s, scenario=scenario,
                                derived_series=derived)
        return inputs, sum(a.nbytes for a in arrays)

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
            self.bytes = 0

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key: object) -> bool:
        return key in self._items


_SHARED = _SharedInputs(SHARED_INPUTS_MAX_BYTES)


def shared_inputs(scenario: Scenario, wheelbase_m: float) -> ScenarioInputs:
    """``scenario.build(wheelbase_m)``, built once per process and shared by every caller (the
    env's and the vector env's resets, every batch and job of the benchmark): its arrays are
    read-only (``flags.writeable`` False; an engine copies them into its own rows). Keyed on the
    whole frozen scenario and the wheelbase; the least recently used are dropped beyond
    ``SHARED_INPUTS_MAX_BYTES``. A scenario that reads files (``road_csv``, ``inputs_csv``) is
    built anew at every call, as the files may change."""
    if scenario.road_csv is not None or scenario.inputs_csv is not None:
        return scenario.build(wheelbase_m)
    return _SHARED.get(scenario, wheelbase_m)


def _thesis_road(**overrides: Any) -> dict[str, Any]:
    return dict(road_class=THESIS_ROAD_CLASS, road_seed=2) | overrides


_NAMED: dict[str, dict[str, Any]] = {
    "step": dict(step_height_m=0.1, step_rise_time_s=0.2),
    "random_road": _thesis_road(),
    "road_step": _thesis_road(step_height_m=0.1, step_rise_time_s=0.2),
    "braking": _thesis_road(duration_s=3.5, brake_peak_bar=12.0),
    "banking": _thesis_road(bank_peak_deg=50.0),
    "trail_braking": _thesis_road(brake_peak_bar=12.0, bank_peak_deg=50.0),
}
SCENARIO_NAMES = tuple(_NAMED)


def make_scenario(scenario_name: str, /, **overrides: Any) -> Scenario:
    """A named scenario (see the module table), with field overrides (``name=`` relabels it)."""
    if scenario_name not in _NAMED:
        raise ValueError(f"unknown scenario {scenario_name!r}; known: {', '.join(SCENARIO_NAMES)}")
    name: dict[str, Any] = {"name": scenario_name}
    return Scenario(**(name | _NAMED[scenario_name] | overrides))


# thesis sweeps: step rise 0.2 s to 0.04 s by 0.01 s (labelled 0-100 % "speed increase"), brake
# peaks 0-14 bar, bank peaks 0-50 deg, thesis random roads 1-6
STEP_RISE_TIMES_S = tuple(round(0.2 - 0.01 * i, 2) for i in range(17))
BRAKE_PEAKS_BAR = tuple(float(p) for p in range(15))
BANK_PEAKS_DEG = tuple(float(b) for b in range(0, 51, 10))

_STUDIES = {
    "step_sweep": lambda: [make_scenario("step", step_rise_time_s=r, name=f"step_{r:.2f}s") for r in STEP_RISE_TIMES_S],
    "road_step_sweep": lambda: [
        make_scenario("road_step", step_rise_time_s=r, name=f"road_step_{r:.2f}s") for r in STEP_RISE_TIMES_S
    ],
    "random_roads": lambda: [make_scenario("random_road", road_seed=s, name=f"road_{s}") for s in range(1, 7)],
    "braking_sweep": lambda: [make_scenario("braking", brake_peak_bar=p, name=f"brake_{p:g}bar") for p in BRAKE_PEAKS_BAR],
    "banking_sweep": lambda: [make_scenario("banking", bank_peak_deg=b, name=f"bank_{b:g}deg") for b in BANK_PEAKS_DEG],
    "bank_brake_grid": lambda: [
        make_scenario("trail_braking", bank_peak_deg=b, brake_peak_bar=p, name=f"bank_{b:g}deg_brake_{p:g}bar")
        for b in BANK_PEAKS_DEG for p in BRAKE_PEAKS_BAR
    ],
}
STUDY_NAMES = tuple(_STUDIES)


def study(name: str) -> list[Scenario]:
    """The scenarios of one thesis study (``STUDY_NAMES``)."""
    if name not in _STUDIES:
        raise ValueError(f"unknown study {name!r}; known: {', '.join(STUDY_NAMES)}")
    return _STUDIES[name]()


@dataclass(frozen=True)
class TrainingSampler:
    """Seeded random scenarios for training (ranges inclusive; documented in docs/MODEL.md).

    Each episode draws: speed, ISO 8608 class and road seed; with ``p_brake`` a brake
    trapezoid (peak, start, ramp/hold/release scaled around the thesis's 0.75/1.25/1.5 s);
    with ``p_bank`` a bank manoeuvre (peak, start, duration); with ``p_step`` a step. Road seeds
    are drawn below ``HELD_OUT_SEED_BASE``; :meth:`held_out` draws above it, so evaluation roads
    are never trained on.
    """

    duration_s: float = 5.0
    speed_range_mps: tuple[float, float] = (10.0, 40.0)
    road_classes: tuple[str, ...] = ("A", "B", "C")
    p_brake: float = 0.5
    brake_peak_range_bar: tuple[float, float] = (2.0, 14.0)
    p_bank: float = 0.5
    bank_peak_range_deg: tuple[float, float] = (10.0, 50.0)
    p_step: float = 0.25
    step_height_range_m: tuple[float, float] = (0.02, 0.1)
    step_rise_range_s: tuple[float, float] = (0.04, 0.2)
    brake_time_scale_range: tuple[float, float] = (0.6, 1.4)  # ramp/hold/release scale: panic to slow onsets
    split: str = "train"  # "train" draws road seeds below HELD_OUT_SEED_BASE, "held_out" above

    HELD_OUT_SEED_BASE = 1_000_000

    def __post_init__(self) -> None:
        for name in ("p_brake", "p_bank", "p_step"):
            if not (is_number(getattr(self, name)) and 0.0 <= getattr(self, name) <= 1.0):
                raise ValueError(f"TrainingSampler.{name} must be in [0, 1] (a number), got {getattr(self, name)!r}")
        for name in ("speed_range_mps", "brake_peak_range_bar", "bank_peak_range_deg",
                     "step_height_range_m", "step_rise_range_s", "brake_time_scale_range"):
            pair = getattr(self, name)
            if not (isinstance(pair, (tuple, list)) and len(pair) == 2 and all(is_number(x) for x in pair)
                    and pair[0] <= pair[1]):
                raise ValueError(f"TrainingSampler.{name} must be (low, high), finite numbers with low <= high, "
                                 f"got {pair!r}")
        if self.split not in ("train", "held_out"):
            raise ValueError(f"TrainingSampler.split must be 'train' or 'held_out', got {self.split!r}")
        if not self.road_classes:
            raise ValueError("TrainingSampler.road_classes must not be empty")
        # both ends of every range must make a valid Scenario (its own rules name the field)
        for end in (0, 1):
            Scenario(
                name="TrainingSampler range check", duration_s=self.duration_s,
                speed_mps=self.speed_range_mps[end], road_class=self.road_classes[0],
                brake_peak_bar=self.brake_peak_range_bar[end], bank_peak_deg=self.bank_peak_range_deg[end],
                step_height_m=self.step_height_range_m[end], step_rise_time_s=self.step_rise_range_s[end],
            )
        for road_class in self.road_classes:
            Scenario(name="TrainingSampler range check", road_class=road_class)

    def sample(self, rng: np.random.Generator) -> Scenario:
        """A scenario of this sampler's ``split``."""
        return self._draw(rng, 0 if self.split == "train" else self.HELD_OUT_SEED_BASE)

    def held_out(self, rng: np.random.Generator) -> Scenario:
        """An evaluation scenario on a road seed never used for training."""
        return self._draw(rng, self.HELD_OUT_SEED_BASE)

    def _draw(self, rng: np.random.Generator, seed_base: int) -> Scenario:
        d = self.duration_s
        kw: dict = dict(
            name="sampled" if seed_base == 0 else "held_out",
            duration_s=d,
            speed_mps=float(rng.uniform(*self.speed_range_mps)),
            road_class=str(rng.choice(self.road_classes)),
            road_seed=seed_base + int(rng.integers(0, self.HELD_OUT_SEED_BASE)),
        )
        if rng.random() < self.p_brake:
            scale = float(rng.uniform(*self.brake_time_scale_range))
            kw |= dict(
                brake_peak_bar=float(rng.uniform(*self.brake_peak_range_bar)),
                brake_start_s=float(rng.uniform(0.0, 0.3 * d)),
                brake_ramp_s=0.75 * scale,
                brake_hold_s=1.25 * scale,
                brake_release_s=1.5 * scale,
            )
        if rng.random() < self.p_bank:
            start = float(rng.uniform(0.0, 0.3 * d))
            kw |= dict(
                bank_peak_deg=float(rng.uniform(*self.bank_peak_range_deg)) * float(rng.choice([-1.0, 1.0])),
                bank_start_s=start,
                bank_duration_s=float(rng.uniform(0.5, 1.0)) * (d - start) + 1e-3,
            )
        if rng.random() < self.p_step:
            kw |= dict(
                step_height_m=float(rng.uniform(*self.step_height_range_m)) * float(rng.choice([-1.0, 1.0])),
                step_rise_time_s=float(rng.uniform(*self.step_rise_range_s)),
                step_time_s=float(rng.uniform(0.1, 0.8 * d)),
            )
        return Scenario(**kw)


#: ``"training_wide"``: wider domain randomisation than ``"training"`` (speeds 5-55 m/s, road
#: classes A-D, brakes 1-18 bar from panic-fast to slow onsets, banks to 55 deg, more steps)
WIDE_TRAINING_SAMPLER = TrainingSampler(
    speed_range_mps=(5.0, 55.0), road_classes=("A", "B", "C", "D"), brake_peak_range_bar=(1.0, 18.0),
    bank_peak_range_deg=(5.0, 55.0), p_step=0.35, brake_time_scale_range=(0.2, 2.5))


def resolve_scenario(spec: object) -> Scenario | TrainingSampler:
    """Accept a scenario name, a :class:`Scenario`, ``"training"``, ``"training_wide"``, ``"held_out"``
    or a :class:`TrainingSampler`."""
    if isinstance(spec, (Scenario, TrainingSampler)):
        return spec
    if spec == "training":
        return TrainingSampler()
    if spec == "training_wide":
        return WIDE_TRAINING_SAMPLER
    if spec == "held_out":
        return TrainingSampler(split="held_out")
    if isinstance(spec, str):
        return make_scenario(spec)
    raise ValueError(f"scenario must be a name, a Scenario or a TrainingSampler, got {spec!r}")
