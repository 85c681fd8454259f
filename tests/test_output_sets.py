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

from ridegym.core.files import SET_MANIFEST, check_output_folder, check_writable, output_set

REPO = Path(__file__).resolve().parent.parent
NAMES = [f"part{i}.json" for i in range(6)]


def _write_set(final: Path, run_id: str) -> None:
    with output_set(final) as tmp:
        for name in NAMES:
            (tmp / name).write_text(json.dumps({"run": run_id, "pad": "x" * 20_000}))


def _names(final: Path) -> list[str]:
    """The set's files, less its manifest."""
    return sorted(p.name for p in final.iterdir() if p.name != SET_MANIFEST)


def test_new_set_replaces_the_old_as_a_whole(tmp_path: Path):
    final = tmp_path / "results"
    _write_set(final, "a")
    with output_set(final) as tmp:
        (tmp / "only_in_a.json").write_text("{}")
    _write_set(final, "b")
    assert _names(final) == NAMES  # the old set's extra file (listed in its manifest) went with it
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
        names = [n for n in os.listdir(fd) if n != SET_MANIFEST]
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


@pytest.mark.slow  # two writer processes, about 10 s; the race it found: test_a_set_replaced_while_it_is_checked_...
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
        for p in procs:  # a failed writer leaves the other running: end and reap it here
            if p.poll() is None:
                p.kill()
            p.wait()
    mixed = [ids for ids in seen if len(ids) != 1]
    assert seen and not mixed, mixed[:3]
    assert _names(final) == NAMES
    final_ids = {json.loads((final / n).read_text())["run"] for n in NAMES}
    assert len(final_ids) == 1 and final_ids <= {"a39", "b39"}
    assert [p.name for p in tmp_path.iterdir()] == ["results"]


# ----------------------------------------------------------------------------- others' files
def test_a_folder_holding_another_file_is_refused_and_kept(tmp_path: Path):
    final = tmp_path / "results"
    final.mkdir()
    (final / "thesis.tex").write_text("keep")
    ran = []
    with pytest.raises(ValueError, match=r"results holds thesis\.tex, which ridegym did not write"):
        with output_set(final):
            ran.append(True)
    assert ran == []  # refused before the work
    _write_set(tmp_path / "empty", "a")  # an empty folder (or none) is fine; a set is replaced
    _write_set(tmp_path / "empty", "b")
    (tmp_path / "empty" / "sub").mkdir()
    (tmp_path / "empty" / "sub" / "notes.txt").write_text("keep")
    with pytest.raises(ValueError, match=r"holds sub/notes\.txt"):
        _write_set(tmp_path / "empty", "c")
    assert (final / "thesis.tex").read_text() == "keep" and (tmp_path / "empty" / "sub" / "notes.txt").is_file()
    assert {json.loads((tmp_path / "empty" / n).read_text())["run"] for n in NAMES} == {"b"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "results"]  # no temp folder left


