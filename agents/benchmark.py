"""The scripted benchmark: every controller over the thesis's studies and held-out scenarios.

Families (scenarios from :func:`ridegym.study` and the held-out split of the training sampler):

=============== ========================================================= ======
family          scenarios                                                 count
=============== ========================================================= ======
step            0.1 m step, rise 0.20 s ... 0.04 s (thesis 4.6.4 / 4.8.1)  17
random_roads    thesis roads 1-6 as ISO 8608 class B, seeds 1-6            6
braking         road 2, 0-14 bar (thesis 4.8.6)                            15
banking         road 2, 0-50 deg (thesis 4.8.8)                            6
bank_brake      road 2, bank 0-50 deg x brake 0-14 bar (App. B / D grid)   90
held_out        random scenarios from seeds never trained on               32
=============== ========================================================= ======

Each controller runs at each damper delay (0 and 3 ms) and, for feedback controllers, at each
control rate; a row of the result is one (controller, delay, rate, scenario) episode with the
thesis's indexes. ``quick=True`` keeps two scenarios per family (the CI variant).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ridegym.episodes import EnvSettings
from ridegym.evaluation import evaluate_controllers
from ridegym.files import atomic_write_bytes
from ridegym.scenarios import Scenario, TrainingSampler, study

__all__ = ["BenchmarkConfig", "benchmark_suite", "controller_specs", "run_benchmark", "summarise", "POLICY_DIR"]

POLICY_DIR = Path(__file__).resolve().parent / "policies"
BENCHMARK_SEED = 8_608  # held-out benchmark scenarios (not the training evaluation seed)
FEEDBACK = ("skyhook", "groundhook", "hybrid", "hybrid_continuous", "add")


@dataclass
class BenchmarkConfig:
    out_dir: str = "results"
    quick: bool = False
    delays_ms: tuple[int, ...] = (0, 3)
    control_rates_hz: tuple[int, ...] = (100, 1000)
    held_out_count: int = 32
    workers: int = 2
    backend: str = "process"  # ridegym.parallel backend: serial | process | ray
    address: str | None = None  # Ray only: None (local) | "auto" | "ray://HOST:PORT"
    policy_dir: str = str(POLICY_DIR)
    controllers: tuple[str, ...] = field(default_factory=tuple)  # empty: all


def benchmark_suite(quick: bool = False, held_out_count: int = 32) -> list[tuple[str, Scenario]]:
    """(family, scenario) pairs of the benchmark."""
    rng = np.random.default_rng(BENCHMARK_SEED)
    sampler = TrainingSampler(split="held_out")
    families = {
        "step": study("step_sweep"),
        "random_roads": study("random_roads"),
        "braking": study("braking_sweep"),
        "banking": study("banking_sweep"),
        "bank_brake": study("bank_brake_grid"),
        "held_out": [sampler.sample(rng).replace(name=f"held_out_{i}") for i in range(held_out_count)],
    }
    out = []
    for family, scenarios in families.items():
        if quick:
            scenarios = [scenarios[0], scenarios[-1]]
        out += [(family, s) for s in scenarios]
    return out


def _ppo_folders(policy_dir: Path, delay_ms: int) -> list[Path]:
    return sorted(p for p in policy_dir.glob(f"ppo_delay{delay_ms}ms_seed*") if (p / "policy.zip").is_file())


def controller_specs(config: BenchmarkConfig) -> list[dict]:
    """Jobs: one per (controller, delay, control rate)."""
    specs = []
    names = ["passive_base", "passive_thesis_road2", "thesis_lookup_0ms", "thesis_lookup_3ms",
             "regenerated_lookup_0ms", "regenerated_lookup_3ms", *FEEDBACK]
    policy_dir = Path(config.policy_dir)
    for delay in config.delays_ms:
        for name in names:
            rates = config.control_rates_hz if name in FEEDBACK else (100,)
            specs += [dict(name=name, delay_ms=delay, control_hz=r) for r in rates]
        for train_delay in (0, 3):
            for folder in _ppo_folders(policy_dir, train_delay):
                card = json.loads((folder / "card.json").read_text())
                specs.append(dict(name=f"ppo_{train_delay}ms", delay_ms=delay,
                                  control_hz=int(card["settings"]["control_hz"]), policy=str(folder)))
    if config.controllers:
        specs = [s for s in specs if s["name"] in config.controllers]
    return specs


def _factory(spec: dict) -> Callable[[], object]:
    from . import lookup, passive, semi_active

    name = spec["name"]
    simple = {
        "passive_base": passive.PassiveController.thesis_base,
        "passive_thesis_road2": passive.PassiveController.thesis_road2_optimum,
        "thesis_lookup_0ms": lambda: lookup.ThesisLookupTable(delay_ms=0),
        "thesis_lookup_3ms": lambda: lookup.ThesisLookupTable(delay_ms=3),
        "regenerated_lookup_0ms": lambda: lookup.RegeneratedLookupTable(0),
        "regenerated_lookup_3ms": lambda: lookup.RegeneratedLookupTable(3),
        "skyhook": semi_active.Skyhook,
        "groundhook": semi_active.Groundhook,
        "hybrid": semi_active.HybridSkyhookGroundhook,
        "hybrid_continuous": lambda: semi_active.HybridSkyhookGroundhook(form="continuous"),
        "add": semi_active.AccelerationDrivenDamper,
    }
    if name in simple:
        # every baseline is stateless: one instance serves all slots through its act_batch
        instance = simple[name]()
        return lambda: instance
    if name.startswith("ppo_"):
        from .ppo import PPOController

        controller = PPOController.load(spec["policy"])
        return lambda: controller  # stateless; one instance serves every slot (batched act)
    raise ValueError(f"unknown controller {name!r}")


def run_job(spec: dict, suite: list[tuple[str, Scenario]]) -> list[dict]:
    """Evaluate one controller spec over the suite; rows of metrics."""
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    settings = EnvSettings(damper_delay_s=spec["delay_ms"] / 1000.0, control_hz=spec["control_hz"])
    t0 = time.perf_counter()
    # scenarios of unequal duration run in separate batches so each batch ends together
    rows = []
    by_duration: dict[float, list[int]] = {}
    for k, (_, s) in enumerate(suite):
        by_duration.setdefault(s.duration_s, []).append(k)
    factory = _factory(spec)
    results: list[dict | None] = [None] * len(suite)
    for idx in by_duration.values():
        for k, m in zip(idx, evaluate_controllers(factory, [suite[k][1] for k in idx], settings)):
            results[k] = m
    elapsed = time.perf_counter() - t0
    for (family, scenario), m in zip(suite, results):
        row = {"controller": spec["name"], "policy": Path(spec.get("policy", "")).name, "delay_ms": spec["delay_ms"],
               "control_hz": spec["control_hz"], "family": family, "scenario": scenario.name}
        row |= {k: v for k, v in m.items() if k != "scenario"}
        rows.append(row)
    for row in rows:
        row["job_time_s"] = elapsed
    return rows


def run_benchmark(config: BenchmarkConfig, progress: bool = True) -> pd.DataFrame:
    """Run every job through :func:`ridegym.parallel.parallel_map` (``config.backend``,
    ``config.workers``, ``config.address``) and return one row per episode."""
    from functools import partial

    from ridegym.parallel import parallel_map

    suite = benchmark_suite(config.quick, config.held_out_count)
    specs = controller_specs(config)
    rows: list[dict] = []
    # forkserver: a PPO job loads torch, which must not be forked from a parent that has used it
    for _, part in parallel_map(partial(run_job, suite=suite), specs, backend=config.backend, workers=config.workers,
                                address=config.address, progress=progress, desc="benchmark", start_method="forkserver"):
        rows += part
    df = pd.DataFrame(rows)
    return df.sort_values(["controller", "policy", "delay_ms", "control_hz", "family", "scenario"]).reset_index(drop=True)


def summarise(df: pd.DataFrame) -> pd.DataFrame:
    """Mean average grip index per (controller, delay, rate) and family, relative to passive base
    at the same delay (base = 1.00); PPO seeds averaged, with their spread (max - min)."""
    df = df.assign(policy=df["policy"].fillna("").astype(str))
    per = (df.groupby(["controller", "policy", "delay_ms", "control_hz", "family"])["average_grip_index"]
             .mean().reset_index())
    base = per[per.controller == "passive_base"].set_index(["delay_ms", "family"])["average_grip_index"]
    per["ratio"] = per.apply(lambda r: r.average_grip_index / base.loc[(r.delay_ms, r.family)], axis=1)
    seeds = per.groupby(["controller", "delay_ms", "control_hz", "family"])["ratio"]
    table = seeds.mean().unstack("family")
    spread = (seeds.max() - seeds.min()).unstack("family")
    table["all"] = table.mean(axis=1)
    spread["all"] = spread.mean(axis=1)
    n_policies = per.groupby(["controller", "delay_ms", "control_hz"])["policy"].nunique()
    table["seeds"] = n_policies
    table["spread_held_out"] = spread.get("held_out", np.nan)
    return table.reset_index()


def write_outputs(df: pd.DataFrame, config: BenchmarkConfig, wall_s: float) -> pd.DataFrame:
    """CSV, Markdown summary and plots into ``config.out_dir`` (each file written whole)."""
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / "benchmark.csv", df.to_csv(index=False).encode())
    table = summarise(df)
    families = [c for c in ("step", "random_roads", "braking", "banking", "bank_brake", "held_out") if c in table]
    md = ["| controller | delay ms | control Hz | " + " | ".join(families) + " | all | seeds | held-out spread |",
          "|" + "---|" * (len(families) + 6)]
    for _, r in table.iterrows():
        cells = [f"{r[f]:.3f}" for f in families]
        md.append(f"| {r.controller} | {r.delay_ms} | {r.control_hz} | " + " | ".join(cells)
                  + f" | {r['all']:.3f} | {int(r.seeds) if r.seeds else '-'} | {r.spread_held_out:.3f} |")
    text = "\n".join(md) + "\n"
    meta = {"config": asdict(config), "wall_time_s": round(wall_s, 1), "episodes": len(df)}
    atomic_write_bytes(out / "summary.md", (text + f"\n<!-- {json.dumps(meta)} -->\n").encode())
    _plots(df, out)
    return table


def target_report(table: pd.DataFrame, delay_ms: int = 3) -> str:
    """The PPO targets of the benchmark, computed from the summary table at ``delay_ms``."""
    part = table[table.delay_ms == delay_ms].set_index(["controller", "control_hz"])
    families = [f for f in ("step", "random_roads", "braking", "banking", "bank_brake", "held_out") if f in table]
    ppo_name = f"ppo_{delay_ms}ms"
    if ppo_name not in part.index.get_level_values(0):
        return ""
    ppo = part.loc[ppo_name].iloc[0]
    regen = part.loc[f"regenerated_lookup_{delay_ms}ms"].iloc[0]
    thesis = part.loc[f"thesis_lookup_{delay_ms}ms"].iloc[0]
    laws = part[part.index.get_level_values(0).isin(FEEDBACK)]
    lines = [f"### PPO targets at {delay_ms} ms damper delay (PPO at 100 Hz control, {int(ppo.seeds)} seeds)", "",
             "| family | PPO / regenerated table (target 1.05) | PPO / thesis table (target 1.10) "
             "| PPO / best classic law (target > 1) | best classic law |", "|---|---|---|---|---|"]
    for f in families:
        best = laws[f].idxmax()
        lines.append(f"| {f} | {ppo[f] / regen[f]:.3f} | {ppo[f] / thesis[f]:.3f} | {ppo[f] / laws[f].max():.3f} | "
                     f"{best[0]} at {best[1]} Hz |")
    return "\n".join(lines) + "\n"


def write_results_doc(table_md: str, config: BenchmarkConfig, wall_s: float, n_episodes: int,
                      doc_path: Path, figure_dir: Path, notes: str = "") -> None:
    """docs/RESULTS.md: the summary table, the plots (copied beside it) and the command."""
    import shutil

    figure_dir.mkdir(parents=True, exist_ok=True)
    out = Path(config.out_dir)
    shutil.copyfile(out / "benchmark.csv", doc_path.parent / "benchmark_results.csv")
    figures = []
    for png in sorted(out.glob("*.png")):
        target = figure_dir / f"results_{png.name}"
        shutil.copyfile(png, target)
        figures.append(target)
    rel = [f.relative_to(doc_path.parent) for f in figures]
    lines = [
        "# Benchmark results",
        "",
        "Made by `python scripts/benchmark.py --docs` "
        f"({n_episodes} episodes, {wall_s:.0f} s wall time on 2 cores). Average grip index of each controller",
        "relative to the thesis's base passive setting (2.5 / 3.0 N s/mm) at the same damper delay, by",
        "scenario family (mean over the family's scenarios; `all` is the mean of the families). PPO rows",
        "average the shipped seeds; `held-out spread` is their max - min on the held-out family.",
        "Per-episode figures: `docs/benchmark_results.csv` (a copy of `results/benchmark.csv`).",
        "PPO training (throughput, wall time until each baseline was passed, seed spread):",
        "`docs/ppo_training.md`, made by `python scripts/policy_report.py --markdown docs/ppo_training.md`.",
        "Semi-active laws run at 100 and 1000 Hz; PPO, the tables and passive settings at 100 Hz.",
        "",
        table_md,
        notes,
        target_report(summarise(pd.read_csv(out / "benchmark.csv", keep_default_na=False))),
        "",
        "## Plots",
        "",
    ]
    lines += [f"![{r.stem}]({r.as_posix()})" for r in rel]
    atomic_write_bytes(doc_path, ("\n".join(lines) + "\n").encode())


def _save(fig, path: Path) -> None:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())


def _plots(df: pd.DataFrame, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    df = df[df.control_hz == df.groupby("controller").control_hz.transform("min")]  # one rate per controller
    shown = ["passive_base", "thesis_lookup_0ms", "thesis_lookup_3ms", "regenerated_lookup_0ms",
             "regenerated_lookup_3ms", "groundhook", "ppo_0ms", "ppo_3ms"]
    # grip against brake pressure for each bank angle (thesis Figures 4-72 to 4-78)
    grid = df[df.family == "bank_brake"].copy()
    if not grid.empty:
        grid["bank_deg"] = grid.scenario.str.extract(r"bank_(\d+)deg").astype(float)
        grid["brake_bar"] = grid.scenario.str.extract(r"brake_(\d+)bar").astype(float)
        for delay in sorted(grid.delay_ms.unique()):
            banks = sorted(grid.bank_deg.unique())
            fig, axes = plt.subplots(1, len(banks), figsize=(3.2 * len(banks), 3.2), sharey=True, squeeze=False)
            for ax, bank in zip(axes[0], banks):
                part = grid[(grid.delay_ms == delay) & (grid.bank_deg == bank)]
                for name in shown:
                    sel = part[part.controller == name].groupby("brake_bar").average_grip_index.mean()
                    if len(sel):
                        ax.plot(sel.index, sel.values, marker=".", label=name)
                ax.set_title(f"bank {bank:g} deg")
                ax.set_xlabel("peak brake pressure [bar]")
            axes[0][0].set_ylabel("average grip index")
            axes[0][-1].legend(fontsize=6)
            fig.suptitle(f"grip against brake pressure, damper delay {delay} ms", y=1.04)
            _save(fig, out / f"grip_vs_brake_delay{delay}ms.png")
            plt.close(fig)
    step = df[df.family == "step"].copy()
    if not step.empty:
        step["rise_s"] = step.scenario.str.extract(r"step_([\d.]+)s").astype(float)
        fig, ax = plt.subplots(figsize=(5, 3.5))
        for name in shown:
            sel = step[(step.controller == name) & (step.delay_ms == 0)].groupby("rise_s").average_grip_index.mean()
            if len(sel):
                ax.plot(sel.index, sel.values, marker=".", label=name)
        ax.set_xlabel("step rise time [s]")
        ax.set_ylabel("average grip index")
        ax.invert_xaxis()
        ax.legend(fontsize=6)
        ax.set_title("grip against step rise time (0 ms delay)")
        _save(fig, out / "grip_vs_rise_time.png")
        plt.close(fig)
    table = summarise(df)
    fams = [c for c in ("step", "random_roads", "braking", "banking", "bank_brake", "held_out") if c in table]
    for delay in sorted(table.delay_ms.unique()):
        part = table[table.delay_ms == delay]
        fig, ax = plt.subplots(figsize=(9, 3.8))
        width = 0.8 / max(1, len(part))
        for j, (_, r) in enumerate(part.iterrows()):
            ax.bar(np.arange(len(fams)) + j * width, [r[f] for f in fams], width, label=f"{r.controller}@{r.control_hz}")
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xticks(np.arange(len(fams)) + 0.4 - width / 2, fams)
        ax.set_ylabel("average grip / passive base")
        ax.set_ylim(0.8, None)
        ax.legend(fontsize=5, ncol=4)
        ax.set_title(f"controllers by scenario family, damper delay {delay} ms")
        _save(fig, out / f"bars_delay{delay}ms.png")
        plt.close(fig)
