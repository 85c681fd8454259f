"""Road profiles: height against distance along the track.

Every road is a :class:`RoadProfile`, a height sampled on a uniform distance grid; the kernel
interpolates it linearly at the front contact point (distance ``x``) and at the rear one
(``x - wheelbase``), so the rear wheel runs over the same track ``L / v`` later (docs/MODEL.md section 9).

Generators: ISO 8608 random roads (classes A-H), the thesis's step (height, rise over a ramp),
their sum, and profiles read from a CSV file of distance against height.
"""

from __future__ import annotations

import functools
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ridegym.core.files import read_capped

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "envelope_road",
    "MAX_CONTACT_LENGTH_M",
    "ROAD_DX_M",
    "MAX_ROAD_HEIGHT_M",
    "ISO8608_CLASSES",
    "RoadProfile",
    "flat_road",
    "step_road",
    "iso8608_road",
    "iso8608_psd",
    "road_from_csv",
    "read_csv_columns",
    "CsvColumns",
    "csv_numbers",
    "repeated_header_names",
]

ROAD_DX_M = 0.01  # grid spacing of every profile [m]
MAX_ROAD_HEIGHT_M = 50.0  # |road height| relative to the start [m]

# ISO 8608 geometric-mean displacement PSD at n0 = 0.1 cycle/m [m^3], classes A..H
ISO8608_CLASSES: dict[str, float] = {
    c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")
}
ISO8608_N0_CYCLES_PER_M = 0.1
ISO8608_N_MIN_CYCLES_PER_M = 0.011  # lower edge of the standard's band [cycle/m]
ISO8608_N_MAX_CYCLES_PER_M = 10.0  # upper edge used here (contact-patch filtering above) [cycle/m]


@dataclass(frozen=True, eq=False)
class RoadProfile:
    """Road height ``heights_m[i]`` at distance ``start_m + i * dx_m``.

    Outside the grid the end heights are held. ``description`` says how it was made.
    """

    start_m: float
    dx_m: float
    heights_m: np.ndarray
    description: str = ""

    def __post_init__(self) -> None:
        h = np.ascontiguousarray(self.heights_m, dtype=np.float64)
        if h.ndim != 1 or h.size < 2:
            raise ValueError("heights_m must be a 1-D array of at least 2 samples")
        if not np.all(np.isfinite(h)):
            raise ValueError("heights_m holds non-finite values")
        if np.max(np.abs(h)) > MAX_ROAD_HEIGHT_M:
            raise ValueError(f"heights_m must stay within +-{MAX_ROAD_HEIGHT_M} m of the start, "
                             f"got {np.max(np.abs(h)):.3g} m")
        if not (math.isfinite(self.dx_m) and self.dx_m > 0):
            raise ValueError(f"dx_m must be > 0, got {self.dx_m!r}")
        if not math.isfinite(self.start_m):
            raise ValueError(f"start_m must be finite, got {self.start_m!r}")
        object.__setattr__(self, "heights_m", h)

    @property
    def end_m(self) -> float:
        return self.start_m + (self.heights_m.size - 1) * self.dx_m

    def height_at(self, distance_m: np.ndarray | float) -> np.ndarray:
        """Linearly interpolated height [m] at ``distance_m`` (end heights held outside)."""
        return _interp_uniform(self.heights_m, self.start_m, self.dx_m, distance_m)

    def __add__(self, other: RoadProfile) -> RoadProfile:
        """Pointwise sum over the union of both grids (both on the same spacing)."""
        if not math.isclose(self.dx_m, other.dx_m):
            raise ValueError("cannot add road profiles with different dx_m")
        start = min(self.start_m, other.start_m)
        end = max(self.end_m, other.end_m)
        n = int(round((end - start) / self.dx_m)) + 1
        x = start + self.dx_m * np.arange(n)
        return RoadProfile(
            start, self.dx_m, self.height_at(x) + other.height_at(x),
            f"{self.description} + {other.description}",
        )


