"""The benchmark's report: the five-line headline and the summary's path on stdout (workers
quiet), a user's suite keeping its families in summary.md and the figures in suite order with a
well-formed table, the curated figure set, and a policy folder run through ``--policy``
(``ridegym train`` -> ``ridegym benchmark --policy`` / ``ridegym simulate --policy``)."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from ridegym.agents.benchmark_report import HEADLINE_LABELS, curated, family_order, seed_ratios, stats_frame
from ridegym.agents.benchmark_runs import POLICY_DIR, BenchmarkConfig, controller_specs, policy_name
from ridegym.agents.stats import iqm, iqm_interval

from ridegym.cli import main as cli

# families in an order the built-in list does not have, one of them a built-in name
SUITE = ("families:\n  zeta:\n    - named: braking\n      duration_s: 0.4\n"
         "  braking:\n    - named: step\n      duration_s: 0.4\n"
         "  alpha:\n    - named: road_step\n      duration_s: 0.4\n")
CONTROLLERS = ["passive_base", "skyhook", "hybrid", "thesis_lookup_0ms", "regenerated_lookup_0ms", "ppo_0ms"]


def test_iqm_interval_is_the_per_resample_bootstrap():
    """The vectorised bootstrap draws the same resamples as one draw per resample."""
    x = np.random.default_rng(3).normal(1.0, 0.05, 5)
    rng = np.random.default_rng(0)
    boots = [iqm(rng.choice(x, x.size, replace=True)) for _ in range(2000)]
    assert iqm_interval(x) == (iqm(x), float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5)))


@pytest.fixture(scope="module")
def user_run(tmp_path_factory):
    """``ridegym benchmark`` on a user's three-family suite at 0 ms: (stdout, stderr, out folder)."""
    import ridegym.agents.parallel

    tmp = tmp_path_factory.mktemp("user_suite")
    (tmp / "suite.yaml").write_text(SUITE)
    out = tmp / "out"
    patch = pytest.MonkeyPatch()
    patch.setattr(ridegym.agents.parallel, "_REPORTED_PID", None)  # a worker line would be due now
    stdout, stderr = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            status = cli(["benchmark", "--suite", str(tmp / "suite.yaml"), "--delays-ms", "0", "--control-rates-hz",
                          "100", "1000", "--workers", "1", "--out-dir", str(out), "--controllers", *CONTROLLERS])
    finally:
        patch.undo()
    assert status == 0, stderr.getvalue()
    return stdout.getvalue(), stderr.getvalue(), out


@pytest.mark.slow
def test_headline_on_stdout(user_run):
    stdout, stderr, out = user_run
    lines = stdout.strip().splitlines()
    # a line of what the figures are, the five headline lines, the summary's path: nothing else
    assert len(lines) == 7, stdout
    assert "1.000 = passive base" in lines[0]
    for label, line in zip(HEADLINE_LABELS, lines[1:6]):
        assert line.startswith(f"{label}:"), line
        assert "0 ms: " in line and " - " not in line
    assert "skyhook @" in lines[2] or "hybrid @" in lines[2]  # the best classic law at its best rate
    assert re.search(r"ppo_0ms \d\.\d{3} \[\d\.\d{3}, \d\.\d{3}\]", lines[3])  # an interval over the 5 seeds
    assert "thesis_lookup_0ms" in lines[4] and "regenerated_lookup_0ms" in lines[5]
    assert lines[6] == f"summary: {out / 'summary.md'}" and (out / "summary.md").is_file()
    assert "[worker" not in stderr and "[worker" not in stdout  # workers quiet; the progress bar is on stderr


@pytest.mark.slow
def test_user_suite_families_in_suite_order(user_run):
    _, _, out = user_run
    text = (out / "summary.md").read_text()
    table = [line for line in text.splitlines() if line.startswith("|")]
    header = [c.strip() for c in table[0].strip("|").split("|")]
    assert header == ["controller", "delay", "control Hz", "zeta", "braking", "alpha", "all", "seeds",
                      "held-out spread"]
    assert table[1] == "|" + "---|" * len(header)
    assert all(line.count("|") == len(header) + 1 for line in table), "a row of another width"
    assert "nan" not in text
    base = next(line for line in table if line.startswith("| passive_base |"))
    assert base.endswith("| - | - |")  # no seeds, no spread
    ppo = next(line for line in table if line.startswith("| ppo_0ms |"))
    assert ppo.endswith("| 5 | - |")  # five seeds; no held-out family in this suite
    assert "1.000 = passive base" in text.split("|")[0]  # the caption, above the table
    csv = pd.read_csv(out / "benchmark.csv", keep_default_na=False)
    assert family_order(csv, ["zeta", "braking", "alpha"]) == ["zeta", "braking", "alpha"]
    assert "(zeta, braking, alpha, all)" in text  # the bars figure's caption: its families in suite order
    for name in ("bars_delay0ms.png", "appendix_all_controllers.png"):
        assert (out / name).stat().st_size > 0 and f"`{name}`" in text
    # the step and brake-grid figures belong to the built-in families only
    assert not (out / "grip_vs_brake_delay0ms.png").exists()


