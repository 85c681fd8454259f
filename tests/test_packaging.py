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


def test_one_import_name_and_the_folders_it_maps():
    setuptools = PYPROJECT["tool"]["setuptools"]
    assert {p.split(".")[0] for p in setuptools["packages"]} == {"ridegym"}
    assert setuptools["package-dir"] == {"ridegym.agents": "agents", "ridegym.lookup_tables": "lookup_tables"}
    for package in setuptools["packages"]:
        folder = ROOT / setuptools["package-dir"].get(package, package.replace(".", "/"))
        assert (folder / "__init__.py").is_file(), package


def test_package_data_ships_the_registrys_policies_once_and_not_the_ablation():
    """The wheel carries every policy folder the registry's benchmark loads, as a deployment copy
    (card, normalisation, graph, records; no weights: each array stored once, in the graph), the
    laws' gains and the hyperparameters; the ablation's variants stay in the repository."""
    from ridegym.controllers.registry import CONTROLLERS

    data = PYPROJECT["tool"]["setuptools"]["package-data"]["ridegym.agents"]
    agents = ROOT / "agents"
    shipped = {p for pattern in data for p in agents.glob(pattern)}
    folders = {f for entry in CONTROLLERS.values() if entry.policies for f in (agents / "policies").glob(entry.policies)}
    assert folders
    for folder in folders:
        files = {p for p in folder.iterdir() if p.is_file()}
        assert {p for p in files if p.name != "weights.safetensors"} <= shipped, folder
        assert folder / "weights.safetensors" not in shipped
    assert not any("ablation" in p.parts for p in shipped)
    for sub in ("gains", "hyperparams"):
        tracked = {p for p in (agents / sub).rglob("*") if p.is_file() and "__pycache__" not in p.parts}
        assert tracked and tracked <= shipped, sub


def test_gymnasium_floor_has_what_the_code_uses():
    deps = {d.split(">=")[0].strip(): d.split(">=")[1].split(",")[0].strip()
            for d in PYPROJECT["project"]["dependencies"] if ">=" in d}
    # gymnasium.vector.AutoresetMode (the native vector env's autoreset modes) arrived in 1.1
    assert tuple(int(x) for x in deps["gymnasium"].split(".")[:2]) >= (1, 1)
    from gymnasium.vector import AutoresetMode  # noqa: F401


def test_the_lab_and_the_tables_import_under_ridegym_only(tmp_path):
    """From another folder, as installed (here: editable): ``ridegym.agents`` and
    ``ridegym.lookup_tables`` import (the checkout's top-level folders, or the wheel's copies),
    ``agents`` and ``lookup_tables`` do not (a checkout's root on ``sys.path`` would expose them)."""
    import subprocess
    import sys

    code = ("import importlib.util, ridegym.agents, ridegym.lookup_tables; "
            "print(ridegym.agents.__name__, ridegym.lookup_tables.TABLE_DIR.name, "
            "importlib.util.find_spec('agents'), importlib.util.find_spec('lookup_tables'))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                         env={"PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["ridegym.agents", "lookup_tables", "None", "None"]
