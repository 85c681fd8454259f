"""scripts/learning_curves.py: the IQM over seeds at the steps every seed reached, the first step
above a level, the refusal of a curve whose runs differ in their env settings, and reference
levels scored as the benchmark scores its episodes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from ridegym.agents.benchmark_runs import POLICY_DIR, run_job, scored
from ridegym.agents.ppo import held_out_scenarios
from ridegym.agents.stats import iqm_interval
from script_module import load_script

from ridegym.controllers.policy_format import read_policy_folder

SETTINGS = {"scenario": "training", "damper_delay_s": 0.0, "delay_model": "command", "control_hz": 100,
            "physics_hz": 10000, "objective": "average", "observation": "sensors", "observation_history": 3,
            "wheelbase_preview": True}
# seed k's grip index at 100k, 200k, 300k steps; seed 2 has not reached 300k yet
GRIP = {0: [2.40, 2.50, 2.60], 1: [2.45, 2.58, 2.70], 2: [2.30, 2.62]}




lc = load_script("learning_curves.py")


def make_runs(root: Path, settings: dict | None = None, n_eval: int = 16) -> Path:
    for seed, grips in GRIP.items():
        folder = root / f"ppo_seed{seed}"
        folder.mkdir(parents=True)
        history = [{"timesteps": 100_000 * (k + 1), "wall_time_s": 60.0 * (k + 1) + 10 * seed, "average_grip_index": g,
                    "mean_return": -100.0, "failures": 0} for k, g in enumerate(grips)]
        (folder / "eval.json").write_text(json.dumps({"history": history, "passed": {}}))
        config = {"settings": dict(settings or SETTINGS), "seed": seed, "n_eval_episodes": n_eval}
        (folder / "run.json").write_text(json.dumps({"config": config}))
    return root


def test_points_are_the_iqm_over_seeds_at_the_steps_every_seed_reached(tmp_path):
    curve = lc.load_curve(f"scratch={make_runs(tmp_path)}/ppo_seed*", n_eval=16)
    assert curve.label == "scratch" and len(curve.folders) == 3
    assert [r["timesteps"] for r in curve.rows] == [100_000, 200_000]  # 300k: seed 2 has not reached it
    first = curve.rows[0]
    assert first["seeds"] == 3
    assert first["iqm"] == pytest.approx(np.mean([2.40, 2.45, 2.30]))  # three seeds: the IQM keeps them all
    assert (first["iqm"], first["low"], first["high"]) == iqm_interval([2.40, 2.45, 2.30])
    assert 2.30 <= first["low"] < first["iqm"] < first["high"] <= 2.45
    assert first["wall_time_s"] == 70.0  # the median of 60, 70, 80 s
    shown = lc.load_curve(f"{tmp_path}/ppo_seed*", n_eval=16, min_seeds=2).rows
    assert [r["seeds"] for r in shown] == [3, 3, 2]
    assert shown[2]["iqm"] == pytest.approx(2.65)


def test_first_step_above_a_level_or_not_reached(tmp_path):
    curve = lc.load_curve(f"scratch={make_runs(tmp_path)}/ppo_seed*", n_eval=16)
    assert lc.first_pass(curve.rows, 2.40)["timesteps"] == 200_000  # 100k's IQM is 2.383
    assert lc.first_pass(curve.rows, 2.30)["timesteps"] == 100_000
    assert lc.first_pass(curve.rows, 2.60) is None
    text = lc.markdown([curve], {"passive_base": 2.40, "best law": 2.60})
    assert "- passive_base: 200k steps (130 s)" in text
    assert "- best law: not reached by 200k" in text
    assert "| 100k | 2.3833 [" in text


def test_a_curve_of_runs_with_other_settings_is_refused(tmp_path):
    make_runs(tmp_path)
    other = tmp_path / "ppo_seed1" / "run.json"
    config = json.loads(other.read_text())
    config["config"]["settings"]["damper_delay_s"] = 0.003
    other.write_text(json.dumps(config))
    with pytest.raises(ValueError, match=r"ppo_seed1: env settings differ .*\(damper_delay_s\)") as err:
        lc.load_curve(f"{tmp_path}/ppo_seed*", n_eval=16)
    assert "\n" not in str(err.value)


def test_settings_from_the_card_and_another_evaluation_count_refused(tmp_path):
    make_runs(tmp_path, n_eval=8)
    with pytest.raises(ValueError, match="8 held-out scenarios, not --n-eval 16"):
        lc.load_curve(f"{tmp_path}/ppo_seed*", n_eval=16)
    folder = tmp_path / "ppo_seed0"
    (folder / "run.json").unlink()
    (folder / "card.json").write_text(json.dumps({"settings": SETTINGS, "hyperparams": {}}))
    assert lc.run_settings(folder) == (SETTINGS, None)
    with pytest.raises(ValueError, match="no run folder"):
        lc.load_curve(f"{tmp_path}/nothing*", n_eval=16)


def test_reference_level_is_the_benchmarks_score_on_the_held_out_scenarios():
    """The passive base and a law as the benchmark's job scores them (a failure 0), on 2 scenarios."""
    suite = [("held_out", s) for s in held_out_scenarios(2)]
    for name, hz in (("passive_base", 100), ("skyhook", 1000)):
        rows = scored(pd.DataFrame(run_job(dict(name=name, delay_ms=3, delay_model="command", control_hz=hz), suite)))
        wanted = float(rows.score.mean())
        got = lc.controller_score(name, SETTINGS | {"damper_delay_s": 0.003}, hz, n_eval=2)
        assert got == pytest.approx(wanted, rel=1e-12)


