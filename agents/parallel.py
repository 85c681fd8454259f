"""One parallel map for every batch workload: serial, a local process pool, or Ray.

:func:`parallel_map` runs ``fn(item)`` for every item and yields ``(index, result)`` pairs as
the jobs finish (not in input order), so the driver records each result the moment it exists:
resume files and atomic writes stay in the driver, and a worker that dies loses only the job it
was running. Every backend calls the same ``fn`` on the same items, so results do not depend on
the backend (``fn`` must be deterministic in its item, as every ridegym job is: seeds travel in
the items).

Backends:

``"serial"``
    In the driver process, in order.
``"process"`` (default)
    A :class:`concurrent.futures.ProcessPoolExecutor` of ``workers`` processes (default: the
    CPUs this process may run on, :func:`available_cpus`), started by ``fork`` where the
    platform has it (the workers inherit the loaded modules and compiled kernels), else ``spawn``.
    ``workers=1`` runs in the driver, as a pool of one process would only add start-up and pickling.
    A worker ends itself within :data:`WORKER_WATCH_INTERVAL_S` of its driver's death (a SIGKILL
    included), so no worker, forkserver or resource tracker outlives the run.
``"ray"``
    Ray tasks (``pip install ridegym[cluster]``). ``address=None`` starts a private local Ray
    instance with ``workers`` CPUs (default: :func:`available_cpus`), even where a cluster runs,
    and shuts it down afterwards; ``"HOST:PORT"`` joins the cluster whose head listens there
    (``ray start --head --port=PORT``); ``"ray://HOST:PORT"`` connects through Ray Client;
    ``"auto"`` joins whichever Ray instance this machine finds first, which on a shared node may
    be another user's, so it prints a warning: name your head instead. A ``HOST:PORT`` address
    nothing answers on is refused within :data:`RAY_CONNECT_TIMEOUT_S`. A driver that has
    already called ``ray.init`` keeps its session. ``workers`` caps the tasks in flight
    (default: the cluster's CPUs). Each task takes one CPU; a task whose worker process dies is
    retried by Ray (``max_retries``).

The first job that runs in each worker process prints one line to stderr saying whether the
numba cache holds ridegym's kernels (``warm``) or the worker is about to compile them, which
takes 1-2 min per process (see :func:`numba_cache_status`).
"""

from __future__ import annotations

import multiprocessing
import os
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, TypeVar

__all__ = ["BACKENDS", "parallel_map", "numba_cache_status", "pool_context", "available_cpus", "probe_ray_address",
           "FORWARDED_ENV", "AUTO_ADDRESS_WARNING", "process_alive"]

T = TypeVar("T")
R = TypeVar("R")

BACKENDS = ("serial", "process", "ray")
# environment variables a Ray worker gets from the driver (when the driver has them set)
FORWARDED_ENV = ("OMP_NUM_THREADS", "NUMBA_CACHE_DIR", "NUMBA_NUM_THREADS", "RIDEGYM_QUIET_WORKERS")
KERNELS = ("advance", "control_step", "write_observations")  # ridegym.physics.dynamics kernels every job runs

_REPORTED_PID: int | None = None
WORKER_WATCH_INTERVAL_S = 0.5  # how often a pool worker checks that its driver still runs [s]
RAY_CONNECT_TIMEOUT_S = 5.0  # TCP probe of a Ray address before ray.init, which would wait forever [s]

AUTO_ADDRESS_WARNING = ("ridegym: Ray address 'auto' joins whichever Ray instance this machine finds first (on a "
                        "shared node possibly another user's): give your head's HOST:PORT instead")


