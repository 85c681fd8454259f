"""The learned-controller ablation: which architecture wins, measured on the benchmark's
families, on scenarios outside the training distribution, on other bikes, and against the
upper bounds.

Every variant is a set of trained policy folders (>= 5 seeds, under ``agents/policies``); each
is evaluated with the registry's policy factory, as the benchmark runs it, beside the baselines
run on the same episodes: the passive base, the regenerated and the thesis's tables, and every
classic semi-active law at 100 Hz, 1 kHz and the physics rate (in the kernel, :mod:`ridegym.physics.laws`).
The suites (:data:`EVALUATIONS`):

* ``benchmark``: the benchmark's families (``ridegym/envs/suite_files/benchmark.yaml``);
* ``ood``: ``ridegym/envs/suite_files/ood.yaml`` (other speeds, a rough road, other brake programmes,
  fast steps, 15 s rides), on the thesis's bike and on two others (:data:`BIKES`);
* ``bounds``: the bound table's 3 s scenarios (:func:`ridegym.agents.bounds.bound_scenarios`) with the
  model-predictive controllers ``mpc_state`` and the clairvoyant ``mpc_preview``.

Scores (:func:`summary`): per seed and family, the mean average grip index (0 for a failed
episode) over the passive base's; against the best classic law of that family (the best law at
its best rate, chosen per family after the fact, which favours the classic laws), and against the
regenerated table. Seed-level results are the interquartile mean with its 95 % bootstrap
interval (:mod:`ridegym.agents.stats`); a variant "beats" a baseline only where the interval's low end
is above 1. The headroom fraction on the bound scenarios is ``(learned - best classic) /
(bound - best classic)``, per scenario, averaged.

    python scripts/ablation.py --markdown docs/ABLATION.md
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd
from ridegym.agents.benchmark_runs import POLICY_DIR, ratios_to_passive, run_job
from ridegym.agents.bounds import bound_scenarios
from ridegym.agents.stats import iqm_interval

from ridegym.controllers.policy_format import read_policy_folder
from ridegym.controllers.registry import RunSettings
from ridegym.envs.suites import BUILTIN_SUITE, load_suite
from ridegym.physics.params import VehicleParams
from ridegym.physics.scenarios import Scenario
from ridegym.physics.settings import delay_label

__all__ = ["Variant", "VARIANTS", "BIKES", "EVALUATIONS", "CLASSIC_LAWS", "CLASSIC_RATES_HZ", "OOD_SUITE",
           "reference_controllers", "ablation_jobs", "run_ablation", "family_ratios", "summary", "markdown"]

ABLATION_DIR = POLICY_DIR / "ablation"
OOD_SUITE = BUILTIN_SUITE.parent / "ood.yaml"
DELAY_MS, DELAY_MODEL = 3, "command"  # the ablation's delay configuration (the physical 3 ms valve)
CLASSIC_LAWS = ("skyhook", "skyhook_continuous", "groundhook", "groundhook_continuous", "hybrid",
                "hybrid_continuous", "add")
CLASSIC_RATES_HZ = (100, 1000, 10000)
BOUNDS = ("mpc_state", "mpc_preview")
#: bikes of the out-of-distribution runs (the policies were trained on "thesis")
BIKES: dict[str, VehicleParams | None] = {
    "thesis": None,
    "knock_hill_2013": VehicleParams.preset("knock_hill_2013"),
    "heavy_rider": VehicleParams(sprung_mass_kg=200.0),  # 40 kg more on the springs
}
#: (suite, bike, delay ms, delay model) evaluated: every variant at the ablation's delay; the
#: shipped kinds (variants whose folders are ``*_delay3ms_command_*``) also at the other delay
#: configurations, with the policies trained at those
EVALUATIONS: tuple[tuple[str, str, int, str], ...] = (
    ("benchmark", "thesis", 3, "command"), ("ood", "thesis", 3, "command"), ("ood", "knock_hill_2013", 3, "command"),
    ("ood", "heavy_rider", 3, "command"), ("bounds", "thesis", 3, "command"),
    ("benchmark", "thesis", 0, "command"), ("ood", "thesis", 0, "command"),
    ("benchmark", "thesis", 3, "thesis"), ("ood", "thesis", 3, "thesis"),
)
SHIPPED_AT = "delay3ms_command"  # how a shipped kind's folder names its delay configuration


def evaluation_label(bike: str, delay_ms: int, delay_model: str) -> str:
    """The ``bike`` column of an evaluation: the bike, and the delay when not the ablation's."""
    return bike if (delay_ms, delay_model) == (DELAY_MS, DELAY_MODEL) else f"{bike}, {delay_label(delay_ms, delay_model)}"


