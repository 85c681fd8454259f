"""The package's layers only look down, and no modules import each other in a circle.

Every import of every module counts (at module level, inside functions, under TYPE_CHECKING),
read from the sources with :mod:`ast`, so a deferred import cannot hide a dependency:

========================  =====  ===============================================================
layer                     rank   modules
========================  =====  ===============================================================
core                      0      ``ridegym.core.*``: checks, files, paths, threads, extras
physics                   1      ``ridegym.physics.*``: the model, its kernel, roads, the engine
envs                      2      ``ridegym.envs.*``: env, vector env, episodes, evaluation
controllers               3      ``ridegym.controllers.*``: laws, tables, policies, registry
api                       4      ``ridegym`` (its ``__init__``: the public names)
lab                       5      ``ridegym.agents.*``: benchmark, training, studies
entry points              6      ``ridegym.cli``, ``ridegym.__main__``, ``ridegym.warmup``
========================  =====  ===============================================================

``ridegym.lookup_tables`` is data (the thesis's tables): any layer may read it, it imports nothing.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
FOLDERS = {"ridegym": REPO / "ridegym", "ridegym.agents": REPO / "agents", "ridegym.lookup_tables": REPO / "lookup_tables"}
RANKS = {"ridegym.core": 0, "ridegym.physics": 1, "ridegym.envs": 2, "ridegym.controllers": 3, "ridegym.agents": 5}
ENTRY_POINTS = {"ridegym.cli", "ridegym.__main__", "ridegym.warmup"}


def _modules() -> dict[str, Path]:
    out = {}
    for prefix, folder in FOLDERS.items():
        for path in folder.rglob("*.py"):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            name = ".".join([prefix, *parts])
            if prefix == "ridegym" and parts and parts[0] in ("agents", "lookup_tables"):
                continue  # an installed copy's folders, not the checkout's
            out[name] = path
    return out


MODULES = _modules()


def rank(module: str) -> int | None:
    """The layer of ``module`` (None: data)."""
    if module.startswith("ridegym.lookup_tables"):
        return None
    if module in ENTRY_POINTS:
        return 6
    for prefix, r in RANKS.items():
        if module == prefix or module.startswith(prefix + "."):
            return r
    if module == "ridegym":
        return 4
    raise AssertionError(f"{module} is in no layer: put it in a subpackage")


def _resolve(module: str, target: str) -> str:
    """The ridegym module ``target`` names (the longest prefix that is a module)."""
    parts = target.split(".")
    for n in range(len(parts), 0, -1):
        name = ".".join(parts[:n])
        if name in MODULES:
            return name
    return target


def imports_of(module: str) -> set[str]:
    """Every ridegym module ``module`` imports, anywhere in its source."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        for t in targets:
            if t == "ridegym" or t.startswith("ridegym."):
                found.add(_resolve(module, t))
    found.discard(module)
    return {m for m in found if m in MODULES}


GRAPH = {m: imports_of(m) for m in MODULES}


def test_every_module_has_a_layer():
    for m in MODULES:
        rank(m)
    assert {"ridegym.physics.dynamics", "ridegym.envs.env", "ridegym.controllers.registry",
            "ridegym.agents.benchmark"} <= set(MODULES)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_look_down(module):
    mine = rank(module)
    if mine is None:
        assert GRAPH[module] == set(), f"{module} (data) imports {sorted(GRAPH[module])}"
        return
    up = sorted(t for t in GRAPH[module] if (rank(t) is not None and rank(t) > mine))
    assert up == [], f"{module} (layer {mine}) imports from above: {up}"


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    assert _cycles(GRAPH) == []


def test_the_checker_sees_a_circle_and_an_upward_import():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c"]]
    assert rank("ridegym.physics.engine") < rank("ridegym.agents.benchmark")
    deferred = ast.parse("def f():\n    from ridegym.agents import benchmark\n")
    assert any(isinstance(n, ast.ImportFrom) for n in ast.walk(deferred))