def available_cpus() -> int:
    """CPUs this process may run on: its affinity mask where the platform has one (a batch
    scheduler's allocation), else the core count."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def numba_cache_status() -> str:
    """One line on the state of ridegym's numba kernels in this process.

    ``loaded``: compiled in this process already (e.g. inherited through ``fork``); ``warm``:
    the on-disk cache (``NUMBA_CACHE_DIR`` or ``ridegym/physics/__pycache__``) has a current index for
    every kernel, so the first call loads instead of compiling; otherwise the kernels missing
    from the cache are named and the worker will compile them. The check reads numba's cache
    index (``*.nbi``) through numba's own cache object; an index whose source stamp no longer
    matches ``dynamics.py`` counts as missing, as numba would treat it.
    """
    from ridegym.physics import dynamics

    loaded, cold = [], []
    where = ""
    for name in KERNELS:
        dispatcher = getattr(dynamics, name)
        if dispatcher.signatures:
            loaded.append(name)
            continue
        try:
            cache_file = dispatcher._cache._cache_file
            where = str(dispatcher._cache._cache_path)
            if not cache_file._load_index():
                cold.append(name)
        except (AttributeError, OSError, EOFError, ValueError):
            return f"numba cache state unknown for {name} (numba {_numba_version()})"
    if len(loaded) == len(KERNELS):
        return "numba kernels already loaded in this process"
    if not cold:
        return f"numba cache warm ({where})"
    return f"numba cache cold for {', '.join(cold)} in {where}: compiling (1-2 min)"


def _numba_version() -> str:
    import numba

    return numba.__version__


def _report_once() -> None:
    global _REPORTED_PID
    if _REPORTED_PID == os.getpid():
        return
    _REPORTED_PID = os.getpid()
    if os.environ.get("RIDEGYM_QUIET_WORKERS"):
        return
    print(f"[worker {socket.gethostname()}:{os.getpid()}] {numba_cache_status()}", file=sys.stderr, flush=True)


def _call(fn: Callable[[T], R], item: T) -> R:
    """Worker side of every backend: report the cache state once per process, then run the job."""
    _report_once()
    return fn(item)


def pool_context(start_method: str | None = None) -> multiprocessing.context.BaseContext:
    """``start_method`` if the platform has it; by default ``fork`` where available, else ``spawn``."""
    methods = multiprocessing.get_all_start_methods()
    if start_method is not None and start_method not in ("fork", "spawn", "forkserver"):
        raise ValueError(f"start_method must be 'fork', 'spawn' or 'forkserver', not {start_method!r}")
    chosen = start_method if start_method in methods else ("fork" if "fork" in methods else "spawn")
    return multiprocessing.get_context(chosen)


def parallel_map(fn: Callable[[T], R], items: Iterable[T], *, backend: str = "process", workers: int | None = None,
                 address: str | None = None, progress: bool | None = None, desc: str = "jobs",
                 start_method: str | None = None, max_retries: int = 3) -> Iterator[tuple[int, R]]:
    """Yield ``(index, fn(items[index]))`` for every item, in the order the jobs finish.

    :param fn: a picklable function of one item (module-level, or a ``functools.partial`` of one).
    :param backend: ``"serial"``, ``"process"`` or ``"ray"`` (module docstring).
    :param workers: processes (``process``), tasks in flight (``ray``); ignored by ``serial``.
        None: what the backend offers (:func:`available_cpus`; a Ray cluster's CPUs).
    :param address: Ray only: ``None`` (local), ``"HOST:PORT"``, ``"ray://HOST:PORT"`` or ``"auto"``.
    :param progress: a tqdm bar on stderr; ``None``: only when stderr is a terminal.
    :param desc: the bar's label.
    :param start_method: process only: ``"fork"``, ``"spawn"`` or ``"forkserver"`` (default
        ``fork`` where available, else ``spawn``).
    :param max_retries: Ray only: retries of a task whose worker process died.
    :raises ValueError: an unknown backend, ``workers < 1``, or ``address`` without Ray.

    An exception raised by a job is raised in the driver after the results that had already
    finished have been yielded; the jobs still queued are cancelled.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, not {backend!r}")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a positive integer or None, not {workers!r}")
    if address is not None and backend != "ray":
        raise ValueError(f"address={address!r} is for backend='ray', not {backend!r}")
    items = list(items)
    from tqdm import tqdm

    show = sys.stderr.isatty() if progress is None else bool(progress)
    bar = tqdm(total=len(items), desc=desc, unit="job", disable=not show, smoothing=0.1)
    try:
        if backend == "ray":
            source = _ray_map(fn, items, workers, address, max_retries)
        elif backend == "process" and (workers or available_cpus()) > 1 and len(items) > 1:
            source = _process_map(fn, items, workers or available_cpus(), start_method)
        else:
            source = ((i, _call(fn, item)) for i, item in enumerate(items))
        for index, result in source:
            bar.update()
            yield index, result
    finally:
        bar.close()


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, dead but not yet reaped, counts as dead)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except (OSError, IndexError):
        return True  # no /proc: the signal probe decides


