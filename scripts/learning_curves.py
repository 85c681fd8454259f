"""How far does RL get? Learning curves of PPO run folders against reference levels.

Each curve is the run folders one glob pattern matches (one folder per seed, ``ridegym train``),
given as ``label=pattern`` (or a bare pattern, labelled by its last path part); several curves
are several such entries in ``--runs``, separated by spaces. A run's ``eval.json`` holds its
held-out evaluations: the 16 scenarios :func:`ridegym.agents.ppo.held_out_scenarios` draws (seed
``EVAL_SEED``) at the run's env settings; their ``average_grip_index`` is
:func:`ridegym.agents.ppo.evaluation_entry`'s mean score, in which a failed episode already
scores 0 (:func:`ridegym.physics.metrics.mean_score`). Every folder of a curve must have the same
env settings (its ``run.json``, else its ``card.json``).

At each evaluation step the curve's point is the IQM over seeds with its 95 % bootstrap interval
over seeds (:func:`ridegym.agents.stats.iqm_interval`) and the median wall time; a step is shown
when at least ``--min-seeds`` seeds reached it (default: all of the curve's seeds, so a curve
whose seeds are still running ends at its shortest seed), and the ``n`` column says how many.

Reference levels, on the same held-out scenarios at the curves' plant settings (physics rate,
delay, delay model, valve lag, grip measure), each the mean episode score (a failure scores 0,
:func:`ridegym.physics.metrics.episode_score`):

* ``passive_base`` at the runs' control rate;
* the best classic semi-active law: the benchmark's feedback laws
  (:data:`ridegym.agents.benchmark_runs.FEEDBACK`) at each of ``--law-rates-hz`` (the benchmark's
  100, 1000 and 10000 Hz), the best of them (its name and rate in the table);
* the clone: the mean over the ``mpc_distilled_*`` folders at the runs' delay configuration of
  their card's last held-out figure (the same 16 scenarios, recorded by agents/distill.py at the
  clone's own settings); with another ``--n-eval`` the folders are evaluated the same way;
* with ``--with-mpc``: ``mpc_state`` (100 Hz, agents/mpc.py) and the level 80 % of its headroom
  over the best law. Off by default: one 5 s held-out episode of ``mpc_state`` took 27-30 s on one
  core (measured at 0 ms), so the 16 cost about 8 min.

    PYTHONPATH=$PWD .venv/bin/python scripts/learning_curves.py \\
        --runs 'scratch=runs/curves/ppo_clone_obs_g095_seed*' --markdown docs/learning_curves.md

The laws are made as the benchmark makes them (:func:`ridegym.agents.benchmark_runs.job_factory`:
one instance, run inside the kernel at its rate).

Prints a Markdown table (rows: evaluation steps; per curve the IQM [95 % interval], wall time and
seeds), the reference levels, and per curve the first step at which the IQM passes each level;
draws the figure ``--figure``.
"""

from __future__ import annotations

import glob
import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from ridegym.agents.benchmark_runs import FEEDBACK, BenchmarkConfig, job_factory  # noqa: E402
from ridegym.agents.ppo import held_out_scenarios  # noqa: E402
from ridegym.agents.stats import iqm_interval  # noqa: E402

from ridegym.controllers.registry import RunSettings  # noqa: E402
from ridegym.core.field_flags import parse_into  # noqa: E402
from ridegym.core.files import atomic_write_bytes, load_json_bounded  # noqa: E402
from ridegym.envs.episodes import EnvSettings  # noqa: E402
from ridegym.envs.evaluation import evaluate_controllers  # noqa: E402
from ridegym.physics.metrics import episode_score  # noqa: E402

#: the env settings the reference controllers run under (the plant's; a law's observation is its own)
PLANT = ("physics_hz", "damper_delay_s", "delay_model", "valve_lag_s", "grip_measure")
MPC_HZ = 100  # the benchmark runs the bounds at 100 Hz


