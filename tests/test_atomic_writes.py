"""Result files are written whole or not at all.

``ridegym.core.files.atomic_write_bytes`` (re-exported as ``ridegym.agents.ppo.atomic_write_bytes``, where it
lived first) writes a temp file in the target's folder, fsyncs it and renames it over the
target. Faults are injected at each stage (the write itself mid-way, the
fsync, the rename, a KeyboardInterrupt, a SIGKILL of the writing process); the old file must
survive intact and, except after SIGKILL, no temp file may be left. Concurrent writers and a
reader never see a partial file. The benchmark's ``write_outputs`` (CSV, Markdown, PNGs) goes
through it, checked on a small frame shaped like ``run_benchmark``'s and by one quick run of
``scripts/benchmark.py``.
"""

from __future__ import annotations

import errno
import os
import shutil
import signal
import stat
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("stable_baselines3")

import ridegym.agents.ppo as ppo  # noqa: E402

try:  # the one helper since 624a07b; ridegym.agents.ppo re-exports it
    import ridegym.core.files as files
except ImportError:  # before: ridegym.agents.ppo's own
    files = ppo
atomic_write_bytes = files.atomic_write_bytes

REPO = Path(__file__).resolve().parent.parent
OLD = b"old content, complete\n" * 1000
NEW = b"new content, complete\n" * 5000
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PNG_END = b"IEND\xaeB`\x82"


def leftovers(folder: Path, keep: set[str]) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


# ---------------------------------------------------------------------------------- atomic_write_bytes
def test_ppo_re_exports_the_one_helper():
    assert ppo.atomic_write_bytes is atomic_write_bytes


def test_writes_whole_file_creates_folders_and_replaces(tmp_path):
    target = tmp_path / "a" / "b" / "result.bin"
    atomic_write_bytes(target, OLD)
    assert target.read_bytes() == OLD
    atomic_write_bytes(target, NEW)
    assert target.read_bytes() == NEW
    atomic_write_bytes(target, b"")
    assert target.read_bytes() == b""
    assert leftovers(target.parent, {"result.bin"}) == []