def _interp_uniform(h: np.ndarray, start_m: float, dx_m: float, distance_m: np.ndarray | float) -> np.ndarray:
    """Linear interpolation of samples ``h`` taken every ``dx_m`` from ``start_m``; ends held."""
    u = np.clip((np.asarray(distance_m, dtype=np.float64) - start_m) / dx_m, 0.0, h.size - 1.0)
    j = np.minimum(u.astype(np.int64), h.size - 2)
    return h[j] + (u - j) * (h[j + 1] - h[j])


def _grid(start_m: float, end_m: float, dx_m: float) -> np.ndarray:
    return start_m + dx_m * np.arange(int(math.ceil((end_m - start_m) / dx_m)) + 1)


def flat_road(start_m: float, end_m: float, dx_m: float = ROAD_DX_M) -> RoadProfile:
    """A level road between ``start_m`` and ``end_m``."""
    x = _grid(start_m, end_m, dx_m)
    return RoadProfile(start_m, dx_m, np.zeros_like(x), "flat")


def step_road(
    height_m: float,
    ramp_start_m: float,
    ramp_length_m: float,
    start_m: float,
    end_m: float,
    dx_m: float = ROAD_DX_M,
) -> RoadProfile:
    """The thesis's step (section 4.6.4): a linear ramp of ``height_m`` over ``ramp_length_m``.

    At speed ``v`` the ramp is climbed in ``ramp_length_m / v`` seconds: the thesis's rise time.
    """
    if not (math.isfinite(height_m) and abs(height_m) <= 0.5):
        raise ValueError(f"step height_m must be within +-0.5 m, got {height_m!r}")
    if not (math.isfinite(ramp_length_m) and ramp_length_m > 0):
        raise ValueError(f"step ramp_length_m must be > 0, got {ramp_length_m!r}")
    x = _grid(start_m, end_m, dx_m)
    h = height_m * np.clip((x - ramp_start_m) / ramp_length_m, 0.0, 1.0)
    return RoadProfile(start_m, dx_m, h, f"step {height_m} m over {ramp_length_m:.3g} m")


def iso8608_psd(road_class: str, n_cycles_per_m: np.ndarray) -> np.ndarray:
    """ISO 8608 one-sided displacement PSD G(n) = G(n0) (n / n0)^-2 [m^3]."""
    g0 = ISO8608_CLASSES[_check_class(road_class)]
    n = np.asarray(n_cycles_per_m, dtype=np.float64)
    return g0 * (n / ISO8608_N0_CYCLES_PER_M) ** -2.0


def _check_class(road_class: str) -> str:
    if not isinstance(road_class, str) or road_class.upper() not in ISO8608_CLASSES:
        raise ValueError(f"road_class must be one of {''.join(ISO8608_CLASSES)}, got {road_class!r}")
    return road_class.upper()


