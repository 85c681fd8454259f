"""Packaging metadata: SPDX license, classifiers, py.typed shipped, version single-sourced,
dependency floors that hold for what the code uses."""

from __future__ import annotations

import tomllib
from pathlib import Path

import ridegym

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_license_is_an_spdx_expression():
    assert PYPROJECT["project"]["license"] == "MIT"
    assert not any(c.startswith("License ::") for c in PYPROJECT["project"]["classifiers"])  # PEP 639


def test_classifiers_and_typed_marker():
    classifiers = PYPROJECT["project"]["classifiers"]
    assert "Typing :: Typed" in classifiers and any("3.11" in c for c in classifiers)
    assert (ROOT / "ridegym" / "py.typed").is_file()
    assert "py.typed" in PYPROJECT["tool"]["setuptools"]["package-data"]["ridegym"]


def test_version_is_single_sourced():
    assert "version" in PYPROJECT["project"]["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "ridegym.__version__"}
    assert ridegym.__version__.count(".") == 2


def test_package_data_covers_the_shipped_files():
    data = PYPROJECT["tool"]["setuptools"]["package-data"]
    agents = ROOT / "agents"
    shipped = {p for pattern in data["agents"] for p in agents.glob(pattern)}
    for folder in ("policies", "gains", "hyperparams"):
        tracked = [p for p in (agents / folder).rglob("*") if p.is_file() and "checkpoints" not in p.parts
                   and "tb" not in p.parts and "__pycache__" not in p.parts]
        assert tracked and set(tracked) <= shipped, folder


def test_gymnasium_floor_has_what_the_code_uses():
    deps = {d.split(">=")[0].strip(): d.split(">=")[1].split(",")[0].strip()
            for d in PYPROJECT["project"]["dependencies"] if ">=" in d}
    # gymnasium.vector.AutoresetMode (the native vector env's autoreset modes) arrived in 1.1
    assert tuple(int(x) for x in deps["gymnasium"].split(".")[:2]) >= (1, 1)
    from gymnasium.vector import AutoresetMode  # noqa: F401
