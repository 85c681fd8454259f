"""Where a generated document came from: the commit and a digest of what it reports from.

A generated doc (``docs/RESULTS.md``, ``docs/REPRODUCTION.md``, ``docs/validation_table.md``,
``docs/ppo_training.md``, ``docs/ABLATION.md``) carries one line written by
:func:`provenance_line`. Its digest covers what the numbers of the doc depend on, not the bytes of
the code: the data files (tables, gains, suites, policy folders), the default settings and
parameter presets, and the stored behaviour probe (``docs/behaviour_probe.json``, the metrics of
every controller on a few short scenarios: :mod:`ridegym.agents.behaviour_probe`). A comment or a
refactoring changes none of them; a change of the physics, a controller or the scoring moves the
probe. ``tests/test_docs_fresh.py`` checks both: each doc's digest against :func:`inputs_digest`,
and the stored probe against a new run of it.
"""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
from pathlib import Path

__all__ = ["DIGEST_INPUTS", "SOURCE_ROOT", "git_commit", "inputs_digest", "provenance_line", "recorded_digest"]

SOURCE_ROOT = Path(__file__).resolve().parent.parent
"""The folder holding ``ridegym/``, ``agents/`` and ``lookup_tables/`` (a checkout or site-packages)."""

DIGEST_INPUTS: tuple[str, ...] = (
    "docs/behaviour_probe.json",
    "ridegym/envs/suite_files/*.yaml",
    "agents/policies/*/*",
    "agents/policies/ablation/*/*/*",
    "agents/gains/*.json",
    "lookup_tables/*.csv",
)
"""Glob patterns (relative to :data:`SOURCE_ROOT`) of the data files a generated result depends
on, and the stored behaviour probe (the code's part, measured)."""

_LINE_RE = re.compile(r"<!-- provenance: commit (\S+), inputs sha256 ([0-9a-f]{64}) -->")


def _input_files(root: Path) -> list[Path]:
    files: set[Path] = set()
    for pattern in DIGEST_INPUTS:
        files.update(p for p in root.glob(pattern) if p.is_file() and not p.name.endswith((".tmp", ".pyc")))
    return sorted(files, key=lambda p: p.relative_to(root).as_posix())


def default_settings_text() -> str:
    """The default run settings and every parameter preset, as canonical JSON (a changed default
    changes what every doc reports)."""
    from dataclasses import asdict

    from ridegym.envs.episodes import EnvSettings
    from ridegym.physics.params import PRESETS, VehicleParams

    data = {"env_settings": asdict(EnvSettings()),
            "presets": {name: asdict(VehicleParams.preset(name)) for name in PRESETS}}
    return json.dumps(data, sort_keys=True, default=repr)


def inputs_digest(root: str | Path = SOURCE_ROOT) -> str:
    """SHA-256 over the default settings (:func:`default_settings_text`) and the relative path and
    bytes of every file matching :data:`DIGEST_INPUTS`."""
    root = Path(root)
    h = hashlib.sha256(default_settings_text().encode() + b"\0")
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
    """The Markdown comment a generated doc carries: commit and inputs digest (a ``--docs``
    command refreshes the behaviour probe first: :func:`ridegym.agents.behaviour_probe.refresh_for`)."""
    return f"<!-- provenance: commit {git_commit(root)}, inputs sha256 {inputs_digest(root)} -->"


def recorded_digest(text: str) -> str | None:
    """The inputs digest recorded in a generated doc's text, or None when it records none."""
    match = _LINE_RE.search(text)
    return match.group(2) if match else None