def iso8608_road(
    road_class: str,
    seed: int,
    start_m: float,
    end_m: float,
    dx_m: float = ROAD_DX_M,
    n_min_cycles_per_m: float = ISO8608_N_MIN_CYCLES_PER_M,
    n_max_cycles_per_m: float = ISO8608_N_MAX_CYCLES_PER_M,
) -> RoadProfile:
    """A seeded ISO 8608 random road of class ``road_class`` (A-H).

    Random-phase harmonics on the FFT grid of the profile length, each with the amplitude
    ``sqrt(2 G(n) dn)`` of the class's PSD, band-limited to ``[n_min, n_max]`` cycle/m.
    The road is level up to distance 0 and fades in over the next metre, so the bike starts
    on level ground at static equilibrium.
    """
    road_class = _check_class(road_class)
    if not (0 < n_min_cycles_per_m < n_max_cycles_per_m <= 0.5 / dx_m):
        raise ValueError("need 0 < n_min_cycles_per_m < n_max_cycles_per_m <= 1 / (2 dx_m)")
    # at least one period of the lowest frequency, so the band is represented
    length = max(end_m - start_m, 1.0 / n_min_cycles_per_m)
    n_samples = int(math.ceil(length / dx_m)) + 1
    n_fft = next_fast_real_len(n_samples)
    n_fft += n_fft % 2  # even, so the Nyquist bin is its own
    dn = 1.0 / (n_fft * dx_m)
    # only the harmonics inside the band carry amplitude: draw phases for those alone
    k0 = int(math.ceil(n_min_cycles_per_m / dn - 1e-9))
    k1 = min(int(math.floor(n_max_cycles_per_m / dn + 1e-9)), n_fft // 2 - 1)
    phase = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, k1 + 1 - k0)
    spectrum = np.zeros(n_fft // 2 + 1, dtype=np.complex128)
    spectrum[k0:k1 + 1] = _band_amplitude(road_class, n_fft, dx_m, k0, k1) * np.exp(1j * phase)
    heights = _irfft()(spectrum, n_fft)[:n_samples]
    # level and flat up to distance 0 (both wheels at rest at t = 0), faded in over 1 m after it
    heights -= _interp_uniform(heights, start_m, dx_m, 0.0)
    k = min(n_samples, int(math.ceil((1.0 - start_m) / dx_m)) + 1)  # samples up to 1 m
    heights[:k] *= np.clip((start_m + dx_m * np.arange(k)) / 1.0, 0.0, 1.0)
    return RoadProfile(start_m, dx_m, heights, f"ISO 8608 class {road_class}, seed {seed}")


@functools.lru_cache(maxsize=1024)
def next_fast_real_len(n: int) -> int:
    """The smallest ``2^a 3^b 5^c >= n``: the lengths pocketfft transforms real data fastest at
    (``scipy.fft.next_fast_len(n, real=True)``, tested equal), without importing scipy."""
    best = 1
    while best < n:
        best *= 2
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            m = p35
            while m < n:
                m *= 2
            best = min(best, m)
            p35 *= 3
        p5 *= 5
    return best


@functools.cache
def _irfft():
    """The inverse real FFT the roads are made with: numpy's from numpy 2 on, the pocketfft of
    scipy.fft, bit for bit (tested), which saves importing scipy; before it, scipy.fft's."""
    if int(np.__version__.split(".")[0]) >= 2:
        return np.fft.irfft
    from scipy import fft

    return fft.irfft


@functools.lru_cache(maxsize=256)
def _band_amplitude(road_class: str, n_fft: int, dx_m: float, k0: int, k1: int) -> np.ndarray:
    """Harmonic amplitudes ``sqrt(2 G(n) dn)`` of bins ``k0..k1`` of an ``n_fft``-point inverse
    FFT, scaled by ``n_fft / 2`` for it (read-only; cached, as the sampler's lengths recur)."""
    dn = 1.0 / (n_fft * dx_m)
    n_band = np.arange(k0, k1 + 1) * dn
    amplitude = np.sqrt(2.0 * iso8608_psd(road_class, n_band) * dn) * (n_fft / 2.0)
    amplitude.setflags(write=False)
    return amplitude


@dataclass(frozen=True, eq=False)
class CsvColumns:
    """Numeric columns read by :func:`read_csv_columns`, with what is needed to point at a cell.

    ``values[name]`` is the column as float64; :meth:`error` builds a :class:`ValueError` naming
    the file, the data row, the file's line and the column of a faulty cell.
    """

    path: Path
    what: str
    values: dict[str, np.ndarray]
    column_numbers: dict[str, int]  # 1-based position of each column in the header

    def locate(self, row: int, column: str) -> str:
        """``"data row R (line L, column C)"`` for data row ``row`` (0-based) of ``column``."""
        return f"data row {row} (line {_file_line(self.path, row)}, column {self.column_numbers[column]})"

    def error(self, row: int, column: str, message: str) -> ValueError:
        """``"<what> <path>: <column> <message> at data row R (line L, column C)"``."""
        return ValueError(f"{self.what} {self.path}: {column} {message} at {self.locate(row, column)}")


def _file_line(path: Path, row: int) -> int:
    """The 1-based file line of data row ``row``: the header is the first non-blank line and,
    like pandas, blank or white-space lines are skipped (only read when an error is reported)."""
    nonblank = [k + 1 for k, line in enumerate(path.read_bytes().splitlines()) if line.strip()]
    return nonblank[row + 1] if row + 1 < len(nonblank) else row + 2


def repeated_header_names(source: object, names: tuple[str, ...] | None = None) -> list[str]:
    """The names of ``names`` (default: all) that the CSV header of ``source`` (a path or a text
    buffer) holds more than once; pandas would silently rename the second ``x`` to ``x.1`` and
    read the first, so which column is meant is ambiguous."""
    import pandas as pd

    header = pd.read_csv(source, header=None, nrows=1, dtype=str, keep_default_na=False).iloc[0].tolist()
    return [n for n in dict.fromkeys(header) if header.count(n) > 1 and (names is None or n in names)]


def _cell_float(cell: object) -> float:
    """One cell as a float: an integer beyond the float range as +-inf, anything else unreadable as NaN."""
    try:
        return float(cell)  # type: ignore[arg-type]  # any cell: TypeError / ValueError caught below
    except OverflowError:
        return math.inf if cell > 0 else -math.inf  # type: ignore[operator]  # an int (only ints overflow)
    except (TypeError, ValueError):
        return math.nan


def csv_numbers(cells: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    """The float64 values of a CSV column (a pandas Series as read) and the mask of its cells that
    are not numbers: text and booleans (``True`` is not 1); a blank cell is NaN, unflagged; an
    integer beyond the float range (pandas keeps it as a Python int) is +-inf."""
    import pandas as pd

    n = len(cells)
    booleans = np.zeros(n, dtype=bool)
    if pd.api.types.is_bool_dtype(cells) or pd.api.types.is_object_dtype(cells):
        booleans = np.fromiter((isinstance(x, (bool, np.bool_)) for x in cells), dtype=bool, count=n)
    try:
        numeric = pd.to_numeric(cells, errors="coerce")
    except OverflowError:
        numeric = pd.Series([_cell_float(x) for x in cells], dtype=np.float64)
    values = numeric.to_numpy(dtype=np.float64)
    if booleans.any():
        values = np.where(booleans, np.nan, values)
    bad = (numeric.isna().to_numpy() & pd.notna(cells).to_numpy()) | booleans
    return values, bad


def read_csv_columns(
    path: str | Path,
    columns: tuple[str, ...],
    what: str = "CSV",
    min_rows: int = 2,
    max_bytes: int | None = None,
) -> CsvColumns:
    """Read the numeric ``columns`` of a CSV file with a header line (other columns are ignored).

    The one CSV reader behind road profiles and logged inputs. Raises :class:`ValueError`
    starting ``"<what> <path>"`` for a missing, oversized, empty or unreadable file, a missing
    column or one named twice in the header, fewer than ``min_rows`` data rows, and a non-numeric
    (text or boolean), NaN or infinite cell (naming the data row, the file line and the column).
    """
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} {path} " + ("is a folder, not a file" if path.is_dir() else "does not exist"))
    source: Path | io.BytesIO = path
    if max_bytes is not None:  # read once, within the cap, and parsed from those bytes
        try:
            source = io.BytesIO(read_capped(path, max_bytes))
        except ValueError as exc:
            raise ValueError(f"{what} {exc}") from None
    try:
        frame = pd.read_csv(source)
    except pd.errors.EmptyDataError as exc:
        raise ValueError(f"{what} {path} is empty") from exc
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ValueError(f"{what} {path} is not a readable CSV: {exc}") from exc
    for column in columns:
        if column not in frame.columns:
            raise ValueError(f"{what} {path} has no column {column!r} (columns: {list(frame.columns)})")
    repeated = repeated_header_names(path, columns)
    if repeated:
        raise ValueError(f"{what} {path}: column {repeated[0]!r} appears more than once in the header")
    if len(frame) < min_rows:
        raise ValueError(f"{what} {path} needs at least {min_rows} rows, has {len(frame)}")
    numbers = {c: int(k) + 1 for k, c in enumerate(frame.columns) if c in columns}
    out = CsvColumns(path, what, {}, numbers)
    for column in columns:
        values, bad = csv_numbers(frame[column])
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{what} {path}: non-numeric {column} at {out.locate(row, column)}: "
                             f"{frame[column].iloc[row]!r}")
        if not np.all(np.isfinite(values)):
            row = int(np.flatnonzero(~np.isfinite(values))[0])
            raise out.error(row, column, "is NaN or infinite")
        out.values[column] = values
    return out


