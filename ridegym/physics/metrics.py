"""The thesis's indexes (sections 4.6.1-4.6.3) and standard ride metrics.

* grip index of a wheel = 1 / (RMS(F - mean F) / 1000), F the tyre contact force [N] (Eq 4-31 to
  4-35; the thesis writes the net force on the unsprung mass, the contact force is what grip
  means); average grip index = (front + rear) / 2;
* heave comfort = 5 - 1 / RMS(z'' - mean z'') [m/s^2], pitch comfort = 5 - 1 / RMS(theta'' -
  mean theta'') [deg/s^2] (Eq 4-36 to 4-45 as the thesis computed them: larger means larger
  accelerations, whatever the prose says); plain RMS values are reported beside them;
* ``heave_wk_rms_mps2``: the ISO 2631-1 frequency-weighted (Wk) RMS of the heave acceleration
  at the CoG, the standard's comfort measure (:mod:`ridegym.physics.comfort`);
* with the ``"capacity"`` grip measure (``RideSettings.grip_measure``), also the force capacity
  each tyre keeps, relative to its static capacity (docs/MODEL.md section 8):
  ``front_grip_capacity``, ``rear_grip_capacity`` (means over the ride), ``average_grip_capacity``
  (their mean), the ``*_worst_1pct`` figures (the capacity exceeded 99 % of the time, from the
  kernel's histogram, to a bin of ``CAP_BIN_WIDTH``) and ``grip_measure``.

Indexes compare only runs of equal duration and sample rate (the rest period raises them).
An RMS below ``RMS_FLOOR`` is taken as the floor, so an undisturbed run gives a large, finite
index rather than infinity.

The score of an episode (:func:`episode_score`) is its average grip figure of the measure its
metrics name (:func:`score_key`: the average grip index, or ``average_grip_capacity``), and 0.0 for an episode
that failed (a non-empty ``failure``): the indexes of a failed run cover only the part before the
failure, often its calmest, so they never count. Every evaluation (the training callback, the
tuner, the distillation, the benchmark, the ablation, the policy report) scores by this one rule,
and :func:`mean_score` counts the failures behind a mean.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any, NamedTuple

import numpy as np

from ridegym.physics import dynamics as dyn
from ridegym.physics.params import VehicleParams

__all__ = ["grip_index", "comfort_index", "rms_about_mean", "metrics_from_sums", "metrics_from_trace", "METRIC_NAMES",
           "GRIP_FIELDS", "BEFORE_FAILURE", "Score", "is_failed", "episode_score", "mean_score", "mark_failure", "GRIP_MEASURES",
           "check_grip_measure", "grip_key", "score_key", "grip_fields", "measure_of", "CAPACITY_NAMES"]

GRIP_MEASURES = dyn.GRIP_MEASURES
WORST_FRACTION = 0.01  # the capacity measure's second figure: its worst 1 % of the ride

RMS_FLOOR = 1e-9


def _rms_from_sums(n: float, s1: float, s2: float) -> float:
    if n <= 0:
        return 0.0
    mean = s1 / n
    return math.sqrt(max(s2 / n - mean * mean, 0.0))


def rms_about_mean(signal: np.ndarray) -> float:
    """RMS of ``signal - mean(signal)``."""
    x = np.asarray(signal, dtype=np.float64)
    return float(np.sqrt(np.mean((x - x.mean()) ** 2)))


def grip_index(rms_dynamic_force_n: float) -> float:
    """Thesis grip index from the RMS of the tyre force about its mean [N]."""
    return 1000.0 / max(rms_dynamic_force_n, RMS_FLOOR)


def comfort_index(rms_accel: float) -> float:
    """Thesis comfort index ``5 - 1 / RMS`` (heave in m/s^2, pitch in deg/s^2)."""
    return 5.0 - 1.0 / max(rms_accel, RMS_FLOOR)


METRIC_NAMES = (
    "front_grip_index", "rear_grip_index", "average_grip_index", "heave_comfort_index", "pitch_comfort_index",
    "rms_heave_accel_mps2", "rms_pitch_accel_degps2", "front_rms_dynamic_load_ratio", "rear_rms_dynamic_load_ratio",
    "front_liftoff_time_s", "rear_liftoff_time_s", "front_bump_stop_time_s", "rear_bump_stop_time_s",
    "front_max_compression_m", "front_max_rebound_m", "rear_max_compression_m", "rear_max_rebound_m", "duration_s",
    "heave_wk_rms_mps2",
)


def _assemble(params: VehicleParams, rms_f: float, rms_r: float, rms_az: float, rms_ap: float, counts: dict,
              dt_s: float, n: float, wk_rms: float) -> dict[str, float]:
    gf, gr = grip_index(rms_f), grip_index(rms_r)
    return {
        "front_grip_index": gf,
        "rear_grip_index": gr,
        "average_grip_index": 0.5 * (gf + gr),
        "heave_comfort_index": comfort_index(rms_az),
        "pitch_comfort_index": comfort_index(rms_ap),
        "rms_heave_accel_mps2": rms_az,
        "rms_pitch_accel_degps2": rms_ap,
        "front_rms_dynamic_load_ratio": rms_f / params.front_static_tyre_load_n,
        "rear_rms_dynamic_load_ratio": rms_r / params.rear_static_tyre_load_n,
        "front_liftoff_time_s": counts["lift_f"] * dt_s,
        "rear_liftoff_time_s": counts["lift_r"] * dt_s,
        "front_bump_stop_time_s": counts["bump_f"] * dt_s,
        "rear_bump_stop_time_s": counts["bump_r"] * dt_s,
        "front_max_compression_m": counts["maxc_f"],
        "front_max_rebound_m": counts["maxr_f"],
        "rear_max_compression_m": counts["maxc_r"],
        "rear_max_rebound_m": counts["maxr_r"],
        "duration_s": n * dt_s,
        "heave_wk_rms_mps2": wk_rms,
    }


CAPACITY_NAMES = (
    "front_grip_capacity", "rear_grip_capacity", "average_grip_capacity", "front_grip_capacity_worst_1pct",
    "rear_grip_capacity_worst_1pct", "average_grip_capacity_worst_1pct",
)
"""The figures the ``"capacity"`` grip measure adds to the metrics."""


def _worst_quantile(histogram: np.ndarray, fraction: float) -> float:
    """The capacity ratio below which ``fraction`` of the samples of ``histogram`` (the kernel's
    bins of ``dyn.CAP_BIN_WIDTH``) lie, linear within its bin; 0.0 for no samples."""
    total = float(histogram.sum())
    if total <= 0:
        return 0.0
    below = np.cumsum(histogram)
    k = int(np.searchsorted(below, fraction * total))  # the first bin that reaches the fraction
    before = below[k - 1] if k > 0 else 0.0
    inside = (fraction * total - before) / histogram[k] if histogram[k] > 0 else 0.0
    return float((k + inside) * dyn.CAP_BIN_WIDTH)


def _capacity_metrics(acc: np.ndarray, n: float) -> dict[str, float]:
    """The capacity measure's figures (:data:`CAPACITY_NAMES`) from the episode accumulators."""
    front = acc[dyn.A_CAPF] / n if n > 0 else 0.0
    rear = acc[dyn.A_CAPR] / n if n > 0 else 0.0
    worst_f = _worst_quantile(acc[dyn.A_CAPHF:dyn.A_CAPHF + dyn.CAP_BINS], WORST_FRACTION)
    worst_r = _worst_quantile(acc[dyn.A_CAPHR:dyn.A_CAPHR + dyn.CAP_BINS], WORST_FRACTION)
    values = (float(front), float(rear), 0.5 * float(front + rear), worst_f, worst_r, 0.5 * (worst_f + worst_r))
    return dict(zip(CAPACITY_NAMES, values))


