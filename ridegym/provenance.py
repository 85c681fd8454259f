"""Where a generated document came from: the commit and a digest of the inputs it depends on.

A generated doc (``docs/RESULTS.md``, ``docs/REPRODUCTION.md``, ``docs/validation_table.md``,
``docs/ppo_training.md``) carries one line written by :func:`provenance_line`; the test
``tests/test_docs_fresh.py`` recomputes :func:`inputs_digest` and fails when they differ, i.e. when
the physics, the controllers or the tables changed after the doc was made.
"""

from __future__ import annotations

import hashlib
import re
import subprocess
from pathlib import Path

__all__ = ["DIGEST_INPUTS", "SOURCE_ROOT", "git_commit", "inputs_digest", "provenance_line", "recorded_digest"]

SOURCE_ROOT = Path(__file__).resolve().parent.parent
"""The folder holding ``ridegym/``, ``agents/`` and ``lookup_tables/`` (a checkout or site-packages)."""

DIGEST_INPUTS: tuple[str, ...] = (
    "ridegym/dynamics.py",
    "ridegym/laws.py",
    "ridegym/features.py",
    "ridegym/params.py",
    "ridegym/roads.py",
    "ridegym/scenarios.py",
    "ridegym/episodes.py",
    "ridegym/engine.py",
    "ridegym/metrics.py",
    "ridegym/settings.py",
    "ridegym/actions.py",
    "ridegym/comfort.py",
    "ridegym/evaluation.py",
    "ridegym/suite_files/*.yaml",
    "agents/passive.py",
    "agents/lookup.py",
    "agents/semi_active.py",
    "agents/registry.py",
    "agents/ppo.py",
    "agents/policies/*/*",
    "agents/policies/ablation/*/*/*",
    "agents/gains/*.json",
    "lookup_tables/*.csv",
)
"""Glob patterns (relative to :data:`SOURCE_ROOT`) of every input a generated result depends on."""

_LINE_RE = re.compile(r"<!-- provenance: commit (\S+), inputs sha256 ([0-9a-f]{64}) -->")


def _input_files(root: Path) -> list[Path]:
    files: set[Path] = set()
    for pattern in DIGEST_INPUTS:
        files.update(p for p in root.glob(pattern) if p.is_file() and not p.name.endswith((".tmp", ".pyc")))
    return sorted(files, key=lambda p: p.relative_to(root).as_posix())


def inputs_digest(root: str | Path = SOURCE_ROOT) -> str:
    """SHA-256 over the relative path and bytes of every file matching :data:`DIGEST_INPUTS`."""
    root = Path(root)
    h = hashlib.sha256()
    for path in _input_files(root):
        h.update(path.relative_to(root).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


def git_commit(root: str | Path = SOURCE_ROOT) -> str:
    """``git rev-parse HEAD`` of ``root`` (``-dirty`` with local changes), or ``unknown`` outside a checkout."""
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                                check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("-dirty" if dirty else "")


def provenance_line(root: str | Path = SOURCE_ROOT) -> str:
    """The Markdown comment a generated doc carries: commit and inputs digest."""
    return f"<!-- provenance: commit {git_commit(root)}, inputs sha256 {inputs_digest(root)} -->"


def recorded_digest(text: str) -> str | None:
    """The inputs digest recorded in a generated doc's text, or None when it records none."""
    match = _LINE_RE.search(text)
    return match.group(2) if match else None