def _folders_at(variant: Variant, delay_ms: int, delay_model: str) -> str | None:
    """The variant's folder glob at a delay configuration (None: trained at the ablation's only)."""
    if (delay_ms, delay_model) == (DELAY_MS, DELAY_MODEL):
        return variant.folders
    if variant.folders.startswith("ablation/") or SHIPPED_AT not in variant.folders:
        return None
    return variant.folders.replace(SHIPPED_AT, "delay0ms" if delay_ms == 0 else f"delay{delay_ms}ms_{delay_model}")


@dataclass(frozen=True)
class Variant:
    """One architecture: ``letter`` of the issue's list, what it changes, its policy folders
    (a glob relative to ``agents/policies``)."""

    key: str
    letter: str
    what: str
    folders: str


VARIANTS: tuple[Variant, ...] = (
    Variant("ppo", "a", "PPO as shipped: the four coefficients at 100 Hz", "ppo_delay3ms_command_seed*"),
    Variant("gains", "b", "PPO at 100 Hz scaling the gains and off values of skyhook (two-state) run at 1 kHz "
            "in the kernel", "ablation/gains_3ms_command/seed*"),
    Variant("residual", "c", "PPO at 100 Hz: a factor in [1/4, 4] on each of the 4 coefficients of skyhook "
            "(two-state) run at 1 kHz (shipped: `ppo_residual_*`)", "ppo_residual_delay3ms_command_seed*"),
    Variant("residual_10khz", "c", "(c) on skyhook run at the physics rate (10 kHz), the best classic law on most "
            "families", "ablation/residual10k_3ms_command/seed*"),
    Variant("history", "d", "(c) with the 3 previous observations appended (frame stack)",
            "ablation/history3_residual_3ms_command/seed*"),
    Variant("wide_residual", "e", "(c) trained on training_wide: speeds 5-55 m/s, roads A-D, brakes 1-18 bar "
            "from panic to slow onsets, banks to 55 deg", "ablation/wide_residual_3ms_command/seed*"),
    Variant("wide_ppo", "e", "(a) trained on training_wide", "ablation/wide_3ms_command/seed*"),
    Variant("tuned", "f", "(c) with the hyperparameters of `ridegym tune` (16 trials of 200k steps)",
            "ablation/tuned_residual_3ms_command/seed*"),
    Variant("preview", "g", "(c) with the wheelbase preview: the front's travel rate and wheel velocity at the "
            "instants whose road the rear meets now and in the next 2 control steps",
            "ablation/preview_residual_3ms_command/seed*"),
    Variant("distilled", "-", "mpc_state distilled into a sensor policy at 100 Hz: behaviour cloning with 2 DAgger "
            "rounds, 180 MPC episodes of 3 s on the thesis's bike, sensors + 3 past observations + wheelbase preview "
            "(`agents/distill.py`)", "ablation/distilled_3ms_command/seed*"),
    Variant("distilled_bikes", "e", "(distilled) recorded on bikes drawn around the thesis's: sprung mass, spring and "
            "tyre rates each x [0.7, 1.3] (rider mass and spring rates randomised; shipped: `mpc_distilled_*`)",
            "mpc_distilled_delay3ms_command_seed*"),
)


def variant_folders(variant: Variant, policy_dir: Path = POLICY_DIR) -> list[Path]:
    """The variant's policy folders (those holding a card), sorted."""
    return sorted(p for p in policy_dir.glob(variant.folders) if (p / "card.json").is_file())