@dataclass
class Args:
    runs: str = "runs/curves/ppo_clone_obs_g095_seed*"
    """curves, separated by spaces: label=pattern (a glob of run folders, one per seed) or a bare pattern"""
    clones: str = "agents/policies/mpc_distilled_*"
    """glob of the clone folders (those at the runs' delay configuration are the clone level)"""
    n_eval: int = 16
    """held-out scenarios of the reference levels (the runs' n_eval_episodes)"""
    law_rates_hz: tuple[int, ...] = BenchmarkConfig().control_rates_hz
    """control rates the classic laws run at (the benchmark's; at 10 kHz a law's 16 episodes take about 25 s)"""
    min_seeds: int = 0
    """show a step reached by at least this many seeds (0: by every seed of the curve)"""
    max_steps: int = 0
    """show the evaluations up to this many environment steps (0: all)"""
    with_mpc: bool = False
    """also run mpc_state on the held-out scenarios (about 30 s per episode) and the 80 % headroom level"""
    figure: str = "docs/figures/learning_curves.png"
    """write the figure here ('' for none)"""
    wall_panel: bool = False
    """draw a second panel against the median wall time of the seeds (learners of different cost per step)"""
    markdown: str | None = None
    """write the printed tables here too"""


@dataclass
class Curve:
    label: str
    folders: list[Path]
    settings: dict[str, Any]
    rows: list[dict[str, Any]]  # per shown step: timesteps, iqm, low, high, wall_time_s, seeds


def run_settings(folder: Path) -> tuple[dict[str, Any], int | None]:
    """A run folder's env settings and held-out evaluation count (run.json, else card.json)."""
    if (folder / "run.json").is_file():
        config = load_json_bounded(folder / "run.json")["config"]
        return dict(config["settings"]), config.get("n_eval_episodes")
    if (folder / "card.json").is_file():
        card = load_json_bounded(folder / "card.json")
        return dict(card["settings"]), card.get("hyperparams", {}).get("n_eval_episodes")
    raise ValueError(f"run folder {folder}: no run.json or card.json")


def curve_points(histories: list[list[dict]], min_seeds: int = 0) -> list[dict[str, Any]]:
    """Per evaluation step reached by at least ``min_seeds`` of the seeds' histories (0: all):
    the IQM of their ``average_grip_index``, its 95 % bootstrap interval and the median wall time."""
    need = min_seeds or len(histories)
    by_step: dict[int, list[dict]] = {}
    for history in histories:
        for entry in history:
            by_step.setdefault(int(entry["timesteps"]), []).append(entry)
    rows = []
    for step in sorted(s for s, entries in by_step.items() if len(entries) >= need):
        entries = by_step[step]
        mid, lo, hi = iqm_interval([e["average_grip_index"] for e in entries])
        rows.append(dict(timesteps=step, iqm=mid, low=lo, high=hi, seeds=len(entries),
                         wall_time_s=float(np.median([e["wall_time_s"] for e in entries]))))
    return rows


def load_curve(entry: str, n_eval: int, min_seeds: int = 0, max_steps: int = 0) -> Curve:
    """The curve ``label=pattern``: its folders (those with evaluations), their common settings, its points."""
    label, _, pattern = entry.rpartition("=")
    label = label or Path(pattern).name.replace("*", "").rstrip("_") or pattern
    folders = sorted(Path(p) for p in glob.glob(pattern) if (Path(p) / "eval.json").is_file())
    if not folders:
        raise ValueError(f"--runs {pattern!r}: no run folder with an eval.json")
    settings, _ = run_settings(folders[0])
    for folder in folders:
        theirs, n = run_settings(folder)
        if theirs != settings:
            diff = sorted(k for k in set(theirs) | set(settings) if theirs.get(k) != settings.get(k))
            raise ValueError(f"run folder {folder}: env settings differ from {folders[0]}'s ({', '.join(diff)})")
        if n is not None and int(n) != n_eval:
            raise ValueError(f"run folder {folder}: evaluated on {n} held-out scenarios, not --n-eval {n_eval}")
    histories = [[h for h in load_json_bounded(f / "eval.json")["history"]
                  if not max_steps or int(h["timesteps"]) <= max_steps] for f in folders]
    return Curve(label, folders, settings, curve_points(histories, min_seeds))


