"""Result files written whole or not at all: a temp file in the same folder, then a rename.

:func:`output_set` does the same for a folder of files: the set is written into a fresh hidden
sibling folder and renamed into place as a whole, so a reader sees the old set or the new one.
A set lists what it wrote (:data:`SET_MANIFEST`), and a folder holding anything else is refused:
ridegym never removes a file it did not write. A target that is not a regular file (``/dev/null``,
a FIFO) is written to in place, never replaced; a folder as a file's target is refused.
:func:`load_json_bounded` and :func:`load_yaml_bounded` read a user's file with its size and
nesting capped (and YAML aliases refused: a few hundred bytes of nested aliases expand to gigabytes).
"""

from __future__ import annotations

import errno
import json
import os
import secrets
import shutil
import stat
import sys
from collections.abc import Callable, Collection, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO

__all__ = ["SET_MANIFEST", "atomic_write", "atomic_write_bytes", "atomic_write_text", "check_output_folder",
           "check_writable", "load_json_bounded", "load_yaml_bounded", "output_set", "parse_json_bounded",
           "read_capped"]

SET_MANIFEST = ".ridegym-files.json"
"""The file :func:`output_set` writes into each set: every entry of the set, relative to it."""

JSON_MAX_DEPTH = 32
"""Default nesting cap of a user's JSON file (ridegym's own files nest 4 deep at most)."""

JSON_MAX_BYTES = 64 << 20
"""Default size cap of a user's JSON file [bytes]."""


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


def _stream_target(path: Path) -> bool:
    """True when ``path`` is a character device or a FIFO (written in place, as a stream).

    :raises ValueError: when ``path`` exists and is neither a regular file nor such a stream
        (a folder, a socket, a block device): renaming over it would destroy it.
    """
    try:
        mode = os.stat(path).st_mode  # follows a symlink: the file it names decides
    except (FileNotFoundError, NotADirectoryError):
        return False
    if stat.S_ISREG(mode):
        return False
    if stat.S_ISCHR(mode) or stat.S_ISFIFO(mode):
        return True
    kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file"
    raise ValueError(f"cannot write {path}: it is {kind}")


def atomic_write(path: str | Path, write: Callable[[BinaryIO], object]) -> None:
    """Call ``write(binary_file)`` on a temp file beside ``path``, then rename it over ``path``.

    A crash or an exception leaves the old file (or none) and no temp file; the new file gets
    the usual permissions (``0o666`` less the umask). A character device or FIFO at ``path``
    (``/dev/null``, a pipe) is opened and written in place instead: it is never replaced.

    :raises ValueError: when ``path`` is a folder or another kind of non-regular file.
    """
    path = Path(path)
    if _stream_target(path):
        with open(path, "wb", buffering=0) as stream:
            write(stream)  # an unbuffered binary file: still a BinaryIO
        return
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


# ----------------------------------------------------------------------------- bounded JSON

def _depth(obj: Any) -> int:
    """Nesting depth of parsed JSON (a scalar 0, ``[]`` 1), without recursion."""
    deepest, stack = 0, [(obj, 0)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, (list, dict)):
            level += 1
            deepest = max(deepest, level)
            stack.extend((child, level) for child in (item.values() if isinstance(item, dict) else item))
    return deepest


def parse_json_bounded(data: bytes | str, where: str | Path, *, max_depth: int = JSON_MAX_DEPTH) -> Any:
    """``json.loads(data)``, refusing nesting deeper than ``max_depth``.

    :raises ValueError: one line naming ``where``, for invalid JSON or too deep a nesting.
    """
    try:
        obj = json.loads(data)
    except RecursionError:
        raise ValueError(f"{where}: JSON nested deeper than {max_depth} levels: refused") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{where} is not valid JSON: {exc}") from exc
    if _depth(obj) > max_depth:
        raise ValueError(f"{where}: JSON nested deeper than {max_depth} levels: refused")
    return obj


def read_capped(path: str | Path, max_bytes: int, *, follow_links: bool = True) -> bytes:
    """The bytes of a user's regular file, read once and at most ``max_bytes`` of them (the one
    capped reader: the JSON / YAML loaders, the CSV reader and the policy folders use it).

    A FIFO or device is refused without blocking on it; ``follow_links=False`` refuses a symbolic
    link too (a policy folder's files must be its own).

    :raises ValueError: one line naming the file (a link, unreadable, not a regular file, or over
        the cap, with the cap).
    """
    path = Path(path)
    if not follow_links and path.is_symlink():
        raise ValueError(f"{path} is a symbolic link: refused")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | (0 if follow_links else getattr(os, "O_NOFOLLOW", 0))
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise ValueError(f"{path} cannot be read ({exc.strerror or exc}): refused") from exc
    with os.fdopen(fd, "rb") as f:
        info = os.fstat(f.fileno())
        if not stat.S_ISREG(info.st_mode):
            raise ValueError(f"{path} is not a regular file: refused")
        size = info.st_size
        data = f.read(max_bytes + 1) if size <= max_bytes else b""
    if size > max_bytes or len(data) > max_bytes:  # too large, or grew while being read
        raise ValueError(f"{path} is {max(size, len(data))} bytes, over the cap of {max_bytes} bytes: refused")
    return data