MAX_SPEED_MPS = 100.0  # top scenario speed [m/s] (Scenario's speed_mps bound)
MAX_DURATION_S = 600.0  # longest scenario [s] (Scenario's duration_s bound, an inputs log's length)
ROAD_MARGIN_M = 2.0  # road generated beyond the distance covered [m]
CSV_WHEELBASE_ALLOWANCE_M = 5.0  # room for any wheelbase behind distance 0 [m]


def _max_csv_distance_m() -> float:
    """The farthest distance [m] a road CSV may reach: the longest ride at the top speed
    (``MAX_DURATION_S`` x ``MAX_SPEED_MPS``) plus the rear wheel's start behind 0 and the margins."""
    return MAX_DURATION_S * MAX_SPEED_MPS + CSV_WHEELBASE_ALLOWANCE_M + 2 * ROAD_MARGIN_M


def _check_csv_span(path: Path, first_m: float, last_m: float, ride: tuple[float, float] | None) -> None:
    """Refuse distances beyond the longest ride (they would ask for a huge grid) and, given the ride's
    span ``(start_m, end_m)``, a CSV that does not cover it."""
    limit = _max_csv_distance_m()
    for name, value in (("first", first_m), ("last", last_m)):
        if abs(value) > limit:
            raise ValueError(f"road CSV {path}: {name} distance_m {value:g} m is beyond the longest possible ride "
                             f"(|distance| <= {limit:g} m)")
    if ride is not None:
        start_m, end_m = ride
        if first_m > start_m or last_m < end_m:
            raise ValueError(f"road CSV {path} covers {first_m:g} to {last_m:g} m, the ride needs {start_m:g} to "
                             f"{end_m:g} m (the rear wheel starts one wheelbase behind 0): extend the file")


