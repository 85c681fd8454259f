"""``ridegym tune``: an Optuna study over the PPO settings, scored by the held-out grip index.

Each trial trains PPO (:func:`ridegym.agents.ppo.train`) with sampled settings for ``--total-timesteps``
and is scored by the training's own held-out evaluation: the mean average grip index on the
fixed held-out scenarios (:func:`ridegym.agents.ppo.held_out_scenarios`), the score the shipped
policies are judged by. Every evaluation is reported to Optuna, and the median pruner stops a
trial that falls below the median of earlier trials at the same step.

Workers cooperate through the storage: start the same command N times, on one machine or on
many (with the storage on a shared disk, or an RDB URL). ``--n-trials`` is the study's target
of finished (complete or pruned) trials, counted across workers and across reruns, so a rerun
resumes the study and goes on from its count. A worker that is killed loses only the trial it
was running: the next worker to start marks that trial failed (on the same host, as soon as
its process is gone; elsewhere after ``--stale-after-s``; an RDB storage uses Optuna's
heartbeat), and failed trials do not count.

    ridegym tune --study-name ppo3ms --damper-delay-s 0.003 --n-trials 40 --total-timesteps 100000
    ridegym tune --study-name ppo3ms --report-only      # rewrite the outputs from the storage

Outputs in ``--out-dir`` (default ``runs/tune/<study>``), rewritten whole by every worker when
it stops: ``best_hyperparams.yml`` (RL Zoo format, the layout of
``agents/hyperparams/ppo.yml``: ``ridegym train --hyperparams-path`` and ``rl_zoo3`` read it),
``summary.md`` (every trial), ``optimisation_history.png``, ``param_importances.png``, and one
run folder per trial in ``trials/``.
"""

from __future__ import annotations

import argparse
import datetime
import io
import json
import os
import shutil
import socket
import sys
from pathlib import Path
from typing import Any

import numpy as np
from ridegym.agents.parallel import process_alive
from ridegym.agents.ppo import ENV_FIELDS, HYPERPARAMS_PATH, TrainConfig, load_hyperparams

from ridegym.core.field_flags import add_field_flags
from ridegym.core.files import atomic_write_bytes, atomic_write_text

__all__ = ["main", "sample_ppo_params", "open_storage", "mark_dead_trials", "write_report", "hyperparams_yaml",
           "finished_states", "DEFAULT_TUNE_DIR"]

DEFAULT_TUNE_DIR = Path("runs") / "tune"
ENV_KEY = "ridegym/Motorcycle5DOF-v0"
# the search space (choices in RL Zoo's style; the shipped settings lie inside it)
N_STEPS = (128, 256, 512, 1024)
BATCH_SIZES = (64, 128, 256, 512)
GAMMAS = (0.9, 0.95, 0.98, 0.99, 0.995)
GAE_LAMBDAS = (0.8, 0.9, 0.92, 0.95, 0.98, 1.0)
N_EPOCHS = (3, 5, 10, 20)
CLIP_RANGES = (0.1, 0.2, 0.3)
NET_WIDTHS = (64, 128, 256)
NET_DEPTHS = (1, 2, 3)


def _optuna():
    try:
        import optuna
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise SystemExit("ridegym tune needs Optuna: pip install 'ridegym[train]'") from exc
    return optuna


def finished_states() -> tuple:
    """The trial states that count toward ``--n-trials``: complete and pruned."""
    states = _optuna().trial.TrialState
    return (states.COMPLETE, states.PRUNED)


def sample_ppo_params(trial, n_envs: int) -> dict[str, Any]:
    """PPO settings for one trial, as RL Zoo hyperparameters (the keys of ``ppo.yml``).

    ``batch_size`` is capped at the rollout size ``n_steps * n_envs``; every choice is a power
    of two, so it divides the rollout.
    """
    n_steps = trial.suggest_categorical("n_steps", N_STEPS)
    batch_size = min(trial.suggest_categorical("batch_size", BATCH_SIZES), n_steps * n_envs)
    width = trial.suggest_categorical("net_width", NET_WIDTHS)
    depth = trial.suggest_categorical("net_depth", NET_DEPTHS)
    log_std_init = trial.suggest_float("log_std_init", -3.0, 0.0)
    layers = ", ".join([str(width)] * depth)
    return {
        "n_steps": n_steps,
        "batch_size": batch_size,
        "gamma": trial.suggest_categorical("gamma", GAMMAS),
        "gae_lambda": trial.suggest_categorical("gae_lambda", GAE_LAMBDAS),
        "n_epochs": trial.suggest_categorical("n_epochs", N_EPOCHS),
        "ent_coef": trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True),
        "clip_range": trial.suggest_categorical("clip_range", CLIP_RANGES),
        # repr: the exact value sampled (a rounded one would not be the trial's policy)
        "policy_kwargs": f"dict(log_std_init={log_std_init!r}, net_arch=dict(pi=[{layers}], vf=[{layers}]))",
    }


