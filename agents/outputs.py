"""Where the commands write: ``results/<command>/`` (``results/<command>/quick/`` for quick runs)
under the current folder, or ``--out-dir``; tracked docs only with ``--docs`` / ``--write``."""

from __future__ import annotations

from pathlib import Path

from ridegym.agents.provenance import SOURCE_ROOT

__all__ = ["RESULTS_DIR", "docs_dir", "output_dir"]

RESULTS_DIR = Path("results")
"""Default root of every command's outputs, relative to the current folder."""


def output_dir(command: str, *, quick: bool = False, out_dir: str | Path | None = None) -> Path:
    """``out_dir`` if given, else ``results/<command>/`` (``.../quick/`` for a quick run); created."""
    path = Path(out_dir) if out_dir is not None else RESULTS_DIR / command / ("quick" if quick else "")
    path.mkdir(parents=True, exist_ok=True)
    return path


def docs_dir() -> Path:
    """The checkout's ``docs/`` folder, which ``--docs`` rewrites.

    :raises ValueError: when ridegym runs from an installed wheel (there are no tracked docs).
    """
    docs = SOURCE_ROOT / "docs"
    if not (SOURCE_ROOT / "pyproject.toml").is_file() or not docs.is_dir():
        raise ValueError(f"--docs rewrites the tracked docs of a source checkout; none at {SOURCE_ROOT}")
    return docs