@cache
def _suite(name: str) -> tuple[tuple[str, Scenario], ...]:
    if name == "benchmark":
        return tuple(load_suite(BUILTIN_SUITE))
    if name == "ood":
        return tuple(load_suite(OOD_SUITE))
    if name == "bounds":  # one family per scenario: the headroom is taken scenario by scenario
        return tuple((s.name, s) for s in bound_scenarios())
    raise ValueError(f"unknown ablation suite {name!r}")


def reference_controllers(suite: str, delay_ms: int, delay_model: str,
                          classic_rates_hz: Sequence[int] = CLASSIC_RATES_HZ) -> list[dict]:
    """What every learned policy is measured against in an evaluation: the passive base, the
    thesis's and the regenerated tables, the classic laws at each rate, and on the ``bounds``
    suite the MPC bounds (job dicts: registry ``name``, ``control_hz``, ``key``)."""
    thesis_table, regenerated_table = RunSettings(damper_delay_ms=delay_ms, delay_model=delay_model).table_names
    controllers = [dict(name="passive_base", control_hz=100, key="passive_base"),
                   dict(name=regenerated_table, control_hz=100, key="regenerated_table"),
                   dict(name=thesis_table, control_hz=100, key="thesis_table")]
    controllers += [dict(name=law, control_hz=hz, key=f"{law}@{hz}") for law in CLASSIC_LAWS for hz in classic_rates_hz]
    if suite == "bounds":
        controllers += [dict(name=b, control_hz=100, key=b) for b in BOUNDS]
    return controllers


def ablation_jobs(variants: Sequence[Variant] = VARIANTS,
                  evaluations: Sequence[tuple[str, str, int, str]] = EVALUATIONS,
                  policy_dir: Path = POLICY_DIR, classic_rates_hz: Sequence[int] = CLASSIC_RATES_HZ) -> list[dict]:
    """One job per (evaluation, controller): the baselines, the bounds (``bounds`` suite only)
    and every policy folder of every variant evaluated there; a variant without folders is skipped."""
    jobs = []
    for suite, bike, ms, model in evaluations:
        controllers = reference_controllers(suite, ms, model, classic_rates_hz)
        for v in variants:
            pattern = _folders_at(v, ms, model)
            for folder in ([] if pattern is None else variant_folders(replace(v, folders=pattern), policy_dir)):
                card = read_policy_folder(folder).card  # verified before any setting is read
                controllers.append(dict(name="ppo_3ms_command", control_hz=int(card["settings"]["control_hz"]),
                                        policy=str(folder), key=v.key))
        label = evaluation_label(bike, ms, model)
        jobs += [c | dict(delay_ms=ms, delay_model=model, suite=suite, bike=label, bike_params=bike) for c in controllers]
    return jobs


def _run(job: dict) -> list[dict]:
    """One job's episode rows, labelled with its suite, bike (and delay) label and key."""
    spec = dict(job, params=BIKES[job["bike_params"]])
    rows = run_job(spec, list(_suite(job["suite"])))
    for row in rows:
        row |= {"suite": job["suite"], "bike": job["bike"], "key": job["key"]}
    return rows


def run_ablation(jobs: Sequence[dict], workers: int = 2, backend: str = "process", progress: bool = True) -> pd.DataFrame:
    """Every job through :func:`ridegym.agents.parallel.parallel_map`; one row per episode."""
    from ridegym.agents.parallel import parallel_map

    rows: list[dict] = []
    # forkserver: a policy job loads onnxruntime, which must not be forked from a parent using threads
    for _, part in parallel_map(_run, list(jobs), backend=backend, workers=workers, progress=progress,
                                desc="ablation", start_method="forkserver"):
        rows += part
    return pd.DataFrame(rows)


def family_ratios(df: pd.DataFrame) -> pd.DataFrame:
    """Per (suite, bike, family, key, policy): the mean score over the family's episodes over the
    passive base's (``ratio``), and the failed episodes behind it."""
    return ratios_to_passive(df, ["suite", "bike", "family", "key", "policy"], who="key", context=("suite", "bike"))