class _FailingFile:
    """A file object that writes the first half of the data, then fails (disk full)."""

    def __init__(self, real, exc: BaseException):
        self.real, self.exc = real, exc

    def write(self, data):
        self.real.write(data[: len(data) // 2])
        self.real.flush()
        raise self.exc

    def __getattr__(self, name):
        return getattr(self.real, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.real.close()
        return False


def _fault(monkeypatch, stage: str, exc: BaseException) -> None:
    if stage == "write":
        real_fdopen = os.fdopen
        monkeypatch.setattr(os, "fdopen", lambda fd, *a, **k: _FailingFile(real_fdopen(fd, *a, **k), exc))
    elif stage == "fsync":
        def fsync(fd):
            raise exc

        monkeypatch.setattr(os, "fsync", fsync)
    elif stage == "replace":
        def replace(src, dst):
            raise exc

        monkeypatch.setattr(os, "replace", replace)
    else:
        raise AssertionError(stage)


FAULTS = [
    ("write", OSError(errno.ENOSPC, "No space left on device")),
    ("write", KeyboardInterrupt()),
    ("fsync", OSError(errno.EIO, "Input/output error")),
    ("replace", OSError(errno.EXDEV, "Invalid cross-device link")),
    ("replace", PermissionError(errno.EACCES, "Permission denied")),
]
FAULT_IDS = ["write-ENOSPC", "write-KeyboardInterrupt", "fsync-EIO", "replace-EXDEV", "replace-EACCES"]


@pytest.mark.parametrize(("stage", "exc"), FAULTS, ids=FAULT_IDS)
def test_failure_keeps_the_old_file_and_no_temp(tmp_path, monkeypatch, stage, exc):
    target = tmp_path / "benchmark.csv"
    atomic_write_bytes(target, OLD)
    with monkeypatch.context() as m:
        _fault(m, stage, exc)
        with pytest.raises(type(exc)):
            atomic_write_bytes(target, NEW)
    assert target.read_bytes() == OLD
    assert leftovers(tmp_path, {"benchmark.csv"}) == []
    atomic_write_bytes(target, NEW)  # and the next write works
    assert target.read_bytes() == NEW


@pytest.mark.parametrize(("stage", "exc"), FAULTS, ids=FAULT_IDS)
def test_failure_on_a_new_file_leaves_nothing(tmp_path, monkeypatch, stage, exc):
    target = tmp_path / "card.json"
    with monkeypatch.context() as m:
        _fault(m, stage, exc)
        with pytest.raises(type(exc)):
            atomic_write_bytes(target, NEW)
    assert not target.exists()
    assert leftovers(tmp_path, set()) == []


def test_concurrent_writers_and_a_reader_never_see_a_partial_file(tmp_path):
    target = tmp_path / "eval.json"
    payloads = [bytes([65 + i]) * (200_000 + 10_000 * i) for i in range(4)]
    atomic_write_bytes(target, payloads[0])
    stop = threading.Event()
    seen: list[bytes] = []
    bad: list[int] = []

    def reader():
        while not stop.is_set():
            data = target.read_bytes()
            seen.append(data[:1])
            if data not in payloads:
                bad.append(len(data))

    def writer(i):
        for _ in range(25):
            atomic_write_bytes(target, payloads[i])

    threads = [threading.Thread(target=reader)] + [threading.Thread(target=writer, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads[1:]:
        t.join()
    stop.set()
    threads[0].join()
    assert not bad, f"reader saw partial files of sizes {bad[:5]}"
    assert len(seen) > 10
    assert target.read_bytes() in payloads
    assert leftovers(tmp_path, {"eval.json"}) == []


def test_writer_killed_mid_write_leaves_the_old_file_whole(tmp_path):
    """SIGKILL while the new data sits in the temp file: the target keeps its old content.

    The killed process cannot clean up, so its hidden temp file (``.<name>.*.tmp``) stays; the
    next write is unaffected.
    """
    target = tmp_path / "policy.zip"
    atomic_write_bytes(target, OLD)
    code = (
        "import os, sys, time\n"
        f"from {files.__name__} import atomic_write_bytes\n"
        "os.fsync = lambda fd: (print('writing', flush=True), time.sleep(60))\n"
        f"atomic_write_bytes({str(target)!r}, b'x' * 5_000_000)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"  # data written to the temp file, not yet renamed
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    assert target.read_bytes() == OLD
    temps = leftovers(tmp_path, {"policy.zip"})
    assert len(temps) == 1 and temps[0].startswith(".policy.zip.") and temps[0].endswith(".tmp"), temps
    atomic_write_bytes(target, NEW)
    assert target.read_bytes() == NEW


# found here before 624a07b: mkstemp's 0600 made every result file owner-only (fixed there)
def test_written_file_has_the_permissions_of_a_plain_write(tmp_path):
    umask = os.umask(0o022)
    try:
        plain = tmp_path / "plain.csv"
        plain.write_bytes(OLD)
        target = tmp_path / "atomic.csv"
        atomic_write_bytes(target, NEW)
        assert (target.stat().st_mode & 0o777) == (plain.stat().st_mode & 0o777) == 0o644
        atomic_write_bytes(plain, NEW)  # replacing a 0644 file keeps it 0644
        assert plain.stat().st_mode & 0o777 == 0o644
    finally:
        os.umask(umask)


# ---------------------------------------------------------------------------------- non-regular targets
def test_a_device_node_is_written_in_place_never_replaced(tmp_path):
    """As root, a rename over ``/dev/null`` would make it a regular file: the node must stay."""
    node = tmp_path / "null"
    try:
        os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here: {exc}")
    atomic_write_bytes(node, NEW)
    assert stat.S_ISCHR(node.stat().st_mode) and node.stat().st_rdev == os.makedev(1, 3)
    assert leftovers(tmp_path, {"null"}) == []


def test_a_fifo_is_written_as_a_stream(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    atomic_write_bytes(fifo, NEW)
    reader.join(timeout=30)
    assert got == [NEW] and stat.S_ISFIFO(fifo.stat().st_mode)
    assert leftovers(tmp_path, {"pipe"}) == []


def test_a_folder_as_target_is_refused_in_one_line(tmp_path, capsys):
    folder = tmp_path / "trace.csv"
    folder.mkdir()
    (folder / "keep.txt").write_text("keep")
    with pytest.raises(ValueError, match="trace.csv: it is a folder"):
        atomic_write_bytes(folder, NEW)
    from ridegym.cli import main

    code = main(["simulate", "step", "--physics-hz", "2000", "--trace-csv", str(folder)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "it is a folder" in err, err
    assert (folder / "keep.txt").read_text() == "keep" and leftovers(tmp_path, {"trace.csv"}) == []


def test_umask_probe_does_not_leak_to_other_threads(tmp_path, monkeypatch):
    real_umask = os.umask
    old = real_umask(0o022)
    done = []

    def umask_with_another_thread_in_the_window(mask):
        previous = real_umask(mask)
        if mask == 0 and not done:  # what another thread may do before the probe restores the umask
            done.append(True)
            (tmp_path / "other_thread_plain.csv").write_bytes(OLD)
            atomic_write_bytes(tmp_path / "other_thread_atomic.csv", OLD)
        return previous

    try:
        monkeypatch.setattr(os, "umask", umask_with_another_thread_in_the_window)
        atomic_write_bytes(tmp_path / "this_thread.csv", NEW)
        monkeypatch.setattr(os, "umask", real_umask)
        assert not done, "atomic_write must not touch the process umask"
        modes = {p.name: oct(p.stat().st_mode & 0o777) for p in tmp_path.iterdir()}
        assert set(modes.values()) == {"0o644"}, modes
    finally:
        real_umask(old)


# ---------------------------------------------------------------------------------- benchmark outputs
#: the delay configurations of a quick benchmark run (scripts/benchmark.py --quick)
ALL_DELAYS = ((0, "command"), (3, "thesis"), (3, "command"))
#: the frames written here: one delay configuration, so four figures per set (every kind of file
#: of a set, and each figure costs a fraction of a second to draw)
ONE_DELAY = ((0, "command"),)


def benchmark_frame(seed: int = 0, delays: tuple = ONE_DELAY) -> pd.DataFrame:
    """A small frame shaped like run_benchmark's: one row per (controller, delay, rate, scenario)."""
    from ridegym.agents.benchmark_runs import benchmark_suite

    from ridegym.physics.metrics import METRIC_NAMES
    from ridegym.physics.settings import delay_label

    rng = np.random.default_rng(seed)
    rows = []
    for controller in ("passive_base", "thesis_lookup_0ms"):
        for delay, model in delays:
            for family, scenario in benchmark_suite(quick=True, held_out_count=2):
                row = {"controller": controller, "policy": "", "delay": delay_label(delay, model), "delay_ms": delay,
                       "delay_model": model, "control_hz": 100, "family": family, "scenario": scenario.name}
                row |= {m: float(rng.uniform(0.5, 2.0)) for m in METRIC_NAMES}
                row["average_grip_index"] = 0.5 * (row["front_grip_index"] + row["rear_grip_index"])
                row["failure"] = ""
                row["job_time_s"] = 1.0
                rows.append(row)
    return pd.DataFrame(rows)


def expected_outputs(delays: tuple = ONE_DELAY) -> set[str]:
    """The files of a benchmark output set over ``delays`` (a 0 ms figure's name has no delay model)."""
    names = {f"{ms}ms" if ms == 0 else f"{ms}ms_{model}" for ms, model in delays}
    return {"benchmark.csv", "summary.md", "grip_vs_rise_time.png", "appendix_all_controllers.png"} | {
        f"{kind}_delay{d}.png" for kind in ("bars", "grip_vs_brake") for d in names}


def check_outputs_whole(out: Path, df: pd.DataFrame | None = None, delays: tuple = ONE_DELAY) -> None:
    names = {p.name for p in out.iterdir()} - {getattr(files, "SET_MANIFEST", "")}
    expected = expected_outputs(delays)
    assert names == expected, names ^ expected
    csv = pd.read_csv(out / "benchmark.csv", keep_default_na=False)
    if df is not None:
        assert len(csv) == len(df)
        np.testing.assert_allclose(csv["average_grip_index"], df["average_grip_index"])
    summary = (out / "summary.md").read_text()
    assert summary.startswith("# Benchmark summary") and "| controller |" in summary and summary.rstrip().endswith("-->")
    for png in out.glob("*.png"):
        data = png.read_bytes()
        assert data.startswith(PNG_MAGIC) and data.endswith(PNG_END), png.name


def patch_writer(monkeypatch, fn) -> None:
    """Put ``fn`` in place of atomic_write_bytes wherever ridegym.agents.benchmark may look it up."""
    import ridegym.agents.benchmark as benchmark

    for module in {benchmark, ppo, files}:
        if hasattr(module, "atomic_write_bytes"):
            monkeypatch.setattr(module, "atomic_write_bytes", fn)


@pytest.fixture(scope="module")
def old_set(tmp_path_factory) -> tuple[Path, pd.DataFrame, list[str]]:
    """One whole benchmark output set of ``benchmark_frame(0)``, written through a recording
    atomic_write_bytes: (folder, frame, names written). Drawing its eight figures takes seconds,
    so the module writes it once; a test that needs an old set on disk copies the folder."""
    from ridegym.agents.benchmark import write_outputs
    from ridegym.agents.benchmark_runs import BenchmarkConfig

    written: list[str] = []
    real = atomic_write_bytes

    def recording(path, data):
        written.append(Path(path).name)
        real(path, data)

    df = benchmark_frame(0)
    out = tmp_path_factory.mktemp("benchmark_set") / "results"
    with pytest.MonkeyPatch.context() as m:
        patch_writer(m, recording)
        write_outputs(df, BenchmarkConfig(out_dir=str(out)), 12.3)
    return out, df, written


def test_write_outputs_writes_every_file_through_atomic_write(old_set):
    out, df, written = old_set
    check_outputs_whole(out, df)
    assert sorted(written) == sorted(expected_outputs())  # each file written once, all through it


@pytest.mark.parametrize("fail_at", [1, 2, 4])
def test_write_outputs_interrupted_leaves_each_file_old_or_new(tmp_path, monkeypatch, old_set, fail_at):
    """A second benchmark write that dies at its n-th file: the folder keeps the whole old set
    (the new set is written beside it and moved in only when complete). The old set is the
    module's, copied."""
    from ridegym.agents.benchmark import write_outputs
    from ridegym.agents.benchmark_runs import BenchmarkConfig

    out = tmp_path / "results"
    shutil.copytree(old_set[0], out)
    old_df, new_df = old_set[1], benchmark_frame(1)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    calls = []
    real = atomic_write_bytes

    def dying(path, data):
        calls.append(path)
        if len(calls) == fail_at:
            # the fault strikes inside the write itself, half the bytes on disk
            with monkeypatch.context() as m:
                _fault(m, "write", OSError(errno.ENOSPC, "No space left on device"))
                real(path, data)
        real(path, data)

    patch_writer(monkeypatch, dying)
    with pytest.raises(OSError, match="No space left"):
        write_outputs(new_df, BenchmarkConfig(out_dir=str(out)), 2.0)
    assert len(calls) == fail_at  # it died where it was meant to, not earlier
    check_outputs_whole(out)
    after = {p.name: p.read_bytes() for p in out.iterdir()}
    assert after == before  # every file of the old set, none of the new
    assert [p.name for p in out.parent.iterdir() if p.name.startswith(".")] == []  # no temp folder left
    csv = pd.read_csv(out / "benchmark.csv", keep_default_na=False)
    np.testing.assert_allclose(csv["average_grip_index"], old_df["average_grip_index"])


@pytest.mark.slow
def test_benchmark_script_quick_run_writes_whole_files(tmp_path):
    out = tmp_path / "results"
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, "scripts/benchmark.py", "--quick", "--controllers", "passive_base", "thesis_lookup_0ms",
         "--workers", "1", "--out-dir", str(out)],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    check_outputs_whole(out, delays=ALL_DELAYS)
    csv = pd.read_csv(out / "benchmark.csv", keep_default_na=False)
    assert set(csv["controller"]) == {"passive_base", "thesis_lookup_0ms"}
    assert set(csv["delay_ms"]) == {0, 3} and set(csv["delay"]) == {"0 ms", "3 ms thesis", "3 ms command"}
    assert np.all(np.isfinite(csv["average_grip_index"]))