def open_storage(storage: str | None, study_name: str):
    """The study's storage: a journal file (default ``runs/tune/<study>.journal``, or the path
    given), or an RDB URL (``postgresql://...``, ``mysql://...``, ``sqlite:///...``) with a
    heartbeat so that a dead worker's trial is failed after 3 min.

    :raises ValueError: one line naming the storage (an RDB URL with its password masked) when it
        cannot be opened: an unparsable URL, an unknown database, a missing driver, an unreachable
        server, or a journal path that is a folder or lies under a file.
    """
    optuna = _optuna()
    if storage is not None and "://" in storage:
        import sqlalchemy.exc

        try:
            return optuna.storages.RDBStorage(storage, heartbeat_interval=60, grace_period=180)
        except (sqlalchemy.exc.SQLAlchemyError, ImportError, ValueError) as exc:
            reason = " ".join(str(exc).split("(Background on this error")[0].split())
            raise ValueError(f"--storage {_masked_url(storage)}: cannot open it ({type(exc).__name__}: {reason})") from None
    from optuna.storages.journal import JournalFileBackend

    path = Path(storage) if storage else DEFAULT_TUNE_DIR / f"{study_name}.journal"
    if path.is_dir():
        raise ValueError(f"--storage {path}: is a folder, not a journal file")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return optuna.storages.JournalStorage(JournalFileBackend(str(path)))
    except OSError as exc:
        reason = f"{exc.strerror}: {exc.filename}" if exc.strerror and exc.filename else str(exc)
        raise ValueError(f"--storage {path}: cannot open the journal file ({reason})") from None


def _masked_url(url: str) -> str:
    """``url`` with its password replaced by ``***`` (the URL as given when it does not parse)."""
    import sqlalchemy.engine

    try:
        return sqlalchemy.engine.make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - an unparsable URL holds no password we can find
        return url


def _owner() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def mark_dead_trials(study, stale_after_s: float | None = None) -> list[int]:
    """Mark failed the running trials whose worker is gone; return their numbers.

    A trial records its worker as ``host:pid`` (user attribute ``worker``). On this host a
    trial is dead when that process no longer exists; on any host, when it started more than
    ``stale_after_s`` ago (None: never).
    """
    optuna = _optuna()
    host = socket.gethostname()
    now = datetime.datetime.now()
    dead = []
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        owner = str(trial.user_attrs.get("worker", ""))
        owner_host, _, pid = owner.rpartition(":")
        gone = owner_host == host and pid.isdigit() and not process_alive(int(pid))
        old = (stale_after_s is not None and trial.datetime_start is not None
               and (now - trial.datetime_start).total_seconds() >= stale_after_s)
        if gone or old:
            study._storage.set_trial_state_values(trial._trial_id, optuna.trial.TrialState.FAIL)
            dead.append(trial.number)
    return dead


