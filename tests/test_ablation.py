"""The ablation's statistics: IQM and bootstrap intervals, the best classic law per family, the
ratios and the headroom fraction, on hand-made episode rows whose answers are known."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from ridegym.agents import ablation as A
from ridegym.agents.stats import iqm, iqm_interval


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm([1.0, 2.0, 3.0, 4.0]) == 2.5
    assert iqm([0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 100.0]) == 1.0  # the tails do not count
    assert iqm([5.0]) == 5.0


def test_interval_holds_the_iqm_and_is_reproducible():
    values = [1.01, 1.03, 1.02, 1.05, 1.04]
    mid, lo, hi = iqm_interval(values)
    assert lo <= mid <= hi and mid == pytest.approx(1.03)
    assert iqm_interval(values) == (mid, lo, hi)
    assert iqm_interval([2.0] * 5) == (2.0, 2.0, 2.0)
    with pytest.raises(ValueError):
        iqm_interval([1.0, float("nan")])


def _rows(suite: str, family: str, key: str, score: float, policy: str = "", n: int = 2) -> list[dict]:
    return [dict(suite=suite, bike="thesis", family=family, key=key, policy=policy, controller=key,
                 average_grip_index=score, failure="", scenario=f"{family}_{k}") for k in range(n)]


def _frame() -> pd.DataFrame:
    rows = []
    for family, base, sky1k, sky10k in (("f1", 2.0, 2.2, 2.1), ("f2", 1.0, 1.05, 1.08)):
        rows += _rows("benchmark", family, "passive_base", base)
        rows += _rows("benchmark", family, "regenerated_table", base * 1.02)
        rows += _rows("benchmark", family, "skyhook@1000", sky1k)
        rows += _rows("benchmark", family, "skyhook@10000", sky10k)
        for seed, gain in enumerate((1.00, 1.01, 1.02, 1.03, 1.04)):
            rows += _rows("benchmark", family, "residual", max(sky1k, sky10k) * gain, policy=f"seed{seed}")
    for family, base, best, bound, preview in (("s1", 1.0, 1.1, 1.3, 1.5),):
        rows += _rows("bounds", family, "passive_base", base)
        rows += _rows("bounds", family, "regenerated_table", base)
        rows += _rows("bounds", family, "skyhook@1000", best)
        rows += _rows("bounds", family, "mpc_state", bound)
        rows += _rows("bounds", family, "mpc_preview", preview)
        for seed, value in enumerate((1.10, 1.12, 1.15, 1.18, 1.20)):
            rows += _rows("bounds", family, "residual", value, policy=f"seed{seed}")
    return pd.DataFrame(rows)


def test_summary_finds_the_best_law_per_family_and_the_ratios():
    per = A.family_ratios(_frame())
    figures = A.summary(per, [v for v in A.VARIANTS if v.key == "residual"])
    best = {(r["suite"], r["family"]): (r["key"], r["ratio"]) for r in figures["best_classic"]}
    assert best[("benchmark", "f1")] == ("skyhook@1000", pytest.approx(1.1))
    assert best[("benchmark", "f2")] == ("skyhook@10000", pytest.approx(1.08))
    cell = figures["variants"]["residual"]["benchmark/thesis"]
    assert cell["seeds"] == 5
    assert cell["vs_best_classic"][0] == pytest.approx(1.02)  # IQM of 1.00 ... 1.04
    assert cell["vs_best_classic"][1] <= 1.02 <= cell["vs_best_classic"][2]
    assert cell["worst_family_vs_passive"] == pytest.approx(1.08)  # seed 0 on f2
    bounds = figures["variants"]["residual"]["bounds/thesis"]
    fractions = (np.array([1.10, 1.12, 1.15, 1.18, 1.20]) - 1.1) / (1.3 - 1.1)
    assert bounds["headroom_mpc_state"][0] == pytest.approx(iqm(fractions))
    assert bounds["headroom_mpc_preview"][0] == pytest.approx(iqm(fractions * 0.2 / 0.4))


def test_a_failed_episode_scores_zero():
    df = _frame()
    df.loc[(df.key == "residual") & (df.policy == "seed4") & (df.family == "f1"), "failure"] = "runaway"
    per = A.family_ratios(df)
    row = per[(per.key == "residual") & (per.policy == "seed4") & (per.family == "f1")].iloc[0]
    assert row.ratio == 0.0 and row.failed == 2
    figures = A.summary(per, [v for v in A.VARIANTS if v.key == "residual"])
    assert figures["variants"]["residual"]["benchmark/thesis"]["failed"] == 2


def test_every_variant_names_its_item_and_the_markdown_marks_beats():
    assert len({v.key for v in A.VARIANTS}) == len(A.VARIANTS)
    assert {"a", "b", "c", "d", "e", "f", "g"} <= {v.letter for v in A.VARIANTS}
    per = A.family_ratios(_frame())
    variants = [v for v in A.VARIANTS if v.key == "residual"]
    text = A.markdown(per, A.summary(per, variants), variants)
    assert text.count("<!-- headline -->") == 2 and "mpc_state" in text
    assert A._ci((1.02, 1.01, 1.03)).endswith("**beats**") and A._ci((0.99, 0.98, 0.995)).endswith("*loses*")
    assert A._ci((1.0, 0.99, 1.01)) == "1.000 [0.990, 1.010]"