def test_clone_level_is_the_mean_of_the_cards_at_the_delay_configuration():
    cards = [read_policy_folder(f).card for f in sorted(POLICY_DIR.glob("mpc_distilled_delay3ms_command_seed*"))]
    both_models = str(POLICY_DIR / "mpc_distilled_delay3ms_*")  # thesis and command: the command ones are taken
    level, how = lc.clone_level(both_models, SETTINGS | {"damper_delay_s": 0.003}, 16)
    assert level == pytest.approx(np.mean([c["evaluations"][-1]["average_grip_index"] for c in cards]), rel=1e-12)
    assert how == "mean of 5 mpc_distilled seeds, their cards"
    assert lc.clone_level(str(POLICY_DIR / "mpc_distilled_delay0ms_*"), SETTINGS | {"control_hz": 1000}, 16) is None


@pytest.mark.slow  # 16 episodes of the policy: 5-20 s
def test_a_clone_evaluated_here_reproduces_its_card():
    folder = POLICY_DIR / "mpc_distilled_delay0ms_seed0"
    card_figure = read_policy_folder(folder).card["evaluations"][-1]["average_grip_index"]
    assert lc.policy_score(folder, 16) == pytest.approx(card_figure, rel=1e-9)


def test_main_prints_and_writes_the_table_and_the_figure(tmp_path, capsys):
    runs = make_runs(tmp_path / "runs", n_eval=2)
    md, png = tmp_path / "curves.md", tmp_path / "curves.png"
    assert lc.main(["--runs", f"a={runs}/ppo_seed*", "--n-eval", "2", "--law-rates-hz", "100", "--clones",
                    str(POLICY_DIR / "mpc_distilled_delay0ms_seed0"), "--markdown", str(md), "--figure", str(png)]) == 0
    out = capsys.readouterr().out
    assert out == md.read_text()
    assert "| passive_base |" in out and "| best law (" in out
    assert "| clone (mean of 1 mpc_distilled seeds, 1 evaluated here) |" in out
    assert out.count("- passive_base: ") == 1
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_wall_time_panel_is_a_second_axis(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    runs = make_runs(tmp_path / "runs", n_eval=2)
    curve = lc.load_curve(f"a={runs}/ppo_seed*", 2)
    drawn = []
    real = plt.subplots
    monkeypatch.setattr(plt, "subplots", lambda *a, **k: drawn.append(real(*a, **k)) or drawn[-1])
    png = tmp_path / "two.png"
    lc.figure([curve], {"passive_base": 2.4}, str(png), wall_panel=True)
    fig, axes = drawn[0]
    steps, wall = axes[0]
    assert steps.get_xlabel() == "environment steps" and wall.get_xlabel().startswith("median wall time")
    assert list(wall.lines[0].get_xdata()) == [r["wall_time_s"] for r in curve.rows]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_max_steps_cuts_every_seed_at_the_same_step(tmp_path):
    runs = make_runs(tmp_path / "runs", n_eval=2)
    whole = lc.load_curve(f"a={runs}/ppo_seed*", 2, min_seeds=2)
    assert [r["timesteps"] for r in whole.rows] == [100_000, 200_000, 300_000]
    cut = lc.load_curve(f"a={runs}/ppo_seed*", 2, min_seeds=2, max_steps=250_000)
    assert cut.rows == whole.rows[:2]


def test_curves_at_other_plants_are_refused(tmp_path):
    a = make_runs(tmp_path / "a")
    b = make_runs(tmp_path / "b", settings=SETTINGS | {"damper_delay_s": 0.003})
    with pytest.raises(ValueError, match="--runs late: its plant settings differ from early's"):
        lc.main(["--runs", f"early={a}/ppo_seed* late={b}/ppo_seed*", "--figure", ""])


# ---------------------------------------------------------------------------------- the study's pairing
def _finetune_study():
    return load_script("finetune_study.py")


def test_study_pairs_runs_from_scratch_with_the_clones_by_seed():
    study = _finetune_study()
    clones = [f"clone{k}" for k in range(5)]
    assert study._pairs(clones, ["a", "b", "c"], "seed") == [("clone0", "a"), ("clone1", "b"), ("clone2", "c")]
    with pytest.raises(ValueError, match="6 policy folders for 5 clones"):
        study._pairs(clones, [f"r{k}" for k in range(6)], "seed")
    with pytest.raises(ValueError, match="paired_by must be"):
        study._pairs(clones, ["a"], "order")
