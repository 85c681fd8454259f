"""The thesis's indexes (sections 4.6.1-4.6.3) and standard ride metrics.

* grip index of a wheel = 1 / (RMS(F - mean F) / 1000), F the tyre contact force [N] (Eq 4-31 to
  4-35; the thesis writes the net force on the unsprung mass, the contact force is what grip
  means); average grip index = (front + rear) / 2;
* heave comfort = 5 - 1 / RMS(z'' - mean z'') [m/s^2], pitch comfort = 5 - 1 / RMS(theta'' -
  mean theta'') [deg/s^2] (Eq 4-36 to 4-45 as the thesis computed them: larger means larger
  accelerations, whatever the prose says); plain RMS values are reported beside them;
* ``heave_wk_rms_mps2``: the ISO 2631-1 frequency-weighted (Wk) RMS of the heave acceleration
  at the CoG, the standard's comfort measure (:mod:`ridegym.physics.comfort`);

Indexes compare only runs of equal duration and sample rate (the rest period raises them).
An RMS below ``RMS_FLOOR`` is taken as the floor, so an undisturbed run gives a large, finite
index rather than infinity.

The score of an episode (:func:`episode_score`) is its average grip index, and 0.0 for an episode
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
           "GRIP_FIELDS", "BEFORE_FAILURE", "Score", "is_failed", "episode_score", "mean_score", "mark_failure"]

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


def metrics_from_sums(acc: np.ndarray, params: VehicleParams, dt_s: float) -> dict[str, float]:
    """Metrics from the kernel's episode accumulators (one row of ``RideEngine.acc``)."""
    n = acc[dyn.A_N]
    counts = dict(
        lift_f=acc[dyn.A_LIFTF], lift_r=acc[dyn.A_LIFTR], bump_f=acc[dyn.A_BUMPF], bump_r=acc[dyn.A_BUMPR],
        maxc_f=acc[dyn.A_MAXCF], maxr_f=acc[dyn.A_MAXRF], maxc_r=acc[dyn.A_MAXCR], maxr_r=acc[dyn.A_MAXRR],
    )
    return _assemble(
        params,
        _rms_from_sums(n, acc[dyn.A_SF1], acc[dyn.A_SF2]),
        _rms_from_sums(n, acc[dyn.A_SR1], acc[dyn.A_SR2]),
        _rms_from_sums(n, acc[dyn.A_SAZ1], acc[dyn.A_SAZ2]),
        _rms_from_sums(n, acc[dyn.A_SAP1], acc[dyn.A_SAP2]),
        {k: float(v) for k, v in counts.items()},
        dt_s,
        float(n),
        _rms_from_sums(acc[dyn.A_WKN], acc[dyn.A_WK1], acc[dyn.A_WK2]),
    )


def metrics_from_trace(trace, params: VehicleParams, dt_s: float) -> dict[str, float]:
    """The same metrics recomputed from a physics-rate trace DataFrame (``simulate().trace``)."""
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


def episode_score(metrics: Mapping[str, Any], index: str = "average_grip_index") -> float:
    """The score of one episode: its average grip index (or the grip ``index`` named, one of
    :data:`GRIP_FIELDS`), 0.0 when it failed (:func:`is_failed`)."""
    if index not in GRIP_FIELDS:
        raise ValueError(f"index must be one of {GRIP_FIELDS}, got {index!r}")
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
    indexes (:data:`GRIP_FIELDS`) scored by the same rule: a failed episode's are 0.0, so any
    mean over them is the score, and what they measured before the failure (often a calm
    stretch) is kept under ``<name>_before_failure`` (e.g. ``average_grip_index_before_failure``),
    present only in a failed episode's metrics. The other metrics stay those of the time before
    the failure (``duration_s`` says how long)."""
    out = dict(metrics)
    failed = is_failed(out)
    out["failed"] = failed
    out["score"] = episode_score(out)
    for name in GRIP_FIELDS:
        if failed:
            out[name + BEFORE_FAILURE] = out[name]
        out[name] = episode_score(metrics, name)
    return out
