"""Result files written whole or not at all: a temp file in the same folder, then a rename.

:func:`output_set` does the same for a folder of files: the set is written into a fresh hidden
sibling folder and renamed into place as a whole, so a reader sees the old set or the new one.
"""

from __future__ import annotations

import errno
import os
import secrets
import shutil
import stat
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "check_writable", "output_set"]


def _create_temp_beside(path: Path) -> tuple[int, str]:
    """Create a new hidden temp file beside ``path`` with mode 0o666 less the umask (applied by
    the system, so the umask is never read or changed here)."""
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), str(tmp)
        except FileExistsError:
            continue
    raise FileExistsError(f"could not create a temp file beside {path}")


def atomic_write(path: str | Path, write: Callable[[BinaryIO], object]) -> None:
    """Call ``write(binary_file)`` on a temp file beside ``path``, then rename it over ``path``.

    A crash or an exception leaves the old file (or none) and no temp file; the new file gets
    the usual permissions (``0o666`` less the umask).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _create_temp_beside(path)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all."""
    atomic_write(path, lambda f: f.write(data))


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` whole or not at all."""
    atomic_write_bytes(path, text.encode("utf-8"))


def check_writable(folder: str | Path) -> Path:
    """Make sure files can be created in ``folder`` (created if missing) before work starts.

    :raises ValueError: naming the folder when it cannot be created or written.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = _create_temp_beside(folder / ".write_check")
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise ValueError(f"output folder {folder} is not writable: {exc}") from exc
    return folder


def _replace_folder(new: Path, final: Path) -> None:
    """Rename ``new`` to ``final``; an existing ``final`` is renamed aside first and removed after.

    Each rename is atomic, so ``final`` is at every moment absent, the old set or the new set; a
    concurrent writer's set is replaced whole (the last rename wins).
    """
    while True:
        try:
            os.rename(new, final)  # succeeds when final is absent (or an empty folder)
            return
        except OSError as exc:
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
        aside = final.parent / f".{final.name}.old.{secrets.token_hex(6)}"
        try:
            os.rename(final, aside)
        except FileNotFoundError:
            continue  # another writer moved it aside first: try again
        shutil.rmtree(aside, ignore_errors=True)


@contextmanager
def output_set(final_dir: str | Path) -> Iterator[Path]:
    """Write a whole set of output files: ``with output_set(out) as tmp: ...write into tmp...``.

    The files go into a fresh hidden folder beside ``final_dir`` (created on entry, so an
    unwritable parent fails before any file is made); on a normal exit it replaces ``final_dir``
    as a whole; on an exception it is removed and ``final_dir`` keeps its old set. Anything else
    in ``final_dir`` is replaced too: the folder belongs to the run that writes it.

    :raises ValueError: when ``final_dir`` is a file or its parent is not writable.
    """
    final = Path(final_dir)
    try:  # one stat: a concurrent writer may move the folder aside between two checks
        is_file = not stat.S_ISDIR(final.stat().st_mode)
    except (FileNotFoundError, NotADirectoryError):  # absent, or under a file (check_writable says so)
        is_file = False
    if is_file:
        raise ValueError(f"output folder {final} is a file")
    check_writable(final.parent if str(final.parent) else Path("."))
    tmp = None
    for _ in range(100):
        candidate = final.parent / f".{final.name}.{secrets.token_hex(6)}.tmp"
        try:
            candidate.mkdir()
        except FileExistsError:
            continue
        tmp = candidate
        break
    if tmp is None:
        raise FileExistsError(f"could not create a temp folder beside {final}")
    try:
        yield tmp
        _replace_folder(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