@pytest.mark.slow
def test_figures_show_the_curated_set(user_run):
    _, _, out = user_run
    df = pd.read_csv(out / "benchmark.csv", keep_default_na=False)
    stats = stats_frame(seed_ratios(df, family_order(df)))
    keys = curated(stats, "0 ms", ["ppo_0ms"])
    names = [k[0] for k in keys]
    assert names[:3] == ["passive_base", "thesis_lookup_0ms", "regenerated_lookup_0ms"]
    laws = [k for k in keys if k[0] in ("skyhook", "hybrid")]
    assert len(laws) == 1  # one classic law, at one rate: the best on `all`
    here = stats.xs("0 ms", level="delay").xs("all", level="family")
    best = here.loc[[k for k in here.index if k[0] in ("skyhook", "hybrid")], "value"].idxmax()
    assert laws[0] == best
    assert ("ppo_0ms", 100) in keys and len(keys) == 5
    row = stats.loc[("0 ms", "ppo_0ms", 100, "all")]
    assert row.n_seeds == 5 and row.lo < row.value < row.hi


def test_policy_name_comes_from_the_card():
    cards = {p.name: json.loads((p / "card.json").read_text()) for p in POLICY_DIR.glob("*_delay*_seed0")}
    expected = {"ppo_delay0ms_seed0": "ppo_0ms", "ppo_delay3ms_thesis_seed0": "ppo_3ms_thesis",
                "ppo_residual_delay3ms_command_seed0": "ppo_residual_3ms_command",
                "mpc_distilled_delay0ms_seed0": "mpc_distilled_0ms"}
    assert {k: policy_name(cards[k]) for k in expected} == expected


def test_a_given_policy_replaces_the_shipped_folders_of_its_name():
    folder = str(POLICY_DIR / "ppo_delay0ms_seed3")
    specs = controller_specs(BenchmarkConfig(delays_ms=(0,), controllers=("passive_base", "ppo_0ms"),
                                             policies=(folder,)))
    assert [(s["name"], s.get("policy")) for s in specs] == [("passive_base", None), ("ppo_0ms", folder)]


def test_a_bad_policy_folder_is_refused_in_one_line(tmp_path, capsys):
    (tmp_path / "card.json").write_text("{}")
    assert cli(["benchmark", "--policy", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--policy" in err[0] and "card.json" in err[0]


@pytest.mark.slow
def test_train_then_benchmark_and_simulate_the_run_folder(tmp_path, monkeypatch, capsys):
    """The round trip: a tiny ``ridegym train`` run folder benchmarks and simulates as trained."""
    pytest.importorskip("stable_baselines3")
    monkeypatch.chdir(tmp_path)
    assert cli(["train", "--total-timesteps", "256", "--n-envs", "2", "--n-eval-episodes", "1", "--eval-freq-steps",
                "256", "--checkpoint-freq-steps", "128", "--no-progress-bar", "--no-tensorboard",
                "--hyperparam", "n_steps=64", "--hyperparam", "batch_size=64", "--hyperparam", "n_epochs=1"]) == 0
    run = Path("runs/ppo/delay0ms_command_100hz_seed0")
    assert f"benchmark it: ridegym benchmark --policy {run}" in capsys.readouterr().out
    assert (run / "checkpoints").is_dir()  # a run folder, sub-folders and all
    (tmp_path / "suite.yaml").write_text("families:\n  short:\n    - named: braking\n      duration_s: 0.3\n")
    assert cli(["benchmark", "--policy", str(run), "--suite", "suite.yaml", "--delays-ms", "0",
                "--controllers", "passive_base", "--workers", "1", "--out-dir", "bench"]) == 0
    printed = capsys.readouterr().out
    assert re.search(r"^PPO: +0 ms: ppo_0ms \d\.\d{3}$", printed, re.M)  # one seed: no interval
    csv = pd.read_csv("bench/benchmark.csv", keep_default_na=False)
    assert set(zip(csv.controller, csv.policy)) == {("passive_base", ""), ("ppo_0ms", run.name)}
    assert (csv.failure == "").all() and np.all(np.isfinite(csv.average_grip_index))
    row = next(line for line in Path("bench/summary.md").read_text().splitlines() if line.startswith("| ppo_0ms |"))
    assert "| 1 |" in row  # one seed: the run folder
    assert cli(["simulate", "braking", "--policy", str(run)]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert np.isfinite(metrics["average_grip_index"])
    # the same policy through the benchmark's job and through simulate: the same episode
    from ridegym.agents.benchmark_runs import run_job

    from ridegym.physics.scenarios import make_scenario

    rows = run_job(dict(name="ppo_0ms", delay_ms=0, delay_model="command", control_hz=100, policy=str(run)),
                   [("x", make_scenario("braking"))])
    assert rows[0]["average_grip_index"] == pytest.approx(metrics["average_grip_index"], rel=1e-9)


@pytest.mark.slow  # a fresh interpreter
def test_the_benchmark_imports_no_matplotlib_until_it_draws():
    import os
    import subprocess
    import sys

    root = Path(__file__).resolve().parent.parent
    code = ("import sys, ridegym.agents.benchmark, ridegym.agents.benchmark_report, ridegym.cli; "
            "print('matplotlib' in sys.modules)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=root,
                         env=os.environ | {"PYTHONPATH": str(root)})
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "False"