def metrics_from_sums(acc: np.ndarray, params: VehicleParams, dt_s: float,
                      grip_measure: str = "thesis") -> dict[str, float | str]:
    """Metrics from the kernel's episode accumulators (one row of ``RideEngine.acc``); with the
    ``"capacity"`` grip measure also its figures and ``grip_measure``."""
    n = acc[dyn.A_N]
    counts = dict(
        lift_f=acc[dyn.A_LIFTF], lift_r=acc[dyn.A_LIFTR], bump_f=acc[dyn.A_BUMPF], bump_r=acc[dyn.A_BUMPR],
        maxc_f=acc[dyn.A_MAXCF], maxr_f=acc[dyn.A_MAXRF], maxc_r=acc[dyn.A_MAXCR], maxr_r=acc[dyn.A_MAXRR],
    )
    out: dict[str, float | str] = dict(_assemble(
        params,
        _rms_from_sums(n, acc[dyn.A_SF1], acc[dyn.A_SF2]),
        _rms_from_sums(n, acc[dyn.A_SR1], acc[dyn.A_SR2]),
        _rms_from_sums(n, acc[dyn.A_SAZ1], acc[dyn.A_SAZ2]),
        _rms_from_sums(n, acc[dyn.A_SAP1], acc[dyn.A_SAP2]),
        {k: float(v) for k, v in counts.items()},
        dt_s,
        float(n),
        _rms_from_sums(acc[dyn.A_WKN], acc[dyn.A_WK1], acc[dyn.A_WK2]),
    ))
    if grip_measure == "capacity":
        out |= _capacity_metrics(acc, float(n))
        out["grip_measure"] = grip_measure
    elif grip_measure != "thesis":
        raise ValueError(f"grip_measure must be one of {GRIP_MEASURES}, got {grip_measure!r}")
    return out