def _classic_keys() -> list[str]:
    return [f"{law}@{hz}" for law in CLASSIC_LAWS for hz in CLASSIC_RATES_HZ]


def summary(per: pd.DataFrame, variants: Sequence[Variant] = VARIANTS) -> dict:
    """The ablation's figures (module docstring) from :func:`family_ratios`: per variant and
    (suite, bike), seed-level IQM [95 % interval] of learned / best classic law, learned /
    regenerated table, and the worst family's learned / passive base; the headroom fractions on
    the bound scenarios; the best classic law per family."""
    ref = per[per.policy == ""].set_index(["suite", "bike", "family", "key"])["ratio"]
    classic = per[per.key.isin(_classic_keys())]
    best_idx = classic.groupby(["suite", "bike", "family"])["ratio"].idxmax()
    best = classic.loc[best_idx].set_index(["suite", "bike", "family"])[["key", "ratio"]]
    out: dict = {"best_classic": best.reset_index().to_dict("records"), "variants": {}}
    for v in variants:
        mine = per[per.key == v.key]
        if mine.empty:
            continue
        entry: dict = {}
        for (suite, bike), part in mine.groupby(["suite", "bike"]):
            seeds = part.groupby("policy")
            vs_best, vs_regen, worst, failed = [], [], [], 0
            for _, fam in seeds:
                idx = list(zip(fam.suite, fam.bike, fam.family))
                b = best.loc[idx, "ratio"].to_numpy()
                regen = np.array([ref.loc[(s, k, f, "regenerated_table")] for s, k, f in idx])
                vs_best.append(float(np.mean(fam.ratio.to_numpy() / b)))
                vs_regen.append(float(np.mean(fam.ratio.to_numpy() / regen)))
                worst.append(float(fam.ratio.min()))
                failed += int(fam.failed.sum())
            cell = {"seeds": len(vs_best), "vs_best_classic": iqm_interval(vs_best), "vs_regenerated": iqm_interval(vs_regen),
                    "worst_family_vs_passive": float(min(worst)), "failed": failed}
            if suite == "bounds":
                for bound in BOUNDS:
                    fractions = []
                    for _, fam in seeds:
                        idx = list(zip(fam.suite, fam.bike, fam.family))
                        b = best.loc[idx, "ratio"].to_numpy()
                        top = np.array([ref.loc[(s, k, f, bound)] for s, k, f in idx])
                        fractions.append(float(np.mean((fam.ratio.to_numpy() - b) / (top - b))))
                    cell[f"headroom_{bound}"] = iqm_interval(fractions)
            entry[f"{suite}/{bike}"] = cell
        out["variants"][v.key] = entry
    return out


def _ci(t: Sequence[float]) -> str:
    mid, lo, hi = t
    mark = " **beats**" if lo > 1.0 else (" *loses*" if hi < 1.0 else "")
    return f"{mid:.3f} [{lo:.3f}, {hi:.3f}]{mark}"


def _frac(t: Sequence[float]) -> str:
    mid, lo, hi = t
    return f"{100 * mid:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


def _headroom(per: pd.DataFrame, figures: dict, variants: Sequence[Variant]) -> list[str]:
    """The headroom table and the bound scenarios' reference figures."""
    md: list[str] = []
    md += ["", "## Headroom captured on the bound scenarios (3 s, 3 ms command): (learned - best classic) / "
           "(bound - best classic), mean over the scenarios, IQM over seeds [95 % interval]", "",
           "| variant | of mpc_state's headroom | of mpc_preview's (clairvoyant) headroom |", "|---|---|---|"]
    for v in variants:
        c = figures["variants"].get(v.key, {}).get("bounds/thesis")
        if c is not None:
            md.append(f"| {v.key} | {_frac(c['headroom_mpc_state'])} | {_frac(c['headroom_mpc_preview'])} |")
    ref = per[per.policy == ""].set_index(["suite", "bike", "family", "key"])["ratio"]
    best = {(r["suite"], r["bike"], r["family"]): r for r in figures["best_classic"]}
    md += ["", "Reference figures on the bound scenarios (relative to the passive base):", "",
           "| scenario | best classic law | best classic | mpc_state | mpc_preview |", "|---|---|---|---|---|"]
    for (s, b, f), r in sorted(best.items()):
        if s == "bounds":
            md.append(f"| {f} | {r['key']} | {r['ratio']:.3f} | {ref.loc[(s, b, f, 'mpc_state')]:.3f} | "
                      f"{ref.loc[(s, b, f, 'mpc_preview')]:.3f} |")
    return md