def _format_value(value: Any) -> str:
    if isinstance(value, dict):  # env_kwargs: a flow mapping (JSON is YAML)
        return json.dumps(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        return f"!!float {text}" if "e" in text or "inf" in text or "nan" in text else text
    return f"'{value}'" if isinstance(value, str) and '"' in value else f'"{value}"'


def hyperparams_yaml(base: dict[str, Any], tuned: dict[str, Any], header: list[str]) -> str:
    """An RL Zoo hyperparameter file: ``base`` (an entry of ``ppo.yml``) with ``tuned`` over it,
    keys in the base's order, then any new key."""
    entry = dict(base) | dict(tuned)
    lines = [f"# {h}" for h in header] + [f"{ENV_KEY}:"]
    lines += [f"  {key}: {_format_value(value)}" for key, value in entry.items()]
    return "\n".join(lines) + "\n"


def _trial_rows(study) -> list[dict[str, Any]]:
    rows = []
    for t in study.get_trials(deepcopy=False):
        steps = max(t.intermediate_values) if t.intermediate_values else 0
        duration = (t.datetime_complete - t.datetime_start).total_seconds() if t.datetime_complete else None
        rows.append({"number": t.number, "state": t.state.name, "value": t.value, "timesteps": steps,
                     "duration_s": duration, "worker": t.user_attrs.get("worker", ""), "params": t.params})
    return rows


def _save_png(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())


def write_report(study, out_dir: Path, base_hyperparams: Path = HYPERPARAMS_PATH, n_envs: int | None = None,
                 notes: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write the best trial's YAML, ``summary.md`` and the two plots into ``out_dir``.

    :return: ``{"best": number or None, "finished": n, "trials_per_hour": x, ...}``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    optuna = _optuna()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = _trial_rows(study)
    states = optuna.trial.TrialState
    complete = [t for t in study.get_trials(deepcopy=False, states=(states.COMPLETE,))]
    finished = study.get_trials(deepcopy=False, states=finished_states())
    counts = {s.name: sum(r["state"] == s.name for r in rows) for s in states}
    starts = [t.datetime_start for t in finished if t.datetime_start]
    ends = [t.datetime_complete for t in finished if t.datetime_complete]
    span_h = (max(ends) - min(starts)).total_seconds() / 3600 if starts and ends else 0.0
    summary: dict[str, Any] = {"study": study.study_name, "finished": len(finished), "counts": counts,
                               "span_h": span_h, "trials_per_hour": len(finished) / span_h if span_h > 0 else None,
                               "best": None}
    best = max(complete, key=lambda t: t.value) if complete else None
    md = [f"# Tuning study `{study.study_name}`", ""]
    for key, value in (notes or {}).items():
        md.append(f"- {key}: {value}")
    md += [f"- trials: {', '.join(f'{v} {k.lower()}' for k, v in counts.items() if v)}",
           "- finished trials per hour (first start to last finish): "
           + (f"{summary['trials_per_hour']:.1f}" if summary["trials_per_hour"] else "-"), ""]
    if best is not None:
        summary |= {"best": best.number, "best_value": best.value, "best_params": best.params}
        base = load_hyperparams(Path(base_hyperparams))
        if n_envs is not None:
            base["n_envs"] = int(n_envs)
        tuned = dict(best.user_attrs.get("hyperparams", {}))
        header = [f"Best trial {best.number} of the Optuna study '{study.study_name}' (ridegym tune): held-out",
                  f"average grip index {best.value:.4f} after {max(best.intermediate_values or {0: 0})} timesteps; "
                  f"other keys from {Path(base_hyperparams).name}.",
                  "RL Zoo format (python -m rl_zoo3.train reads it); ridegym train --hyperparams-path reads it too."]
        atomic_write_text(out_dir / "best_hyperparams.yml", hyperparams_yaml(base, tuned, header))
        md += [f"Best: trial {best.number}, held-out average grip index **{best.value:.4f}** "
               f"(`best_hyperparams.yml`).", ""]
    names = sorted({k for r in rows for k in r["params"]})
    md += ["| trial | state | held-out avg grip | timesteps | s | worker | " + " | ".join(names) + " |",
           "|" + "---|" * (6 + len(names))]
    for r in sorted(rows, key=lambda r: r["number"]):
        value = f"{r['value']:.4f}" if r["value"] is not None else "-"
        duration = f"{r['duration_s']:.0f}" if r["duration_s"] is not None else "-"
        params = [_short(r["params"].get(k, "")) for k in names]
        md.append(f"| {r['number']} | {r['state'].lower()} | {value} | {r['timesteps']} | {duration} | {r['worker']} | "
                  + " | ".join(params) + " |")
    atomic_write_text(out_dir / "summary.md", "\n".join(md) + "\n")

    fig, ax = plt.subplots(figsize=(6, 3.5))
    done = [(t.number, t.value) for t in complete]
    pruned = [(t.number, t.intermediate_values[max(t.intermediate_values)])
              for t in study.get_trials(deepcopy=False, states=(states.PRUNED,)) if t.intermediate_values]
    if done:
        x, y = np.array(done).T
        ax.plot(x, y, "o", label="complete")
        order = np.argsort(x)
        ax.step(x[order], np.maximum.accumulate(y[order]), where="post", label="best so far")
    if pruned:
        x, y = np.array(pruned).T
        ax.plot(x, y, "x", color="grey", label="pruned (last report)")
    ax.set_xlabel("trial")
    ax.set_ylabel("held-out average grip index")
    ax.set_title(f"optimisation history: {study.study_name}")
    if done or pruned:
        ax.legend(fontsize=7)
    _save_png(fig, out_dir / "optimisation_history.png")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 3.5))
    try:
        importances = optuna.importance.get_param_importances(study)
    except (ValueError, RuntimeError) as exc:  # fewer than two complete trials, or no spread
        importances = {}
        ax.text(0.5, 0.5, f"no importances yet:\n{exc}", ha="center", va="center", fontsize=7, wrap=True)
    if importances:
        keys = list(importances)[::-1]
        ax.barh(keys, [importances[k] for k in keys])
        ax.set_xlabel("importance (fANOVA, share of the score's variance)")
    ax.set_title(f"parameter importances: {study.study_name} ({len(complete)} complete trials)")
    _save_png(fig, out_dir / "param_importances.png")
    plt.close(fig)
    summary["importances"] = importances
    return summary


