"""Scenario suites: YAML files listing named, parameterised and logged-ride scenarios by family.

A suite file is data (read with ``yaml.safe_load``'s rules, without anchors or aliases, at most
:data:`MAX_SUITE_DEPTH` levels deep, and no key given twice in one mapping, where YAML would let
the last one win: :func:`ridegym.core.files.load_yaml_bounded`; every key checked, an unknown one
refused with its entry named). Top level: ``families`` (required), a mapping from family name to
a list of entries, in report order, and an optional ``description``. Each entry is a mapping with
exactly one of these keys, plus the keys its kind allows:

============== ====================================== =========================================
key            gives                                  other keys
============== ====================================== =========================================
``named``      ``make_scenario(NAME, **overrides)``   Scenario fields (``name`` relabels it)
``scenario``   ``Scenario(name=NAME, **fields)``      Scenario fields (the rest: defaults)
``log``        a logged ride: ``inputs_csv=PATH``     Scenario fields (``name``: the file's stem)
``study``      ``ridegym.physics.scenarios.study(NAME)``      none
``held_out``   COUNT draws of the held-out sampler    ``seed`` (required), ``name`` (prefix of
                                                      ``<name>_<i>``, default ``held_out``),
                                                      TrainingSampler fields
============== ====================================== =========================================

File paths (``log``, ``inputs_csv``, ``road_csv``) are relative to the suite file's folder.
YAML lists become tuples (``brake_points: [[0, 0], [0.2, 12]]``). Names must be unique within a
family. Example::

    families:
      braking:
        - study: braking_sweep
        - named: braking
          name: braking_pulsed
          brake_points: [[0.0, 0.0], [0.1, 12.0], [0.2, 4.0], [0.3, 12.0], [0.4, 0.0]]
      logged:
        - log: rides/lap3.csv
          road_class: B
          road_seed: 2
      held_out:
        - held_out: 8
          seed: 8608

:data:`BUILTIN_SUITE` is the benchmark's own suite (``ridegym/envs/suite_files/benchmark.yaml``).
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from ridegym.core.files import load_yaml_bounded
from ridegym.physics.scenarios import SCENARIO_NAMES, STUDY_NAMES, Scenario, TrainingSampler, make_scenario, study

__all__ = ["BUILTIN_SUITE", "ENTRY_KINDS", "load_suite", "quick_selection"]

BUILTIN_SUITE = Path(__file__).resolve().parent / "suite_files" / "benchmark.yaml"
ENTRY_KINDS = ("named", "scenario", "log", "study", "held_out")
MAX_SUITE_BYTES = 4 * 1024 * 1024  # a suite file's size [bytes]
MAX_SUITE_DEPTH = 16  # nesting, leaves counted; a suite needs 7 (top, families, entries, entry, points, point, number)
MAX_HELD_OUT_COUNT = 100_000  # draws of one held_out entry
SCENARIO_FIELDS = tuple(f.name for f in fields(Scenario) if f.init)
SAMPLER_FIELDS = tuple(f.name for f in fields(TrainingSampler) if f.init and f.name != "split")
PATH_FIELDS = ("inputs_csv", "road_csv")


def _tuples(value: object) -> object:
    """YAML lists as (nested) tuples, so the scenarios stay hashable."""
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _entry(entry: object, folder: Path, where: str, held_out_count: int | None) -> list[Scenario]:
    """The scenarios of one suite entry; ValueError starting with ``where`` otherwise."""
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: an entry must be a mapping with one of {', '.join(ENTRY_KINDS)}, got {entry!r}")
    kinds = [k for k in ENTRY_KINDS if k in entry]
    if len(kinds) != 1:
        raise ValueError(f"{where}: an entry needs exactly one of {', '.join(ENTRY_KINDS)}, has {kinds or list(entry)}")
    kind = kinds[0]
    value = entry[kind]
    where = f"{where} ({kind}: {value!r})"
    rest: dict[str, Any] = {str(k): _tuples(v) for k, v in entry.items() if k != kind}  # YAML values, checked below
    allowed = {"study": (), "held_out": ("seed", "name", *SAMPLER_FIELDS)}.get(
        kind, tuple(f for f in SCENARIO_FIELDS if not (kind == "log" and f == "inputs_csv")
                    and not (kind == "scenario" and f == "name")))
    unknown = sorted(set(rest) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r}; allowed: {', '.join(allowed) or 'none'}")
    for key in PATH_FIELDS:
        if isinstance(rest.get(key), str):
            rest[key] = str(folder / rest[key])
    try:
        if kind == "named":
            if value not in SCENARIO_NAMES:
                raise ValueError(f"unknown scenario name; known: {', '.join(SCENARIO_NAMES)}")
            return [make_scenario(value, **rest)]
        if kind == "scenario":
            if not isinstance(value, str):
                raise ValueError("the scenario's name must be a string")
            return [Scenario(name=value, **rest)]
        if kind == "log":
            if not isinstance(value, str):
                raise ValueError("the log's path must be a string")
            path = folder / value
            return [Scenario(**{"name": path.stem, **rest, "inputs_csv": str(path)})]
        if kind == "study":
            if value not in STUDY_NAMES:
                raise ValueError(f"unknown study; known: {', '.join(STUDY_NAMES)}")
            return study(value)
        # held_out
        count = value if held_out_count is None else held_out_count
        if not (_is_int(count) and 0 <= count <= MAX_HELD_OUT_COUNT):
            raise ValueError(f"the count must be an integer in [0, {MAX_HELD_OUT_COUNT}], got {count!r}")
        seed = rest.pop("seed", None)
        if not (_is_int(seed) and seed >= 0):
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        prefix = rest.pop("name", "held_out")
        sampler = TrainingSampler(split="held_out", **rest)
        rng = np.random.default_rng(int(seed))
        return [sampler.sample(rng).replace(name=f"{prefix}_{i}") for i in range(int(count))]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from exc


def load_suite(path: str | Path = BUILTIN_SUITE, held_out_count: int | None = None) -> list[tuple[str, Scenario]]:
    """(family, scenario) pairs of the suite file at ``path``, families and entries in file order.

    ``held_out_count``, when given, replaces the count of every ``held_out`` entry. Raises
    :class:`ValueError` naming the file, the family and the entry of the first fault.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"suite {path} " + ("is a folder, not a file" if path.is_dir() else "does not exist"))
    try:
        data = load_yaml_bounded(path, max_bytes=MAX_SUITE_BYTES, max_depth=MAX_SUITE_DEPTH)
    except ValueError as exc:
        raise ValueError(f"suite {exc}") from None
    if not isinstance(data, dict) or "families" not in data:
        raise ValueError(f"suite {path}: the top level must be a mapping with 'families'")
    unknown = sorted(set(map(str, data)) - {"families", "description"})
    if unknown:
        raise ValueError(f"suite {path}: unknown top-level key {unknown[0]!r}; allowed: families, description")
    families = data["families"]
    if not isinstance(families, dict) or not families:
        raise ValueError(f"suite {path}: 'families' must be a non-empty mapping of family name to entries")
    out: list[tuple[str, Scenario]] = []
    for family, entries in families.items():
        where = f"suite {path}: family {family!r}"
        if not isinstance(family, str) or not family:
            raise ValueError(f"{where}: a family name must be a non-empty string")
        if not isinstance(entries, list) or not entries:
            raise ValueError(f"{where}: must list at least one entry")
        seen: dict[str, int] = {}
        for k, entry in enumerate(entries):
            for scenario in _entry(entry, path.parent, f"{where}, entry {k}", held_out_count):
                if scenario.name in seen:
                    raise ValueError(f"{where}, entry {k}: scenario name {scenario.name!r} already used in "
                                     f"this family (entry {seen[scenario.name]})")
                seen[scenario.name] = k
                out.append((family, scenario))
    return out


def quick_selection(suite: list[tuple[str, Scenario]]) -> list[tuple[str, Scenario]]:
    """The first and last scenario of each family (one if the family has one): the CI variant."""
    by_family: dict[str, list[Scenario]] = {}
    for family, scenario in suite:
        by_family.setdefault(family, []).append(scenario)
    out = []
    for family, scenarios in by_family.items():
        picked = [scenarios[0], scenarios[-1]] if len(scenarios) > 1 else scenarios
        out += [(family, s) for s in picked]
    return out