def markdown(per: pd.DataFrame, figures: dict, variants: Sequence[Variant] = VARIANTS,
             cards: dict[str, list[dict]] | None = None) -> str:
    """The ablation's tables (docs/ABLATION.md's generated part)."""
    cards = cards or {}
    md = ["## Variants (trained at the 3 ms damper delay, command model; the PPO variants 600k steps on 8 envs)", "",
          "| variant | issue item | what changes | seeds | training wall time per seed [s] |", "|---|---|---|---|---|"]
    for v in variants:
        cs = cards.get(v.key, [])
        wall = f"{np.mean([c['wall_time_s'] for c in cs]):.0f}" if cs else "-"
        md.append(f"| {v.key} | ({v.letter}) | {v.what} | {len(cs)} | {wall} |")
    evaluations = [(s_, evaluation_label(b, ms, m)) for s_, b, ms, m in EVALUATIONS]
    md += ["", "<!-- headline -->"]
    for column, title in (("vs_best_classic", "learned / best classic law at its best rate (chosen per family)"),
                          ("vs_regenerated", "learned / regenerated table")):
        md += ["", f"## {title}: IQM over seeds [95 % bootstrap interval], mean over the families", "",
               "| variant | " + " | ".join(f"{s} / {b}" for s, b in evaluations) + " |",
               "|---|" + "---|" * len(evaluations)]
        for v in variants:
            entry = figures["variants"].get(v.key)
            if entry is None:
                continue
            cells = [(_ci(entry[f"{s}/{b}"][column]) if f"{s}/{b}" in entry else "-") for s, b in evaluations]
            md.append(f"| {v.key} | " + " | ".join(cells) + " |")
    md += _headroom(per, figures, variants) + ["", "<!-- headline -->"]
    md += ["", "## Worst family (learned / passive base, lowest seed) and failed episodes (all seeds)", "",
           "| variant | " + " | ".join(f"{s} / {b}" for s, b in evaluations) + " |", "|---|" + "---|" * len(evaluations)]
    for v in variants:
        entry = figures["variants"].get(v.key)
        if entry is None:
            continue
        cells = []
        for s, b in evaluations:
            c = entry.get(f"{s}/{b}")
            failed = f" ({c['failed']} failed)" if c is not None and c["failed"] else ""
            cells.append("-" if c is None else f"{c['worst_family_vs_passive']:.3f}" + failed)
        md.append(f"| {v.key} | " + " | ".join(cells) + " |")
    return "\n".join(md) + "\n"


def family_table(per: pd.DataFrame, figures: dict, key: str) -> str:
    """Per family: the best classic law and its ratio, variant ``key``'s IQM ratio, and the two's
    seed-level ratio with its interval."""
    best = {(r["suite"], r["bike"], r["family"]): r for r in figures["best_classic"]}
    mine = per[per.key == key]
    md = [f"## {key} by family (relative to the passive base; learned / best classic per seed, IQM [95 % interval])", "",
          "| suite / bike | family | best classic law | best classic | learned (IQM) | learned / best classic |",
          "|---|---|---|---|---|---|"]
    for (s, b, f), fam in mine.groupby(["suite", "bike", "family"]):
        r = best[(s, b, f)]
        ratios = fam.ratio.to_numpy()
        md.append(f"| {s} / {b} | {f} | {r['key']} | {r['ratio']:.3f} | {iqm_interval(ratios)[0]:.3f} | "
                  f"{_ci(iqm_interval(ratios / r['ratio']))} |")
    return "\n".join(md) + "\n"
