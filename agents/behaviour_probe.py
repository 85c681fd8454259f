"""What the generated documents report, measured in seconds: the behaviour probe.

A generated document (``docs/RESULTS.md``, ``REPRODUCTION.md``, ``validation_table.md``,
``ppo_training.md``, ``ABLATION.md``) is stale when what it reports would change, not when a
comment in a source file does. The probe runs every controller of the benchmark (each classic
law at 100 Hz and 1 kHz, the lookup tables, the passive settings) at each delay configuration
(0 ms, 3 ms thesis, 3 ms command) and the first seed of each shipped policy kind at the delay
configuration it was trained at, on four short
scenarios (a road step, a braking stop, a random road, trail braking at 40 deg) through the
benchmark's own job (:func:`ridegym.agents.benchmark_runs.run_job`), and scores the episodes with the
benchmark's rule (:func:`ridegym.agents.benchmark_runs.scored`). Physics, the controllers, the
observation and feature pipeline, the delay models, the metrics and the failure rule all show in
its numbers.

The probe's result is stored in ``docs/behaviour_probe.json``; :mod:`ridegym.agents.provenance` hashes
that file together with the data the documents are made from (tables, gains, suites, policy
folders, default settings). :func:`refresh_probe` (run by every ``--docs`` command before it
writes) keeps the stored file while a new probe agrees with it to :data:`RELATIVE_TOLERANCE`
(another CPU or FFT build changes the last bits of a random road), and rewrites it whole when
the behaviour moved, so every document made before then reads as stale.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ridegym.agents.provenance import SOURCE_ROOT

from ridegym.core.files import atomic_write_text
from ridegym.physics.scenarios import Scenario, make_scenario

__all__ = ["PROBE_FILE", "RELATIVE_TOLERANCE", "compare_probes", "probe_specs", "probe_suite", "refresh_probe",
           "run_probe"]

PROBE_FILE = SOURCE_ROOT / "docs" / "behaviour_probe.json"
"""Where the probe of the committed documents is stored (a checkout's ``docs/``)."""

RELATIVE_TOLERANCE = 1e-9
"""Two probes agree when every number agrees to this relative tolerance (and every text exactly)."""

_ABSOLUTE_TOLERANCE = 1e-12  # for figures that are zero in one probe
_PROBE_DELAYS = ((0, "thesis"), (3, "thesis"), (3, "command"))  # (delay [ms], delay model): the benchmark's
_LAW_RATES_HZ = (100, 1000)


def probe_suite() -> list[tuple[str, Scenario]]:
    """(family, scenario) pairs of the probe: four short scenarios (about 1 s each)."""
    return [
        ("step", make_scenario("step", duration_s=0.8, name="probe_step")),
        ("braking", make_scenario("braking", brake_peak_bar=10.0, brake_ramp_s=0.3, brake_hold_s=0.3,
                                  brake_release_s=0.3, duration_s=1.0, name="probe_braking")),
        ("random_road", make_scenario("random_road", road_seed=3, duration_s=1.0, name="probe_random_road")),
        ("trail_braking", make_scenario("trail_braking", bank_peak_deg=40.0, bank_duration_s=1.0, brake_peak_bar=8.0,
                                        brake_ramp_s=0.3, brake_hold_s=0.3, brake_release_s=0.3, duration_s=1.0,
                                        name="probe_trail_braking")),
    ]


def probe_specs() -> list[dict]:
    """The probe's jobs, as :func:`ridegym.agents.benchmark_runs.run_job` takes them."""
    from ridegym.agents.benchmark_runs import POLICY_DIR, _policy_folders

    from ridegym.controllers.policy_format import read_policy_folder
    from ridegym.controllers.registry import CONTROLLERS, controller_names

    specs = []
    for delay_ms, model in _PROBE_DELAYS:
        for name in controller_names("benchmark"):
            entry = CONTROLLERS[name]
            base = dict(name=name, delay_ms=delay_ms, delay_model=model)
            if entry.policies is not None:
                for folder in _policy_folders(POLICY_DIR, entry.policies)[:1]:  # the first seed of each kind
                    settings = read_policy_folder(folder).card["settings"]
                    trained_ms = round(1000.0 * float(settings["damper_delay_s"]))
                    if (trained_ms, settings["delay_model"] if trained_ms else "thesis") == (delay_ms, model):
                        specs.append(base | dict(control_hz=int(settings["control_hz"]), policy=str(folder)))
            elif entry.feedback:
                specs += [base | dict(control_hz=hz) for hz in _LAW_RATES_HZ]
            else:
                specs.append(base | dict(control_hz=100))
    return specs


def _plain(value: object) -> object:
    """A JSON value of a metric cell: texts and integers as they are, floats to 12 significant
    digits (far inside the tolerance), NaN as None."""
    if isinstance(value, bool) or value is None or isinstance(value, (str, int)):
        return value
    number = float(value)  # type: ignore[arg-type]  # numpy scalars: a metric cell is a number here
    return None if math.isnan(number) else float(f"{number:.12g}")


def run_probe() -> dict:
    """Run the probe (serially, in this process): ``{"columns": [...], "rows": [[...], ...]}``, one
    row per episode with the benchmark's columns (without the timing), ``failed`` and ``score``
    from its scoring rule."""
    import pandas as pd
    from ridegym.agents.benchmark_runs import run_job, scored

    suite = probe_suite()
    rows = [row for spec in probe_specs() for row in run_job(spec, suite)]
    frame = scored(pd.DataFrame(rows).drop(columns="job_time_s"))
    return {"columns": list(frame.columns),
            "rows": [[_plain(v) for v in row] for row in frame.itertuples(index=False, name=None)]}


def _records(probe: dict) -> list[dict]:
    columns = probe.get("columns", [])
    return [dict(zip(columns, row)) for row in probe.get("rows", [])]


def compare_probes(stored: dict, current: dict) -> list[str]:
    """The differences between two probes (empty when they agree): columns or rows added or lost,
    texts that differ, numbers further apart than :data:`RELATIVE_TOLERANCE`."""
    def key(row: dict) -> tuple:
        return tuple(str(row.get(k)) for k in ("controller", "policy", "delay", "control_hz", "scenario"))

    if stored.get("columns") != current.get("columns"):
        return [f"columns {stored.get('columns')} -> {current.get('columns')}"]
    old = {key(r): r for r in _records(stored)}
    new = {key(r): r for r in _records(current)}
    out = [f"row {k} is new" for k in new.keys() - old.keys()] + [f"row {k} is gone" for k in old.keys() - new.keys()]
    for k in sorted(old.keys() & new.keys()):
        a, b = old[k], new[k]
        for column in sorted(a.keys() | b.keys()):
            x, y = a.get(column), b.get(column)
            if (isinstance(x, (int, float)) and isinstance(y, (int, float))
                    and not isinstance(x, bool) and not isinstance(y, bool)):
                if not math.isclose(float(x), float(y), rel_tol=RELATIVE_TOLERANCE, abs_tol=_ABSOLUTE_TOLERANCE):
                    out.append(f"{'/'.join(k)}: {column} {x!r} -> {y!r}")
            elif x != y:
                out.append(f"{'/'.join(k)}: {column} {x!r} -> {y!r}")
    return out


def load_probe(path: str | Path | None = None) -> dict | None:
    """The stored probe (default :data:`PROBE_FILE`), or None when there is none."""
    from ridegym.core.files import load_json_bounded

    path = Path(PROBE_FILE if path is None else path)
    return load_json_bounded(path) if path.is_file() else None


def refresh_probe(path: str | Path | None = None) -> list[str]:
    """Run the probe; rewrite ``path`` (default :data:`PROBE_FILE`) whole when it differs from the
    stored one, else keep the stored file byte for byte. Returns the differences (empty: the stored
    probe still holds). Outside a checkout (no ``docs/`` folder) nothing is written."""
    path = Path(PROBE_FILE if path is None else path)
    current = run_probe()
    stored = load_probe(path)
    changes = ["no stored probe"] if stored is None else compare_probes(stored, current)
    if changes and path.parent.is_dir():
        rows = ",\n".join(json.dumps(row) for row in current["rows"])
        atomic_write_text(path, f'{{"columns": {json.dumps(current["columns"])},\n"rows": [\n{rows}\n]}}\n')
    return changes


def refresh_for(target: str | Path) -> list[str]:
    """Before a command writes ``target``: refresh the probe when ``target`` lies in the checkout's
    ``docs/`` (a ``--docs`` run), saying on stderr when the behaviour moved; else nothing."""
    import sys

    docs = PROBE_FILE.parent.resolve()
    target = Path(target).resolve()
    if not docs.is_dir() or not (target == docs or docs in target.parents):
        return []
    changes = refresh_probe()
    if changes:
        print(f"the behaviour probe changed ({len(changes)} difference(s), first: {changes[0]}); "
              f"{PROBE_FILE.name} rewritten: every generated doc made before now reads as stale", file=sys.stderr)
    return changes