def _short(value: Any) -> str:
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def _env_fields(args: argparse.Namespace) -> dict[str, Any]:
    """The TrainConfig env fields of the command line (every ``--<field>`` of :data:`ENV_FIELDS`)."""
    return {name: getattr(args, name) for name in ENV_FIELDS}


def _env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The env keyword arguments the trials train with (RL Zoo's ``env_kwargs``)."""
    return TrainConfig(**_env_fields(args)).env_settings()


def _objective(args: argparse.Namespace, out_dir: Path):
    optuna = _optuna()
    from ridegym.agents.ppo import train

    def objective(trial) -> float:
        trial.set_user_attr("worker", _owner())
        hp = sample_ppo_params(trial, args.n_envs)
        # the tuned budget and the env the trial trains on go into best_hyperparams.yml
        trial.set_user_attr("hyperparams", hp | {"n_timesteps": float(args.total_timesteps),
                                                 "env_kwargs": _env_kwargs(args)})
        run_dir = out_dir / "trials" / f"trial_{trial.number:04d}"
        shutil.rmtree(run_dir, ignore_errors=True)  # trial numbers are unique: anything here is stale
        config = TrainConfig(
            out_dir=str(run_dir), seed=args.seed + trial.number, total_timesteps=args.total_timesteps,
            n_envs=args.n_envs, eval_freq_steps=args.eval_freq_steps, n_eval_episodes=args.n_eval_episodes,
            checkpoint_freq_steps=10 * args.total_timesteps, progress_bar=False, tensorboard=False,
            hyperparams_path=str(args.hyperparams_path), extra_hyperparams=hp, **_env_fields(args),
        )

        def report(timesteps: int, grip: float) -> None:
            trial.report(grip, step=int(timesteps))
            # the last evaluation is the trial's score: pruning there would only throw it away
            if timesteps < args.total_timesteps and trial.should_prune():
                raise optuna.TrialPruned(f"held-out grip {grip:.4f} at {timesteps} steps is below the median")

        card = train(config, on_evaluation=report)
        trial.set_user_attr("train_wall_time_s", card["wall_time_s"])
        return float(card["evaluations"][-1]["average_grip_index"])

    return objective


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ridegym tune", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--study-name", default="ppo", help="the Optuna study's name (workers sharing it share the study)")
    parser.add_argument("--storage", default=None,
                        help="a journal file or an RDB URL such as postgresql://...; None: runs/tune/<study>.journal")
    parser.add_argument("--n-trials", type=int, default=20, help="finished trials the study should reach (all workers)")
    parser.add_argument("--total-timesteps", type=int, default=100_000, help="per trial")
    parser.add_argument("--n-envs", type=int, default=8, help="parallel envs of each trial's training")
    parser.add_argument("--eval-freq-steps", type=int, default=None,
                        help="steps between held-out evaluations; None: a quarter of --total-timesteps")
    parser.add_argument("--n-eval-episodes", type=int, default=16, help="held-out scenarios per evaluation")
    parser.add_argument("--out-dir", type=Path, default=None, help="default runs/tune/<study>")
    # every env setting of a training run (the trials train on the winner's features): one flag each
    add_field_flags(parser, TrainConfig, names=ENV_FIELDS)
    parser.add_argument("--hyperparams-path", type=Path, default=HYPERPARAMS_PATH,
                        help="base settings (keys not tuned come from here)")
    parser.add_argument("--seed", type=int, default=0, help="trial k trains with seed + k; seeds the sampler")
    parser.add_argument("--pruner", choices=("median", "none"), default="median",
                        help="stop a trial whose evaluation falls below the median of the others at that step")
    parser.add_argument("--pruner-startup-trials", type=int, default=5, help="no pruning before this many trials")
    parser.add_argument("--pruner-warmup-steps", type=int, default=0, help="no pruning before this many timesteps")
    parser.add_argument("--stale-after-s", type=float, default=None,
                        help="fail a running trial of another host after this long (journal storage)")
    parser.add_argument("--report-only", action="store_true", help="write the outputs from the storage and stop")
    return parser


