"""What the benchmark runs and how it scores an episode.

:class:`BenchmarkConfig` and the suite (:func:`benchmark_suite`) say what runs; :func:`controller_specs`
makes one job per (controller, delay configuration, control rate, policy folder) from the
registry (:mod:`ridegym.controllers.registry`); :func:`run_job` evaluates one over the suite through
the batched engine; :func:`run_benchmark` runs every job through :mod:`ridegym.agents.parallel`.
:func:`scored` and :func:`ratios_to_passive` apply the failure rule (:data:`FAILURE_RULE`). The
report (:mod:`ridegym.agents.benchmark_report`), the outputs and the command
(:mod:`ridegym.agents.benchmark`) and the behaviour probe (:mod:`ridegym.agents.behaviour_probe`)
build on this module.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ridegym.controllers.policy_format import read_policy_folder
from ridegym.controllers.registry import CONTROLLERS, RegisteredController, RunSettings, controller_names, make_controller
from ridegym.envs.episodes import EnvSettings
from ridegym.envs.evaluation import evaluate_controllers
from ridegym.envs.suites import BUILTIN_SUITE, load_suite, quick_selection
from ridegym.physics.metrics import CAPACITY_NAMES, episode_score, is_failed
from ridegym.physics.params import PRESETS, VehicleParams
from ridegym.physics.scenarios import Scenario
from ridegym.physics.settings import DEFAULT_DELAY_MODEL, DEFAULT_GRIP_MEASURE, RideSettings, delay_label

__all__ = ["POLICY_DIR", "BENCHMARK_SEED", "FEEDBACK", "BenchmarkConfig", "delay_configs", "benchmark_suite",
           "LEARNED_KINDS", "learned_name", "policy_name", "controller_specs", "job_factory", "job_settings",
           "duration_batches", "run_job", "run_benchmark",
           "SUMMARY_CAPTION", "summary_caption", "FAILURE_RULE", "scored", "ratios_to_passive"]

POLICY_DIR = Path(__file__).resolve().parent / "policies"
DEFAULT_BIKE = "thesis"  # the bike the benchmark runs on unless told (VehicleParams.preset)


BENCHMARK_SEED = 8_608  # held-out benchmark scenarios (not the training evaluation seed)


#: the classic feedback laws of the benchmark (run at each control rate), from the registry
FEEDBACK = tuple(n for n in controller_names("benchmark") if CONTROLLERS[n].feedback and CONTROLLERS[n].policies is None)


@dataclass
class BenchmarkConfig:
    out_dir: str = "results"
    quick: bool = False
    delays_ms: tuple[int, ...] = (0, 3)
    delay_models: tuple[str, ...] = ("thesis", "command")  # each non-zero delay runs under each
    control_rates_hz: tuple[int, ...] = (100, 1000, 10000)  # classic laws (in the kernel; 10 kHz: the physics rate)
    held_out_count: int | None = None  # None: as the suite file says (built-in: 32)
    workers: int | None = None  # None: what the backend offers (ridegym.agents.parallel.available_cpus; a Ray cluster's CPUs)
    backend: str = "process"  # ridegym.agents.parallel backend: serial | process | ray
    address: str | None = None  # Ray only: None (local) | "HOST:PORT" | "ray://HOST:PORT" | "auto"
    policy_dir: str = str(POLICY_DIR)
    controllers: tuple[str, ...] = field(default_factory=tuple)  # empty: all
    suite: str | None = None  # suite file (ridegym.envs.suites); None: the built-in families
    policies: tuple[str, ...] = field(default_factory=tuple)  # policy folders run besides (named from their cards)
    grip_measure: str = DEFAULT_GRIP_MEASURE  # what an episode is scored by (RideSettings.grip_measure)
    bike: str = DEFAULT_BIKE  # the bike's parameter preset (VehicleParams.preset); policies run as trained

    def __post_init__(self) -> None:
        RideSettings(grip_measure=self.grip_measure)  # validated where the setting is defined
        if not isinstance(self.bike, str) or self.bike not in PRESETS:
            raise ValueError(f"bike: unknown preset {self.bike!r}; known: {', '.join(PRESETS)}")


def delay_configs(config: BenchmarkConfig) -> list[tuple[int, str]]:
    """(delay_ms, delay_model) pairs the benchmark runs: a zero delay once (no delay model applies),
    every other delay under each of ``config.delay_models``."""
    out: list[tuple[int, str]] = []
    for delay in config.delays_ms:
        out += [(delay, DEFAULT_DELAY_MODEL)] if delay == 0 else [(delay, m) for m in config.delay_models]
    return out


def benchmark_suite(quick: bool = False, held_out_count: int | None = None,
                    suite: str | Path | None = None) -> list[tuple[str, Scenario]]:
    """(family, scenario) pairs of the benchmark: the suite file ``suite`` (see
    :mod:`ridegym.envs.suites`), by default the built-in one (the families of the module table).

    ``held_out_count`` replaces the count of the suite's held-out draws (the built-in suite: 32,
    seed ``BENCHMARK_SEED``); ``quick`` keeps the first and last scenario of each family.
    """
    pairs = load_suite(BUILTIN_SUITE if suite is None else suite, held_out_count)
    return quick_selection(pairs) if quick else pairs


def _policy_folders(policy_dir: Path, pattern: str) -> list[Path]:
    return sorted(p for p in policy_dir.glob(pattern) if (p / "card.json").is_file())


LEARNED_KINDS = ("ppo", "ppo_residual", "mpc_distilled")  # registry prefixes of the learned policies (one entry per delay config)


def learned_name(kind: str, delay_ms: float, delay_model: str) -> str:
    """The registry name of the ``kind`` policies trained at that delay configuration."""
    return f"{kind}_0ms" if delay_ms == 0 else f"{kind}_{delay_ms:g}ms_{delay_model}"


def policy_name(card: dict) -> str:
    """The controller name of a policy from its card: its kind (``ppo``, ``ppo_residual``,
    ``ppo_gains``, ``mpc_distilled`` for a distilled one, ``ppo_finetuned`` for PPO started from a
    policy folder, ``sac`` / ``td3`` / ``tqc`` for the off-policy learners) and the delay configuration it was
    trained at, as the registry names them (``ppo_3ms_command``, :func:`learned_name`)."""
    settings = card.get("settings", {})
    mode = settings.get("action_mode", "damping")
    if str(card.get("algo", "")).startswith("BC"):  # behaviour cloning (agents/distill.py)
        kind = "mpc_distilled"
    elif card.get("initialisation") and mode == "damping":  # PPO started from a policy folder (agents/finetune.py)
        kind = "ppo_finetuned"
    elif str(card.get("algo", "PPO")).upper() != "PPO":  # another learner (agents/algorithms.py): sac, td3, tqc
        kind = str(card["algo"]).lower() + ("" if mode == "damping" else f"_{mode}")
    else:
        kind = {"damping": "ppo", "law_residual": "ppo_residual", "law_gains": "ppo_gains"}.get(mode, f"ppo_{mode}")
    delay_ms = 1000.0 * float(settings.get("damper_delay_s", 0.0))
    return learned_name(kind, delay_ms, settings.get("delay_model", "thesis"))  # as PolicyController.delay_model


def _policy_specs(paths: tuple[str, ...]) -> list[tuple[str, str, int]]:
    """(name, folder, control rate) of each policy folder, loaded and verified as the registry
    loads them (ValueError naming the folder's bad file)."""
    from ridegym.controllers.policy import PolicyController

    out = []
    for path in paths:
        policy = PolicyController.load(path)
        out.append((policy_name(policy.card), str(Path(path)), int(policy.control_hz)))
    return out


def controller_specs(config: BenchmarkConfig) -> list[dict]:
    """Jobs: one per (controller, delay, control rate), for the registry's ``"benchmark"``
    controllers (:mod:`ridegym.controllers.registry`); a trained policy runs once per policy folder, at its
    card's control rate. ``config.controllers`` picks by name (ValueError for an unknown one)."""
    names = controller_names("benchmark")
    runnable = names + controller_names("bounds")  # the bounds (MPC) run when asked for by name
    unknown = [n for n in config.controllers if n not in runnable]
    if unknown:
        raise ValueError(f"unknown controller(s) {unknown}; the benchmark's controllers: {', '.join(runnable)}")
    if config.controllers:
        names = [n for n in runnable if n in config.controllers]
    specs: list[dict] = []
    policy_dir = Path(config.policy_dir)
    given = _policy_specs(config.policies)
    replaced = {name for name, _, _ in given}  # a name given by --policy runs those folders only
    for delay, model in delay_configs(config):
        for name in names:
            entry = CONTROLLERS[name]
            if entry.policies is None:
                # the bounds (model-predictive) decide at 100 Hz; classic laws run at every rate
                rates = config.control_rates_hz if entry.feedback and "bounds" not in entry.groups else (100,)
                specs += [dict(name=name, delay_ms=delay, delay_model=model, control_hz=r) for r in rates]
                continue
            for folder in [] if name in replaced else _policy_folders(policy_dir, entry.policies):
                card = read_policy_folder(folder).card  # verified before any setting is read
                specs.append(dict(name=name, delay_ms=delay, delay_model=model,
                                  control_hz=int(card["settings"]["control_hz"]),
                                  policy=str(folder)))
        specs += [dict(name=name, delay_ms=delay, delay_model=model, control_hz=hz, policy=folder)
                  for name, folder, hz in given]
    if config.grip_measure != DEFAULT_GRIP_MEASURE:
        specs = [spec | {"grip_measure": config.grip_measure} for spec in specs]
    if config.bike != DEFAULT_BIKE:
        params = VehicleParams.preset(config.bike)
        specs = [spec | {"bike": config.bike, "params": params} for spec in specs]
    return specs


def job_factory(spec: dict) -> Callable[[], RegisteredController]:
    """The controller factory of a job: the registry's, for the job's delay, rate and policy."""
    name = spec["name"]
    run = RunSettings(damper_delay_ms=spec["delay_ms"], control_hz=spec["control_hz"], policy=spec.get("policy"),
                      delay_model=spec.get("delay_model", DEFAULT_DELAY_MODEL))
    if name not in CONTROLLERS and spec.get("policy"):  # a policy folder of a kind the registry has no entry for
        from ridegym.controllers.policy import PolicyController  # the registry's loader for every policy entry

        policy = PolicyController.load(spec["policy"])
        policy.registry_name = name
        return lambda: policy
    if name in CONTROLLERS and CONTROLLERS[name].stateless:
        instance = make_controller(name, run)  # one instance serves all slots through its act_batch
        return lambda: instance
    return lambda: make_controller(name, run)


def job_settings(spec: dict) -> EnvSettings:
    """The env settings a job's episodes run at: its delay, delay model and control rate, and its
    grip measure and bike where it names them (else the defaults)."""
    return EnvSettings(damper_delay_s=spec["delay_ms"] / 1000.0,
                       delay_model=spec.get("delay_model", DEFAULT_DELAY_MODEL), control_hz=spec["control_hz"],
                       grip_measure=spec.get("grip_measure", DEFAULT_GRIP_MEASURE),
                       **({"params": spec["params"]} if spec.get("params") is not None else {}))


def duration_batches(suite: list[tuple[str, Scenario]]) -> list[list[int]]:
    """The suite's indexes in batches of equal duration (each batch one engine, so its episodes end
    together), in the order of their first scenario."""
    batches: dict[float | None, list[int]] = {}
    for k, (_, s) in enumerate(suite):
        batches.setdefault(s.duration_s, []).append(k)
    return list(batches.values())


def run_job(spec: dict, suite: list[tuple[str, Scenario]]) -> list[dict]:
    """Evaluate one controller spec over the suite; rows of metrics (``failure`` non-empty for an
    episode that failed: it scores 0 in the summary, see :data:`FAILURE_RULE`). ``spec["params"]``
    (optional): the bike's :class:`~ridegym.physics.params.VehicleParams`, default the thesis's;
    ``spec["grip_measure"]`` (optional): the grip measure, default the thesis's (the rows then carry
    its figures and a ``grip_measure`` column)."""
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    model = spec.get("delay_model", DEFAULT_DELAY_MODEL)
    settings = job_settings(spec)
    t0 = time.perf_counter()
    rows = []
    factory = job_factory(spec)
    results: list[dict | None] = [None] * len(suite)
    for idx in duration_batches(suite):
        scenarios = [suite[k][1] for k in idx]
        for k, m in zip(idx, evaluate_controllers(factory, scenarios, settings, name=spec["name"])):
            results[k] = m
    elapsed = time.perf_counter() - t0
    for (family, scenario), metrics in zip(suite, results):
        assert metrics is not None  # every scenario is in one batch
        row = {"controller": spec["name"], "policy": Path(spec.get("policy", "")).name,
               "delay": delay_label(spec["delay_ms"], model), "delay_ms": spec["delay_ms"], "delay_model": model,
               "control_hz": spec["control_hz"], "family": family, "scenario": scenario.name}
        if "bike" in spec:  # a preset other than the thesis's bike (the default's columns as before)
            row["bike"] = spec["bike"]
        row |= {k: v for k, v in metrics.items() if k != "scenario"}
        rows.append(row)
    for row in rows:
        row["job_time_s"] = elapsed
    return rows


def run_benchmark(config: BenchmarkConfig, progress: bool | None = True) -> pd.DataFrame:
    """Run every job through :func:`ridegym.agents.parallel.parallel_map` (``config.backend``,
    ``config.workers``, ``config.address``) and return one row per episode."""
    from functools import partial

    from ridegym.agents.parallel import parallel_map

    suite = benchmark_suite(config.quick, config.held_out_count, config.suite)
    specs = controller_specs(config)
    rows: list[dict] = []
    # forkserver: a PPO job loads torch, which must not be forked from a parent that has used it
    for _, part in parallel_map(partial(run_job, suite=suite), specs, backend=config.backend, workers=config.workers,
                                address=config.address, progress=progress, desc="benchmark", start_method="forkserver"):
        rows += part
    df = pd.DataFrame(rows)
    return df.sort_values(["controller", "policy", "delay", "control_hz", "family", "scenario"]).reset_index(drop=True)


_MEASURE_TITLES = {
    "thesis": "Average grip index",
    "capacity": "Average grip capacity (grip measure `capacity`: the tyres' relaxed, load-sensitive force capacity "
                "over their static capacity)",
}


def summary_caption(grip_measure: str = DEFAULT_GRIP_MEASURE, bike: str = DEFAULT_BIKE) -> str:
    """The caption above the summary table (summary.md, docs/RESULTS.md), naming the grip measure
    the scores are of (and the bike, when not the thesis's)."""
    on_bike = "" if bike == DEFAULT_BIKE else f" on the `{bike}` bike preset (policies as trained on the thesis's),"
    return (
        f"{_MEASURE_TITLES[grip_measure]}{on_bike} relative to the thesis's base passive setting (2.5 / 3.0 N s/mm) "
        "at the same "
        "damper delay and delay model, by scenario family (1.000 = passive base; a failed episode scores 0; `all` = "
        "mean of the families). Rows of learned policies average their seeds (`seeds`); `held-out spread` = their "
        "max - min on the held-out family (`-`: no seeds or no held-out family)."
    )


SUMMARY_CAPTION = summary_caption()
"""The caption above the summary table of the thesis's grip index (the default measure)."""


FAILURE_RULE = (
    "A failed episode (the bike left the road or the model ran away) scores a grip index of 0 in every "
    "average, so a failure never raises a controller's score; a cell's \"(n failed)\" counts the failed "
    "episodes behind it (all seeds), and a cell without a count had none."
)


def scored(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with ``failed`` (bool) and ``score`` (:func:`ridegym.physics.metrics.episode_score`: the
    average grip figure of the measure a row names in ``grip_measure``, the thesis's grip index where
    it names none; 0 for a failed episode)."""
    failure = df["failure"] if "failure" in df else pd.Series("", index=df.index)
    columns = {"failure": failure, "average_grip_index": df["average_grip_index"]}
    columns |= {name: df[name] for name in ("grip_measure", *CAPACITY_NAMES) if name in df}
    rows = pd.DataFrame(columns).to_dict("records")
    return df.assign(failed=np.array([is_failed(m) for m in rows], dtype=bool),
                     score=np.array([episode_score(m) for m in rows], dtype=float))


def ratios_to_passive(df: pd.DataFrame, keys: list[str], who: str = "controller",
                      context: tuple[str, ...] = ("delay",)) -> pd.DataFrame:
    """Per group of ``keys`` (among them ``family``, ``who`` and the ``context`` columns): the mean
    score of its episodes (:func:`scored`: 0 for a failed one), the failed episodes, and ``ratio``,
    the score over the passive base's (``who == "passive_base"``) in the same context and family;
    ``base_failed`` counts the base's failed episodes there, and where any failed the ratio is NaN
    (no ratio to a base that did not ride its episodes)."""
    df = scored(df.assign(policy=df["policy"].fillna("").astype(str)))
    per = df.groupby(keys).agg(score=("score", "mean"), failed=("failed", "sum")).reset_index()
    cols = [*context, "family"]
    base = per.loc[per[who] == "passive_base", [*cols, "score", "failed"]].groupby(cols).agg(
        base_score=("score", "mean"), base_failed=("failed", "sum")).reset_index()
    per = per.merge(base, on=cols, how="left")
    per["base_failed"] = per["base_failed"].fillna(0).astype(int)
    ratio = np.where(per.base_failed > 0, np.nan, per.score / per.base_score)
    return per.assign(ratio=ratio).drop(columns="base_score")
