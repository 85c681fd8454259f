"""Seed-level statistics as rliable reports them: the interquartile mean (IQM) and its 95 %
percentile-bootstrap interval, resampling seeds."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["iqm", "iqm_interval"]


def iqm(values: Sequence[float] | np.ndarray) -> float:
    """Mean of the middle half of ``values`` (the 25-75 % quantile range; all of them below 4)."""
    v = np.sort(np.asarray(values, dtype=np.float64))
    n = len(v)
    lo, hi = int(np.floor(0.25 * n)), int(np.ceil(0.75 * n))
    return float(v[lo:hi].mean()) if hi > lo else float(v.mean())


def iqm_interval(values: Sequence[float] | np.ndarray, n_boot: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """``(IQM, low, high)``: the IQM of seed-level scores and its 95 % percentile-bootstrap
    interval over ``n_boot`` resamples of the seeds (seeded: the same input gives the same interval)."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"iqm_interval needs finite values, got {values!r}")
    rng = np.random.default_rng(seed)
    # all resamples in one draw (the same stream as one draw per resample), each row's IQM at once
    resamples = np.sort(rng.choice(x, (n_boot, x.size), replace=True), axis=1)
    n = x.size
    lo, hi = int(np.floor(0.25 * n)), int(np.ceil(0.75 * n))
    boots = resamples[:, lo:hi].mean(axis=1) if hi > lo else resamples.mean(axis=1)
    return iqm(x), float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))