def main(argv: list[str] | None = None) -> int:
    """``ridegym tune``; 0 on success."""
    parser = build_parser()
    args = parser.parse_args(argv)
    for name in ("n_trials", "total_timesteps", "n_envs", "n_eval_episodes"):
        if getattr(args, name) < (0 if name == "n_trials" else 1):
            parser.error(f"--{name.replace('_', '-')} must be positive")
    args.eval_freq_steps = args.eval_freq_steps or max(1, args.total_timesteps // 4)
    from ridegym.core.extras import missing_extra

    if (message := missing_extra("tune", "optuna", "torch", "stable_baselines3")) is not None:
        print(message, file=sys.stderr)
        return 2
    from ridegym.envs.episodes import EnvSettings

    try:
        EnvSettings(**_env_kwargs(args))  # bad env flags fail before a trial starts
    except ValueError as exc:
        parser.error(str(exc))
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    optuna = _optuna()
    out_dir = args.out_dir or DEFAULT_TUNE_DIR / args.study_name
    storage = open_storage(args.storage, args.study_name)
    sampler_seed = int(np.random.SeedSequence([args.seed, os.getpid()]).generate_state(1)[0])
    pruner = (optuna.pruners.MedianPruner(n_startup_trials=args.pruner_startup_trials,
                                          n_warmup_steps=args.pruner_warmup_steps)
              if args.pruner == "median" else optuna.pruners.NopPruner())
    study = optuna.create_study(study_name=args.study_name, storage=storage, direction="maximize",
                                load_if_exists=True, sampler=optuna.samplers.TPESampler(seed=sampler_seed),
                                pruner=pruner)
    dead = mark_dead_trials(study, args.stale_after_s)
    if dead:
        print(f"ridegym tune: marked failed the trial(s) {dead} of workers that are gone", flush=True)
    notes = {"per trial": f"{args.total_timesteps} timesteps, {args.n_envs} envs, evaluation every "
                          f"{args.eval_freq_steps} steps on {args.n_eval_episodes} held-out scenarios",
             "env": ", ".join(f"{k}={v}" for k, v in _env_kwargs(args).items()),
             "storage": args.storage or str(DEFAULT_TUNE_DIR / f"{args.study_name}.journal")}
    failures = 0
    objective = _objective(args, out_dir)
    while not args.report_only and len(study.get_trials(deepcopy=False, states=finished_states())) < args.n_trials:
        before = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.FAIL,)))
        study.optimize(objective, n_trials=1, catch=(ValueError, RuntimeError, FloatingPointError))
        failed = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.FAIL,))) > before
        failures = failures + 1 if failed else 0
        if failures >= 3:
            print("ridegym tune: 3 trials in a row failed in this worker; stopping", flush=True)
            write_report(study, out_dir, args.hyperparams_path, args.n_envs, notes)
            return 1
    summary = write_report(study, out_dir, args.hyperparams_path, args.n_envs, notes)
    best = (f"best trial {summary['best']}: held-out average grip index {summary['best_value']:.4f}"
            if summary["best"] is not None else "no complete trial yet")
    print(f"ridegym tune: study {args.study_name!r}: {summary['finished']} finished trial(s); {best} -> {out_dir}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