def test_a_file_added_during_the_work_is_refused_at_the_replace(tmp_path: Path):
    final = tmp_path / "results"
    _write_set(final, "old")
    with pytest.raises(ValueError, match="did not write"):
        with output_set(final) as tmp:
            (tmp / NAMES[0]).write_text(json.dumps({"run": "new"}))
            (final / "draft.md").write_text("written by hand meanwhile")
    assert (final / "draft.md").is_file()
    assert {json.loads((final / n).read_text())["run"] for n in NAMES} == {"old"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


def test_a_set_replaced_while_it_is_checked_is_looked_at_again(tmp_path: Path):
    """Another writer swaps its set in between reading the old set's index and listing the folder:
    the listing is of the new set, so the check looks again instead of refusing the new manifest."""
    final = tmp_path / "results"
    _write_set(final, "a")
    _write_set(tmp_path / "incoming", "b")
    swaps = []

    def index_then_swap(folder: Path) -> set[str]:
        listed = {SET_MANIFEST, *json.loads((folder / SET_MANIFEST).read_text())["files"]}
        if not swaps:  # the first look: the old set leaves and the other writer's set arrives
            os.rename(final, tmp_path / "aside")
            os.rename(tmp_path / "incoming", final)
            (final / "extra_of_b.json").write_text("{}")  # b's own file, unknown to a's index
            manifest = json.loads((final / SET_MANIFEST).read_text())
            (final / SET_MANIFEST).write_text(json.dumps({**manifest, "files": [*manifest["files"], "extra_of_b.json"]}))
            swaps.append(True)
            return {n for n in listed if n != SET_MANIFEST}  # as read from a set moved away mid-read
        return listed

    check_output_folder(final, index_then_swap)  # no error: the second look reads b's own index
    assert swaps == [True]
    (final / "stray.txt").write_text("by hand")
    with pytest.raises(ValueError, match="holds stray.txt"):  # a stable folder is still refused
        check_output_folder(final, index_then_swap)


def test_a_set_inside_a_set_is_kept(tmp_path: Path):
    """``results/benchmark/quick`` inside ``results/benchmark``: writing the outer set keeps the inner."""
    outer = tmp_path / "benchmark"
    _write_set(outer / "quick", "q")
    _write_set(outer, "full1")
    _write_set(outer, "full2")
    assert {json.loads((outer / "quick" / n).read_text())["run"] for n in NAMES} == {"q"}
    assert {json.loads((outer / n).read_text())["run"] for n in NAMES} == {"full2"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["benchmark"]


def test_a_listed_name_never_reaches_outside_the_old_set(tmp_path: Path):
    """A forged manifest listing ``../victim.txt`` or a path through a symlink removes neither."""
    victim, elsewhere = tmp_path / "victim.txt", tmp_path / "elsewhere"
    victim.write_text("keep")
    elsewhere.mkdir()
    (elsewhere / "x.txt").write_text("keep")
    final = tmp_path / "results"
    _write_set(final, "a")
    (final / "link").symlink_to(elsewhere)
    manifest = json.loads((final / SET_MANIFEST).read_text())
    manifest["files"] += ["../victim.txt", str(victim), "link", "link/x.txt"]
    (final / SET_MANIFEST).write_text(json.dumps(manifest))
    _write_set(final, "b")
    assert victim.read_text() == "keep" and (elsewhere / "x.txt").read_text() == "keep"
    assert not (final / "link").exists()  # the listed symlink itself went (its target stayed)


def test_benchmark_refuses_an_out_dir_holding_another_file(tmp_path: Path, capsys):
    from ridegym.cli import main

    out = tmp_path / "x"
    out.mkdir()
    (out / "thesis.tex").write_text("keep")
    code = main(["benchmark", "--quick", "--controllers", "passive_base", "--delays-ms", "0", "--workers", "1",
                 "--backend", "serial", "--out-dir", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "thesis.tex" in err and str(out) in err, err
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"] and (out / "thesis.tex").read_text() == "keep"


def test_write_policy_folder_keeps_another_file(tmp_path: Path):
    from ridegym.controllers.policy_format import read_policy_folder, write_policy_folder

    shipped = read_policy_folder(REPO / "agents" / "policies" / "ppo_delay3ms_command_seed0")
    dst = tmp_path / "policy"
    write_policy_folder(dst, shipped.card, shipped.weights, shipped.normalisation)
    write_policy_folder(dst, shipped.card, shipped.weights, shipped.normalisation)  # a policy replaces a policy
    assert SET_MANIFEST not in {p.name for p in dst.iterdir()}  # the card lists the files
    read_policy_folder(dst)
    (dst / "notes.txt").write_text("keep")
    with pytest.raises(ValueError, match=r"holds notes\.txt"):
        write_policy_folder(dst, shipped.card, shipped.weights, shipped.normalisation)
    assert (dst / "notes.txt").read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy"]
