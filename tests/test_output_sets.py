"""Whole output sets: a run writes into a fresh sibling folder and moves it into place as a whole.

Two concurrent writers into one folder never leave a mixed set (checked by a reader that reads
each set through one directory handle, and at the end); an exception keeps the old set; an
unwritable destination fails before the work.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from ridegym.files import check_writable, output_set

REPO = Path(__file__).resolve().parent.parent
NAMES = [f"part{i}.json" for i in range(6)]


def _write_set(final: Path, run_id: str) -> None:
    with output_set(final) as tmp:
        for name in NAMES:
            (tmp / name).write_text(json.dumps({"run": run_id, "pad": "x" * 20_000}))


def test_new_set_replaces_the_old_as_a_whole(tmp_path: Path):
    final = tmp_path / "results"
    _write_set(final, "a")
    (final / "stale.txt").write_text("from an older run")
    _write_set(final, "b")
    assert sorted(p.name for p in final.iterdir()) == NAMES  # the old set's extra file went with it
    assert {json.loads((final / n).read_text())["run"] for n in NAMES} == {"b"}
    assert [p.name for p in tmp_path.iterdir()] == ["results"]  # no temp or aside folder left


def test_an_exception_keeps_the_old_set(tmp_path: Path):
    final = tmp_path / "results"
    _write_set(final, "old")
    with pytest.raises(RuntimeError):
        with output_set(final) as tmp:
            (tmp / NAMES[0]).write_text("half")
            raise RuntimeError("disk full")
    assert {json.loads((final / n).read_text())["run"] for n in NAMES} == {"old"}
    assert [p.name for p in tmp_path.iterdir()] == ["results"]


def test_unwritable_destination_fails_before_the_work(tmp_path: Path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    ran = []
    with pytest.raises(ValueError, match="not writable"):
        with output_set(blocker / "results"):
            ran.append(True)
    assert ran == []
    with pytest.raises(ValueError, match="is a file"):
        with output_set(blocker):
            ran.append(True)
    with pytest.raises(ValueError, match="not writable"):
        check_writable(blocker / "sub")
    assert check_writable(tmp_path / "new" / "deep").is_dir()


WRITER = """
import sys
from pathlib import Path
sys.path.insert(0, {tests!r})
from test_output_sets import _write_set
final, tag = Path(sys.argv[1]), sys.argv[2]
for k in range(int(sys.argv[3])):
    _write_set(final, f"{{tag}}{{k}}")
"""


def _snapshot(final: Path) -> set[str] | None:
    """Run ids of every file, read through one handle on the folder (None if it vanished mid-read)."""
    try:
        fd = os.open(final, os.O_RDONLY | os.O_DIRECTORY)
    except FileNotFoundError:
        return None
    try:
        ids = set()
        names = os.listdir(fd)
        for name in names:
            with open(os.open(name, os.O_RDONLY, dir_fd=fd)) as f:
                ids.add(json.loads(f.read())["run"])
        if sorted(names) != NAMES:
            return {"<incomplete>"}
        return ids
    except (FileNotFoundError, json.JSONDecodeError):
        return None  # the folder was replaced and removed while being read: not a set anyone sees
    finally:
        os.close(fd)


def test_two_concurrent_runs_never_leave_a_mixed_set(tmp_path: Path):
    final = tmp_path / "results"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    code = WRITER.format(tests=str(REPO / "tests"))
    procs = [subprocess.Popen([sys.executable, "-c", code, str(final), tag, "40"], env=env) for tag in ("a", "b")]
    seen: list[set[str]] = []
    stop = threading.Event()

    def read() -> None:
        while not stop.is_set():
            ids = _snapshot(final)
            if ids is not None:
                seen.append(ids)

    reader = threading.Thread(target=read)
    reader.start()
    try:
        for p in procs:
            assert p.wait(timeout=300) == 0
    finally:
        stop.set()
        reader.join()
        for p in procs:
            if p.poll() is None:
                p.kill()
    mixed = [ids for ids in seen if len(ids) != 1]
    assert seen and not mixed, mixed[:3]
    assert sorted(p.name for p in final.iterdir()) == NAMES
    final_ids = {json.loads((final / n).read_text())["run"] for n in NAMES}
    assert len(final_ids) == 1 and final_ids <= {"a39", "b39"}
    assert [p.name for p in tmp_path.iterdir()] == ["results"]
