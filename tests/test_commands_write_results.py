"""Commands write under their output folder; the tracked files change only with --write / --docs."""

from __future__ import annotations

import json

import pytest

from ridegym.controllers.passive import PASSIVE_GAINS_PATH


def test_optimise_writes_its_folder_not_the_gains(tmp_path, capsys):
    from ridegym.agents.optimise_cli import main

    before = PASSIVE_GAINS_PATH.read_bytes()
    assert main(["--scenario", "step", "--physics-hz", "2000", "--out-dir", str(tmp_path)]) == 0
    data = json.loads((tmp_path / PASSIVE_GAINS_PATH.name).read_text())
    assert [r["scenario"] for r in data["optima"]] == ["step"] and data["provenance"]["physics_hz"] == 2000
    assert PASSIVE_GAINS_PATH.read_bytes() == before
    assert "step" in capsys.readouterr().out


def test_reproduction_jobs_and_bad_input():
    from ridegym.agents.reproduction import main, study_jobs

    jobs = study_jobs()
    assert jobs and len({j["id"] for j in jobs}) == len(jobs)
    with pytest.raises(SystemExit) as exc:
        main(["--workers", "0"])
    assert exc.value.code == 2


@pytest.mark.slow  # about 7 s on a busy machine (the plots' first matplotlib import); its parts are tested in the default layer
def test_benchmark_main_writes_the_quick_folder(tmp_path, monkeypatch, capsys):
    from ridegym.agents.benchmark import main
    from ridegym.agents.benchmark_report import HEADLINE_LABELS
    from ridegym.agents.benchmark_runs import SUMMARY_CAPTION

    monkeypatch.chdir(tmp_path)
    assert main(["--quick", "--workers", "1", "--delays-ms", "0", "--control-rates-hz", "100",
                 "--controllers", "passive_base", "skyhook"]) == 0
    out = tmp_path / "results" / "benchmark" / "quick"
    assert {"benchmark.csv", "summary.md", "bars_delay0ms.png"} <= {p.name for p in out.iterdir()}
    printed = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in printed[1:6]] == list(HEADLINE_LABELS)
    assert printed[-1] == "summary: results/benchmark/quick/summary.md"
    summary = (out / "summary.md").read_text()
    assert SUMMARY_CAPTION in summary and summary.index(SUMMARY_CAPTION) < summary.index("| controller |")