def metrics_from_trace(trace, params: VehicleParams, dt_s: float) -> dict[str, float]:
    """The same metrics recomputed from a physics-rate trace DataFrame (``simulate().trace``); the
    thesis's alone (the trace holds no relaxed loads)."""
    ff = trace["front_tyre_force_n"].to_numpy()
    fr = trace["rear_tyre_force_n"].to_numpy()
    tf = trace["front_travel_m"].to_numpy()
    tr = trace["rear_travel_m"].to_numpy()
    counts = dict(
        lift_f=float(np.sum(ff == 0.0)), lift_r=float(np.sum(fr == 0.0)),
        bump_f=float(np.sum(trace["front_bump_stop_force_n"].to_numpy() != 0.0)),
        bump_r=float(np.sum(trace["rear_bump_stop_force_n"].to_numpy() != 0.0)),
        maxc_f=max(float(tf.max()), 0.0), maxr_f=max(float(-tf.min()), 0.0),
        maxc_r=max(float(tr.max()), 0.0), maxr_r=max(float(-tr.min()), 0.0),
    )
    return _assemble(
        params, rms_about_mean(ff), rms_about_mean(fr), rms_about_mean(trace["heave_accel_mps2"].to_numpy()),
        rms_about_mean(trace["pitch_accel_degps2"].to_numpy()), counts, dt_s, float(len(trace)),
        heave_wk_rms_from_trace(trace["heave_accel_mps2"].to_numpy(), dt_s),
    )