def _end_with_driver(driver_pid: int, interval_s: float = WORKER_WATCH_INTERVAL_S) -> None:
    """Pool initializer: a daemon thread ends this worker once the driver process is gone.

    A worker blocks on its job queue, which it holds both ends of, so the driver's death (a
    SIGKILL) alone never wakes it; with the workers gone, the forkserver (which waits for its
    clients) and the resource tracker (which waits for every holder of its pipe) exit too.
    """
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(interval_s)
            if os.getppid() != parent or not process_alive(driver_pid):
                os._exit(1)  # no cleanup to run: the results had nowhere to go

    threading.Thread(target=watch, name="ridegym-driver-watch", daemon=True).start()


def _process_map(fn: Callable[[T], R], items: list[T], workers: int, start_method: str | None
                 ) -> Iterator[tuple[int, R]]:
    with ProcessPoolExecutor(min(workers, len(items)), mp_context=pool_context(start_method),
                             initializer=_end_with_driver, initargs=(os.getpid(),)) as pool:
        pending: dict[Future, int] = {pool.submit(_call, fn, item): i for i, item in enumerate(items)}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                # finished results first, so an error (or a dead worker) loses none of them
                failed = [error for f in done if (error := f.exception()) is not None]
                for future in done:
                    if future.exception() is None:
                        yield pending.pop(future), future.result()
                if failed:
                    raise failed[0]
        finally:
            for future in pending:
                future.cancel()


def probe_ray_address(address: str, timeout_s: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """Refuse a ``HOST:PORT`` / ``ray://HOST:PORT`` address nothing answers on within ``timeout_s``.

    ``ray.init`` waits for such an address for ever; a TCP connect with a timeout tells in
    seconds. ``"auto"`` and ``"local"`` (and an address without a port) are left to Ray.

    :raises ValueError: naming the address.
    """
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return
    try:
        with socket.create_connection((host.strip("[]") or "127.0.0.1", int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise ValueError(f"no Ray cluster answers at {address} (TCP connect within {timeout_s:g} s: "
                         f"{exc.strerror or exc})") from None


def _ray_map(fn: Callable[[T], R], items: list[T], workers: int | None, address: str | None,
             max_retries: int) -> Iterator[tuple[int, R]]:
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ValueError("backend='ray' needs Ray: pip install 'ridegym[cluster]'") from exc
    started = not ray.is_initialized()
    if started:
        env = {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}
        kwargs: dict[str, Any] = {"runtime_env": {"env_vars": env}} if env else {}
        if address is None:  # a private local instance
            kwargs |= {"num_cpus": workers or available_cpus(), "include_dashboard": False}
        elif address == "auto":
            print(AUTO_ADDRESS_WARNING, file=sys.stderr, flush=True)
        else:
            probe_ray_address(address)
        try:
            ray.init(address=address or "local", logging_level="WARNING", **kwargs)
        except ConnectionError as exc:
            raise ValueError(f"cannot join Ray at {address}: {' '.join(str(exc).split())}") from None
    try:
        limit = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        task = ray.remote(num_cpus=1, max_retries=max_retries)(_call)
        fn_ref = ray.put(fn)
        queue = list(enumerate(items))[::-1]
        running: dict[Any, int] = {}
        try:
            while queue or running:
                while queue and len(running) < limit:
                    i, item = queue.pop()
                    running[task.remote(fn_ref, item)] = i
                done, _ = ray.wait(list(running), num_returns=1)
                try:
                    result = ray.get(done[0])
                except Exception:
                    # the results that have finished meanwhile first, then the error
                    others = [r for r in running if r != done[0]]
                    ready = ray.wait(others, num_returns=len(others), timeout=0)[0] if others else []
                    for ref in ready:
                        try:
                            value = ray.get(ref)
                        except Exception:
                            continue
                        yield running.pop(ref), value
                    raise
                yield running.pop(done[0]), result
        finally:
            for ref in running:
                ray.cancel(ref)
    finally:
        if started:
            ray.shutdown()