def load_json_bounded(path: str | Path, *, max_bytes: int = JSON_MAX_BYTES, max_depth: int = JSON_MAX_DEPTH) -> Any:
    """Read a user's JSON file, refusing one over ``max_bytes`` or nested deeper than ``max_depth``.

    :raises ValueError: one line naming the file (too big, too deep, invalid, unreadable).
    """
    path = Path(path)
    data = read_capped(path, max_bytes)
    return parse_json_bounded(data, path, max_depth=max_depth)


def load_yaml_bounded(path: str | Path, *, max_bytes: int = JSON_MAX_BYTES, max_depth: int = JSON_MAX_DEPTH) -> Any:
    """``yaml.safe_load`` of a user's file, refusing aliases and anchors, nesting deeper than
    ``max_depth``, files over ``max_bytes`` and a key given twice in one mapping (where YAML
    would let the last one win silently).

    Aliases are refused while the document is composed, before anything expands, so a "billion
    laughs" file costs its own size; the depth cap also keeps the composer's recursion small.

    :raises ValueError: one line naming the file (too big, an alias, too deep, not YAML).
    """
    import yaml

    path = Path(path)
    data = read_capped(path, max_bytes)

    class BoundedLoader(yaml.SafeLoader):
        depth = 0

        def compose_node(self, parent: Any, index: Any) -> Any:
            event = self.peek_event()
            if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
                mark = event.start_mark
                raise ValueError(f"{path}: YAML anchors and aliases (&name, *name) are refused "
                                 f"(line {mark.line + 1})")
            self.depth += 1
            if self.depth > max_depth:
                raise ValueError(f"{path}: YAML nested deeper than {max_depth} levels: refused "
                                 f"(line {event.start_mark.line + 1})")
            try:
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1

        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    hash(key)
                except TypeError:
                    continue  # SafeLoader refuses an unhashable key itself
                if key in seen:
                    raise ValueError(f"{path}: key {key!r} appears twice in one mapping (line {seen[key]} and "
                                     f"line {key_node.start_mark.line + 1}): refused")
                seen[key] = key_node.start_mark.line + 1
            return super().construct_mapping(node, deep=deep)

    try:
        text = data.decode("utf-8")
        return yaml.load(text, Loader=BoundedLoader)  # noqa: S506  # a SafeLoader, with limits
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} is not readable YAML: {' '.join(str(exc).split())}") from exc


# ----------------------------------------------------------------------------- output sets

Index = Callable[[Path], Collection[str]]
"""``index(folder)``: the entries (relative POSIX paths) ridegym wrote in an existing set."""


def _manifest_index(folder: Path) -> set[str]:
    """The entries :data:`SET_MANIFEST` lists, and itself; none when it is absent or unreadable."""
    try:
        data = load_json_bounded(folder / SET_MANIFEST, max_bytes=16 << 20, max_depth=4)
        names = {str(name) for name in data["files"]}
    except (ValueError, KeyError, TypeError):
        return set()
    return names | {SET_MANIFEST}


def _is_nested_set(entry: Path) -> bool:
    return entry.is_dir() and not entry.is_symlink() and (entry / SET_MANIFEST).is_file()


def check_output_folder(final_dir: str | Path, index: Index | None = None) -> None:
    """Refuse to replace ``final_dir`` when it holds an entry ridegym did not write there.

    Allowed in it: the entries its set lists (``index``, by default :data:`SET_MANIFEST`), empty
    folders, and other output sets directly inside it (``results/benchmark/quick``: moved over to
    the new set). An absent folder is fine.

    :raises ValueError: naming the folder and one foreign entry, or when ``final_dir`` is a file.
    """
    final = Path(final_dir)
    for _ in range(100):
        try:  # one stat: a concurrent writer may move the folder aside between two checks
            before = final.stat()
        except (FileNotFoundError, NotADirectoryError):  # absent, or under a file (check_writable says so)
            return
        if not stat.S_ISDIR(before.st_mode):
            raise ValueError(f"output folder {final} is a file")
        foreign = _first_foreign_entry(final, set((index or _manifest_index)(final)))
        if foreign is None:
            return
        try:
            after = final.stat()
        except FileNotFoundError:
            continue  # moved aside meanwhile: the index and the listing may be of two sets
        if _same_folder(before, after):
            raise ValueError(f"output folder {final} holds {foreign}, which ridegym did not write: refused "
                             "(move it away or choose another folder)")
        # replaced by a concurrent writer's set between reading its index and listing it: look again
    raise RuntimeError(f"output folder {final} kept being replaced while it was checked")


def _same_folder(a: os.stat_result, b: os.stat_result) -> bool:
    """Whether two stats are of one folder that was not renamed or replaced in between."""
    return (a.st_dev, a.st_ino, a.st_ctime_ns) == (b.st_dev, b.st_ino, b.st_ctime_ns)


