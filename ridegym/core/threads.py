"""Threads that never cost speed: run the faster of the one-thread and the threaded kernel call.

The two calls give bit-identical results (every sub-env is independent), so which one runs may
change from step to step. On a busy machine numba's worker threads wait for a core, and GNU
OpenMP's spinning idle threads made ``num_threads=2`` 10-35x slower than one thread (measured in
docs/PERFORMANCE.md): :func:`quiet_openmp_wait` lets them sleep, and :class:`FasterOfTwo` times
both calls now and then and runs the faster one in between, so the threaded call is used only
while it pays.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from typing import Any

__all__ = ["FasterOfTwo", "quiet_openmp_wait"]


def quiet_openmp_wait() -> None:
    """Make GNU OpenMP's idle threads sleep at once instead of spinning (``GOMP_SPINCOUNT=0``)
    unless the user set a wait policy; call before numba starts its threads.

    A spinning worker holds a core between kernel calls; on a busy machine it takes the core
    the calling thread needs, which made ``num_threads=2`` up to 25x slower than one thread
    (docs/PERFORMANCE.md). Only libraries that load GNU OpenMP after this call are affected.
    """
    if "OMP_WAIT_POLICY" not in os.environ:
        os.environ.setdefault("GOMP_SPINCOUNT", "0")


class FasterOfTwo:
    """Call ``one_thread`` or ``threaded`` (same arguments, same result), whichever was faster
    at the last probe.

    A probe runs each call ``PROBE_ROUNDS`` times in a row (threaded first), timing each from its
    start to the next call's start, and switches to the other call only when its median time (the
    first call of each run not counted) is under ``margin`` times that of the current one
    (threaded at first). Probes run at the first calls,
    then after ``probe_every`` calls; the interval doubles (up to ``max_interval``) while the
    choice stays the same and falls back to ``probe_every`` when it changes, so a machine that
    becomes busy (or idle) is followed, and probing a slow path costs little.

    :param one_thread: the kernel call on the calling thread
    :param threaded: the same call split over numba's threads
    :param probe_every: calls between the first probes
    :param max_interval: longest interval between probes
    :param margin: the other call must take under ``margin`` times the current one's time to be switched to
    :param clock: the timer [s]
    """

    PROBE_ROUNDS = 5

    def __init__(self, one_thread: Callable[..., Any], threaded: Callable[..., Any], probe_every: int = 256,
                 max_interval: int = 16_384, margin: float = 0.9,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        if not 2 * self.PROBE_ROUNDS < probe_every <= max_interval:
            raise ValueError(f"need {2 * self.PROBE_ROUNDS} < probe_every <= max_interval, got "
                             f"{probe_every!r}, {max_interval!r}")
        if not 0.0 < margin <= 1.0:
            raise ValueError(f"margin must be in (0, 1], got {margin!r}")
        self._paths = (one_thread, threaded)
        self.probe_every = int(probe_every)
        self.max_interval = int(max_interval)
        self.margin = float(margin)
        self._clock = clock
        self._interval = self.probe_every
        self._countdown = 0  # calls until the next probe
        self._probe_left = 0
        self._pending: tuple[int, float, bool, bool] | None = None
        self._times: tuple[list[float], list[float]] = ([], [])
        self.threaded_chosen = True
        """whether the threaded call runs between probes (after the last probe)"""

    def __call__(self, *args: Any) -> Any:
        now = self._clock()
        if self._pending is not None:  # the previous call was a probe: its cost is the time until now
            which, start, counted, last = self._pending
            self._pending = None
            if counted:
                self._times[which].append(now - start)
            if last:
                self._choose()
        if self._countdown > 0:
            self._countdown -= 1
            return self._paths[self.threaded_chosen](*args)
        if self._probe_left == 0:  # a probe starts
            self._probe_left = 2 * self.PROBE_ROUNDS
            self._times = ([], [])
        # a run of threaded calls, then a run of one-thread calls, each timed from its start to the
        # next call's start (so work that idle threads slow down between calls is counted too); the
        # first call of each run (threads waking up, or still winding down) is not counted
        which = self._probe_left > self.PROBE_ROUNDS
        counted = self._probe_left not in (2 * self.PROBE_ROUNDS, self.PROBE_ROUNDS)
        self._probe_left -= 1
        self._pending = (int(which), now, counted, self._probe_left == 0)
        if self._probe_left == 0:
            self._countdown = self._interval  # resumed after the choice at the next call
        return self._paths[which](*args)

    def _choose(self) -> None:
        one, threaded = (statistics.median(t) for t in self._times)  # robust to a preempted call
        # hysteresis: the other call must be clearly faster (by the margin) to be switched to
        chosen = one >= self.margin * threaded if self.threaded_chosen else threaded < self.margin * one
        same = chosen == self.threaded_chosen
        self._interval = min(2 * self._interval, self.max_interval) if same else self.probe_every
        self.threaded_chosen = chosen
        self._countdown = self._interval
