"""ridegym.agents.validation: every check is a function returning its rows; the table records its
provenance; the command writes under its output folder, never the tracked docs by default."""

from __future__ import annotations

import pytest
from ridegym.agents.provenance import inputs_digest, recorded_digest
from ridegym.agents.validation import CHECKS, ValidationConfig, main, run_validation, validation_markdown

VERDICTS = {"reproduced", "not reproduced", "n.a."}


#: the coarsest run ``ridegym validate`` accepts that still runs every check (check 7's 0.5 ms delay
#: step needs 2 kHz): these tests are about the rows, figures and provenance each check produces,
#: not the verdicts (which ``ridegym validate --docs`` records at the defaults); about a third of the
#: default run's time
QUICK = ValidationConfig(physics_hz=2000.0, grid_points=3, freq_points=2, show_progress=False)


@pytest.fixture(scope="module")
def run():
    """Every check, no figures (drawing them is two thirds of the run: the slow layer's test)."""
    return run_validation(QUICK)


def test_each_check_returns_its_rows(run):
    assert len(CHECKS) == 8
    numbers = [r["check"].split()[0] for r in run.rows]
    assert [n.rstrip("abcdefghij") for n in numbers] == sorted(n.rstrip("abcdefghij") for n in numbers)
    assert {r["verdict"] for r in run.rows} <= VERDICTS
    assert {str(k) for k in range(1, 9)} == {n.rstrip("abcdefghij") for n in numbers}
    for r in run.rows:
        assert set(r) == {"check", "thesis", "ours", "verdict", "note"} and all(r.values())


@pytest.mark.slow  # the six figures take some 7 s to draw, twice the checks' time
def test_figures_written(tmp_path):
    run = run_validation(QUICK, figdir=tmp_path / "figures")
    assert len(list(run.figdir.glob("*.png"))) == 6


def test_markdown_records_provenance(run):
    text = validation_markdown(run)
    assert recorded_digest(text) == inputs_digest()
    assert text.count("\n| ") >= len(run.rows)


def test_check_function_alone():
    from ridegym.agents.validation import _Run, check_static_equilibrium

    state = _Run(ValidationConfig(show_progress=False))
    rows = check_static_equilibrium(state)
    assert len(rows) == 2 and all(r["verdict"] == "reproduced" for r in rows)


def test_bad_settings_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--physics-hz", "0"])
    assert exc.value.code == 2


def test_static_check_reads_the_solved_start_and_can_fail(monkeypatch):
    """Check 1 judges the start state the engine solved: a solver that puts the front wheel 1 mm
    too high (400 N off its tyre) fails it, and the start loads it reports are that state's."""
    import numpy as np
    from ridegym.agents.validation import _Run, check_static_equilibrium

    from ridegym.physics import dynamics as dyn

    solve = dyn.static_offsets
    monkeypatch.setattr(dyn, "static_offsets", lambda *a, **k: solve(*a, **k) + np.array([0.0, 0.0, 1e-3, 0.0]))
    run = _Run(ValidationConfig(physics_hz=2000.0, show_progress=False))
    rows = check_static_equilibrium(run)
    assert [r["verdict"] for r in rows] == ["not reproduced"] * 2
    weight = run.data["weight"]
    for result in run.data["static_equilibrium"]:
        start_error = sum(result["loads_start_n"]) - weight
        assert start_error == pytest.approx(-400.0 * np.cos(np.radians(result["bank_deg"])), rel=1e-3)