def road_from_csv(path: str | Path, dx_m: float = ROAD_DX_M, ride_m: tuple[float, float] | None = None) -> RoadProfile:
    """Read a CSV with columns ``distance_m`` and ``height_m`` and resample it onto the grid.

    :param ride_m: the distances ``(start_m, end_m)`` the wheels travel over; the CSV must cover them.

    Raises :class:`ValueError` naming the file and the fault for an empty file, missing
    columns, non-numeric or NaN values, distances that do not strictly increase (naming the
    data row, line and column; see :func:`read_csv_columns`), distances beyond the longest
    possible ride, or a file that does not cover ``ride_m``.
    """
    path = Path(path)
    table = read_csv_columns(path, ("distance_m", "height_m"), "road CSV")
    distance = table.values["distance_m"]
    if np.any(np.diff(distance) <= 0):
        row = int(np.flatnonzero(np.diff(distance) <= 0)[0]) + 1
        raise ValueError(f"road CSV {path}: distance_m must strictly increase (fails at "
                         f"{table.locate(row, 'distance_m')})")
    _check_csv_span(path, float(distance[0]), float(distance[-1]), ride_m)
    x = _grid(float(distance[0]), float(distance[-1]), dx_m)
    return RoadProfile(float(distance[0]), dx_m, np.interp(x, distance, table.values["height_m"]), f"CSV {path.name}")


