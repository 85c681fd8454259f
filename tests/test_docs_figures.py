"""Every figure in docs/figures is shown by some doc (README.md or docs/*.md), and every
controller of the benchmark is described where the controllers are."""

from __future__ import annotations

import re
from pathlib import Path

from ridegym.agents.benchmark_report import CONTROLLER_NOTES

from ridegym.controllers.registry import CONTROLLERS, controller_names

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_every_figure_is_referenced_by_a_doc():
    text = "\n".join(p.read_text(encoding="utf-8") for p in DOCS)
    figures = sorted((ROOT / "docs" / "figures").glob("*"))
    assert figures
    orphans = [f.name for f in figures if not re.search(rf"figures/{re.escape(f.name)}\b", text)]
    assert not orphans, f"figures no doc references: {orphans}"


def test_every_benchmark_controller_is_described():
    classic = [n for n in controller_names("benchmark") if CONTROLLERS[n].policies is None]
    assert sorted(CONTROLLER_NOTES) == sorted(classic)  # docs/RESULTS.md's table of controllers
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert [n for n in classic if f"`{n}`" not in readme] == []