def controller_score(name: str, settings: dict[str, Any], control_hz: float, n_eval: int) -> float:
    """The mean episode score of registry controller ``name`` at ``control_hz`` on the held-out scenarios."""
    plant = {k: settings[k] for k in PLANT if k in settings}
    env = EnvSettings(**plant, control_hz=control_hz)
    run = RunSettings(damper_delay_ms=round(1000.0 * env.damper_delay_s, 9), control_hz=control_hz, delay_model=env.delay_model)
    factory = job_factory(dict(name=name, delay_ms=run.damper_delay_ms, delay_model=env.delay_model,
                               control_hz=control_hz))  # as the benchmark makes it: a law runs inside the kernel
    results = evaluate_controllers(factory, held_out_scenarios(n_eval), env, name=name)
    return float(np.mean([episode_score(m) for m in results]))


def same_delay(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two settings have the same delay configuration (damper delay, delay model, control rate)."""
    return (float(a.get("damper_delay_s", 0.0)) == float(b.get("damper_delay_s", 0.0))
            and a.get("delay_model") == b.get("delay_model") and float(a["control_hz"]) == float(b["control_hz"]))


def policy_score(folder: str | Path, n_eval: int) -> float:
    """The mean episode score of a policy folder on the held-out scenarios at its own settings (as
    agents/distill.py evaluates a clone for its card)."""
    from ridegym.controllers.policy import PolicyController

    policy = PolicyController.load(folder)
    results = evaluate_controllers(lambda: policy, held_out_scenarios(n_eval), EnvSettings(**policy.trained_settings))
    return float(np.mean([episode_score(m) for m in results]))


def clone_level(pattern: str, settings: dict[str, Any], n_eval: int) -> tuple[float, str] | None:
    """(mean over the clone folders at the runs' delay configuration of their held-out score, where
    the scores come from): a card's last held-out figure when it was on ``n_eval`` scenarios, else
    the folder evaluated on them."""
    from ridegym.controllers.policy_format import read_policy_folder

    scores, evaluated = [], 0
    for folder in sorted(glob.glob(pattern)):
        card = read_policy_folder(folder).card
        if not same_delay(card["settings"], settings):
            continue
        if card.get("hyperparams", {}).get("n_eval_episodes") == n_eval and card.get("evaluations"):
            scores.append(float(card["evaluations"][-1]["average_grip_index"]))
            continue
        evaluated += 1
        scores.append(policy_score(folder, n_eval))
    how = f"mean of {len(scores)} mpc_distilled seeds, " + (f"{evaluated} evaluated here" if evaluated else "their cards")
    return (float(np.mean(scores)), how) if scores else None


def reference_levels(settings: dict[str, Any], args: Args) -> dict[str, float]:
    """Name -> mean score of each reference on the held-out scenarios at the runs' plant settings."""
    levels = {"passive_base": controller_score("passive_base", settings, settings.get("control_hz", 100), args.n_eval)}
    laws = {f"{law} {hz} Hz": controller_score(law, settings, hz, args.n_eval) for law in FEEDBACK for hz in args.law_rates_hz}
    best = max(laws, key=laws.__getitem__)
    levels[f"best law ({best})"] = laws[best]
    clone = clone_level(args.clones, settings, args.n_eval)
    if clone is not None:
        levels[f"clone ({clone[1]})"] = clone[0]
    if args.with_mpc:
        mpc = levels["mpc_state"] = controller_score("mpc_state", settings, MPC_HZ, args.n_eval)
        levels["80 % of mpc_state's headroom over the best law"] = laws[best] + 0.8 * (mpc - laws[best])
    return levels


def first_pass(rows: list[dict[str, Any]], level: float) -> dict[str, Any] | None:
    """The first shown point whose IQM is above ``level`` (None: none is); above, as training's
    ``passed_baselines_at_wall_s`` counts a pass."""
    return next((r for r in rows if r["iqm"] > level), None)


def markdown(curves: list[Curve], levels: dict[str, float]) -> str:
    steps = sorted({r["timesteps"] for c in curves for r in c.rows})
    at = [{r["timesteps"]: r for r in c.rows} for c in curves]
    lines = ["Average grip index on the held-out scenarios (a failed episode scores 0): per curve the IQM over "
             "seeds [95 % bootstrap interval over seeds], the median wall time and `n`, the seeds behind the point.", "",
             "| steps | " + " | ".join(f"{c.label}: IQM [95 %] | wall [s] | n" for c in curves) + " |",
             "|---|" + "---|---|---|" * len(curves)]
    for step in steps:
        cells = []
        for points in at:
            r = points.get(step)
            cells.append(f"{r['iqm']:.4f} [{r['low']:.4f}, {r['high']:.4f}] | {r['wall_time_s']:.0f} | {r['seeds']}"
                         if r else "- | - | -")
        lines.append(f"| {step / 1000:g}k | " + " | ".join(cells) + " |")
    lines += ["", "| reference level | mean score |", "|---|---|"]
    lines += [f"| {name} | {value:.4f} |" for name, value in levels.items()]
    for c in curves:
        last = c.rows[-1]["timesteps"] if c.rows else 0
        lines += ["", f"{c.label} ({len(c.folders)} seeds: {', '.join(f.name for f in c.folders)}), first step above "
                  "each level:", ""]
        for name, value in levels.items():
            r = first_pass(c.rows, value)
            lines.append(f"- {name}: " + (f"{r['timesteps'] / 1000:g}k steps ({r['wall_time_s']:.0f} s)" if r
                                          else f"not reached by {last / 1000:g}k"))
    return "\n".join(lines) + "\n"


def figure(curves: list[Curve], levels: dict[str, float], path: str, wall_panel: bool = False) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2 if wall_panel else 1, figsize=(14 if wall_panel else 8, 5), squeeze=False)
    for ax, key, label in zip(axes[0], ("timesteps", "wall_time_s"),
                              ("environment steps", "median wall time of the seeds [s], one core each")):
        for c in curves:
            x = [r[key] for r in c.rows]
            line, = ax.plot(x, [r["iqm"] for r in c.rows], marker=".", label=f"{c.label} (IQM, {len(c.folders)} seeds)")
            ax.fill_between(x, [r["low"] for r in c.rows], [r["high"] for r in c.rows], color=line.get_color(),
                            alpha=0.2)
        for k, (name, value) in enumerate(levels.items()):
            ax.axhline(value, color=f"C{k + len(curves)}", ls="--", lw=1)
            ax.annotate(f"{name} {value:.3f}", (0, value), xycoords=("axes fraction", "data"), fontsize=7,
                        va="bottom", xytext=(3, 1), textcoords="offset points")
        ax.set_xlabel(label)
        ax.set_ylabel("average grip index, held-out (failure = 0)")
        ax.legend(loc="lower right", fontsize=8)
        ax.grid(alpha=0.3)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(Path(path), buffer.getvalue())


def main(argv: list[str] | None = None) -> int:
    args = parse_into(Args, __doc__, argv)  # a flag per field, its help the string under it
    curves = [load_curve(entry, args.n_eval, args.min_seeds, args.max_steps) for entry in args.runs.split()]
    # one set of levels for all: the curves must share the plant to be drawn against the same lines
    plant = {k: curves[0].settings.get(k) for k in (*PLANT, "control_hz")}
    for c in curves[1:]:
        if {k: c.settings.get(k) for k in plant} != plant:
            raise ValueError(f"--runs {c.label}: its plant settings differ from {curves[0].label}'s; give them separately")
    levels = reference_levels(curves[0].settings, args)
    text = markdown(curves, levels)
    print(text, end="")
    if args.markdown:
        atomic_write_bytes(Path(args.markdown), text.encode())
    if args.figure:
        figure(curves, levels, args.figure, args.wall_panel)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