# ---------------------------------------------------------------- tyre contact enveloping
MAX_CONTACT_LENGTH_M = 1.0  # a tyre's contact patch is a few centimetres to about 0.15 m long


def envelope_road(road: RoadProfile, contact_length_m: float) -> RoadProfile:
    """The road as a tyre with a contact patch of length ``contact_length_m`` [m] feels it.

    The point contact of the thesis (MODEL.md section 3) follows every feature of the road; a
    real tyre spreads its load over a patch and bridges what is shorter than it (its enveloping
    behaviour). The standard first model, used here, is the road height averaged over the patch:
    ``u_e(x) = (1 / l) * integral of u over [x - l/2, x + l/2]``, a centred window, so no phase
    shift. It acts as the spatial low-pass filter ``|sin(pi n l) / (pi n l)|`` (n in cycles/m):
    a wavelength much longer than the patch passes, one equal to the patch (or an integer
    fraction of it) is removed, a constant stays, and a step becomes a ramp of the patch's length.

    The average is exact for the profile as the kernel reads it (linear between the grid points,
    end heights held beyond the grid): it is the difference of the profile's running integral at
    the two ends of the patch, so any ``contact_length_m`` works, not only whole grid steps. The
    result has the same grid (start, spacing, samples) as ``road``. ``contact_length_m = 0`` is
    the point contact and returns ``road`` itself.

    More elaborate enveloping models (the tandem elliptical cam of Schmeitz, 2004, which also
    lengthens the effective profile over sharp obstacles) change the response to steps and
    cleats; for the random roads' texture, the moving average is what the spatial-filter models
    of tyre enveloping reduce to at first order.
    """
    if not isinstance(road, RoadProfile):
        raise ValueError(f"road must be a RoadProfile, got {type(road).__name__}")
    length = contact_length_m
    if isinstance(length, bool) or not isinstance(length, (int, float, np.integer, np.floating)) \
            or not math.isfinite(length) or not 0.0 <= length <= MAX_CONTACT_LENGTH_M:
        raise ValueError(f"contact_length_m must be in [0, {MAX_CONTACT_LENGTH_M}] m, got {contact_length_m!r}")
    if length == 0.0:
        return road
    h, dx = road.heights_m, road.dx_m
    # running integral of the piecewise-linear profile at the grid points [m^2]
    nodes = np.concatenate([[0.0], np.cumsum(0.5 * (h[:-1] + h[1:]) * dx)])
    half = 0.5 * length / dx  # half the patch, in grid steps
    u = np.arange(h.size, dtype=np.float64)
    average = (_running_integral(h, nodes, dx, u + half) - _running_integral(h, nodes, dx, u - half)) / length
    return RoadProfile(road.start_m, dx, average, f"{road.description}, enveloped over {length:g} m")


def _running_integral(h: np.ndarray, nodes: np.ndarray, dx: float, u: np.ndarray) -> np.ndarray:
    """Integral of the linearly interpolated profile from grid point 0 to position ``u`` (in grid
    steps, any real value; the end heights are held outside the grid) [m^2]."""
    last = h.size - 1
    j = np.clip(np.floor(u), 0, last - 1).astype(np.int64)
    d = np.clip(u, 0.0, float(last)) - j  # fraction of segment j covered, 0..1
    inside = nodes[j] + dx * (h[j] * d + 0.5 * (h[j + 1] - h[j]) * d * d)
    below = h[0] * np.minimum(u, 0.0) * dx  # u < 0: the first height held
    above = h[-1] * np.maximum(u - last, 0.0) * dx  # u > last: the last height held
    return inside + below + above