def heave_wk_rms_from_trace(heave_accel_mps2: np.ndarray, dt_s: float) -> float:
    """The kernel's comfort measure recomputed from a physics-rate heave acceleration: averaged
    over each comfort sample interval (:func:`ridegym.physics.comfort.decimated_rms_inputs`, whole
    intervals only, as the kernel samples), weighted by Wk, RMS about the mean."""
    from scipy.signal import sosfilt

    from ridegym.physics.comfort import comfort_decimation, decimated_rms_inputs, wk_sos

    physics_hz = 1.0 / dt_s
    every = comfort_decimation(physics_hz)
    whole = np.asarray(heave_accel_mps2, dtype=np.float64)[: (len(heave_accel_mps2) // every) * every]
    if whole.size == 0:
        return 0.0
    boxed, fs_hz = decimated_rms_inputs(whole, physics_hz, physics_hz / every)
    return rms_about_mean(sosfilt(wk_sos(fs_hz), boxed))


# ----------------------------------------------------------------------------- the score

#: the grip indexes :func:`mark_failure` scores by the failure rule (0 in a failed episode's metrics)
GRIP_FIELDS = ("front_grip_index", "rear_grip_index", "average_grip_index")
#: the suffix under which :func:`mark_failure` keeps a failed episode's raw grip indexes
BEFORE_FAILURE = "_before_failure"
_GRIP_KEYS = {"thesis": "{}_grip_index", "capacity": "{}_grip_capacity"}


def check_grip_measure(grip_measure: object) -> str:
    """``grip_measure`` if it is one of :data:`GRIP_MEASURES` (ValueError naming the field otherwise)."""
    if not isinstance(grip_measure, str) or grip_measure not in GRIP_MEASURES:
        raise ValueError(f"grip_measure must be one of {GRIP_MEASURES}, got {grip_measure!r}")
    return grip_measure


def grip_key(objective: str, grip_measure: str = "thesis") -> str:
    """The metric of ``objective`` (``"average"``, ``"front"``, ``"rear"``) under ``grip_measure``:
    ``"front_grip_index"``, ``"average_grip_capacity"``..."""
    if objective not in ("average", "front", "rear"):
        raise ValueError(f"objective must be one of ('average', 'front', 'rear'), got {objective!r}")
    return _GRIP_KEYS[check_grip_measure(grip_measure)].format(objective)


def score_key(grip_measure: str = "thesis") -> str:
    """The metric an episode is scored by under ``grip_measure``."""
    return grip_key("average", grip_measure)


def grip_fields(grip_measure: str = "thesis") -> tuple[str, ...]:
    """The grip figures :func:`mark_failure` scores by the failure rule under ``grip_measure``."""
    return GRIP_FIELDS + (CAPACITY_NAMES if check_grip_measure(grip_measure) == "capacity" else ())


def measure_of(metrics: Mapping[str, Any]) -> str:
    """The grip measure ``metrics`` were made with: their ``grip_measure``, the thesis's where they
    name none (a missing value read back from a table, NaN, counts as none)."""
    measure = metrics.get("grip_measure")
    return check_grip_measure(measure) if isinstance(measure, str) else "thesis"


class Score(NamedTuple):
    """A mean score and the failed episodes behind it (:func:`mean_score`)."""

    mean: float
    n_failed: int
    n: int


def is_failed(metrics: Mapping[str, Any]) -> bool:
    """Whether the episode of ``metrics`` failed: its ``failure`` is a non-empty reason (a missing
    value read back from a table, NaN or None, is no failure).

    :raises ValueError: when ``metrics`` has no ``failure`` entry (it cannot be scored).
    """
    if "failure" not in metrics:
        raise ValueError("metrics without a 'failure' entry cannot be scored (failed or not is unknown)")
    reason = metrics["failure"]
    return isinstance(reason, str) and reason != ""


def episode_score(metrics: Mapping[str, Any], index: str | None = None) -> float:
    """The score of one episode: its average grip figure under the measure it names
    (:func:`measure_of`, :func:`score_key`), or the grip figure ``index`` (one of
    :func:`grip_fields` of that measure); 0.0 when it failed (:func:`is_failed`)."""
    measure = measure_of(metrics)
    if index is None:
        index = score_key(measure)
    elif index not in grip_fields(measure):
        raise ValueError(f"index must be one of {grip_fields(measure)}, got {index!r}")
    return 0.0 if is_failed(metrics) else float(metrics[index])


def mean_score(results: Iterable[Mapping[str, Any]]) -> Score:
    """The mean :func:`episode_score` of ``results`` (episode metrics), the failed episodes among
    them and their number.

    :raises ValueError: for no episodes.
    """
    results = list(results)
    if not results:
        raise ValueError("no episodes to score")
    scores = [episode_score(m) for m in results]
    return Score(float(np.mean(scores)), sum(is_failed(m) for m in results), len(results))


def mark_failure(metrics: dict[str, Any]) -> dict[str, Any]:
    """``metrics`` with ``failed`` (bool) and ``score`` (:func:`episode_score`), and the grip
    figures (:func:`grip_fields` of its measure) scored by the same rule: a failed episode's are
    0.0, so any mean over them is the score, and what they measured before the failure (often a
    calm stretch) is kept under ``<name>_before_failure`` (e.g.
    ``average_grip_index_before_failure``), present only in a failed episode's metrics. The other
    metrics stay those of the time before the failure (``duration_s`` says how long)."""
    out = dict(metrics)
    failed = is_failed(out)
    out["failed"] = failed
    out["score"] = episode_score(out)
    for name in grip_fields(measure_of(out)):
        if failed:
            out[name + BEFORE_FAILURE] = out[name]
        out[name] = episode_score(metrics, name)
    return out