def _first_foreign_entry(final: Path, listed: set[str]) -> str | None:
    """The first file under ``final`` that is neither listed, in another set, nor an empty folder."""
    stack = [""]
    while stack:
        rel = stack.pop()
        try:
            children = sorted(os.scandir(final / rel), key=lambda e: e.name)
        except FileNotFoundError:
            continue  # moved aside by a concurrent writer meanwhile
        for child in children:
            name = f"{rel}/{child.name}" if rel else child.name
            folder = child.is_dir(follow_symlinks=False)
            if name in listed:
                if folder:
                    stack.append(name)
            elif folder and not rel and _is_nested_set(Path(child.path)):
                continue  # another set, kept
            elif folder:
                stack.append(name)  # empty folders are fine (nothing to lose); name a file in it
            else:
                return name
    return None


def _write_manifest(folder: Path) -> None:
    """List every entry of the finished set ``folder`` in its :data:`SET_MANIFEST`."""
    names = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))
    data = json.dumps({"written_by": "ridegym", "files": names}, indent=1).encode()
    with open(folder / SET_MANIFEST, "xb") as f:  # the set's folder is fresh: no temp file needed
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _is_empty_dir(path: str | Path) -> bool:
    with os.scandir(path) as it:
        return next(it, None) is None


def _dispose(aside: Path, final: Path, index: Index | None) -> None:
    """Remove what the old set ``aside`` listed; move other sets in it back under ``final``.

    Only entries found by walking ``aside`` (never through a symlink) and listed are removed, so a
    listed name cannot reach outside it. Anything else (written into the old folder while it was
    being replaced) stays, and so does ``aside`` then, with a note on stderr.
    """
    listed = set((index or _manifest_index)(aside))
    doomed: list[Path] = []
    nested: list[Path] = []
    for root, dirs, names in os.walk(aside):  # top-down; symlinked folders are not entered
        base = Path(root).relative_to(aside)
        if root == str(aside):
            nested = [Path(root, d) for d in dirs if f"{d}" not in listed and _is_nested_set(Path(root, d))]
            dirs[:] = [d for d in dirs if Path(root, d) not in nested]
        doomed += [Path(root, n) for n in [*names, *dirs] if (base / n).as_posix() in listed]
    for entry in reversed(doomed):  # children before their folder
        try:
            if entry.is_dir() and not entry.is_symlink():
                entry.rmdir()  # only if empty: an unlisted file inside keeps it
            else:
                entry.unlink()
        except OSError:
            pass
    for child in nested:
        try:
            os.rename(child, final / child.name)  # fails (kept aside) if the new set has the name
        except OSError:
            pass
    for root, dirs, _ in os.walk(aside, topdown=False):  # folders left empty: nothing to lose
        for d in dirs:
            if not Path(root, d).is_symlink() and _is_empty_dir(Path(root, d)):
                Path(root, d).rmdir()
    try:
        aside.rmdir()
    except FileNotFoundError:
        pass
    except OSError:
        print(f"ridegym: what ridegym did not write in the old {final} is kept in {aside}", file=sys.stderr)


def _replace_folder(new: Path, final: Path, index: Index | None = None) -> None:
    """Rename ``new`` to ``final``; an existing ``final`` is checked, renamed aside first and its
    listed entries removed after (:func:`_dispose`).

    Each rename is atomic, so ``final`` is at every moment absent, the old set or the new set; a
    concurrent writer's set is replaced whole (the last rename wins).
    """
    asides: list[Path] = []
    try:
        while True:
            try:
                os.rename(new, final)  # succeeds when final is absent (or an empty folder)
                return
            except OSError as exc:
                if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                    raise
            check_output_folder(final, index)  # refused before anything moves
            aside = final.parent / f".{final.name}.old.{secrets.token_hex(6)}"
            try:
                os.rename(final, aside)
            except FileNotFoundError:
                continue  # another writer moved it aside first: try again
            asides.append(aside)
    finally:
        for aside in asides:
            _dispose(aside, final, index)


@contextmanager
def output_set(final_dir: str | Path, *, index: Index | None = None) -> Iterator[Path]:
    """Write a whole set of output files: ``with output_set(out) as tmp: ...write into tmp...``.

    The files go into a fresh hidden folder beside ``final_dir`` (created on entry, so an
    unwritable parent fails before any file is made); on a normal exit it gets its
    :data:`SET_MANIFEST` and replaces ``final_dir`` as a whole; on an exception it is removed and
    ``final_dir`` keeps its old set. ``final_dir`` may hold only what an earlier set wrote there
    (:func:`check_output_folder`, on entry and again before the replace).

    :param index: for a set that lists its own files (a policy folder's card): returns the entries
        ridegym wrote in an existing folder; no :data:`SET_MANIFEST` is written then.
    :raises ValueError: when ``final_dir`` is a file, holds a file ridegym did not write, or its
        parent is not writable.
    """
    final = Path(final_dir)
    check_output_folder(final, index)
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
        if index is None:
            _write_manifest(tmp)
        _replace_folder(tmp, final, index)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
