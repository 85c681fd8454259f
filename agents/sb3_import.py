"""``ridegym import-sb3``: a stable-baselines3 / RL Zoo run converted to a policy folder.

    ridegym import-sb3 logs/ppo/ridegym-Motorcycle5DOF-v0_1 policies/zoo3ms --trust-pickle
    ridegym import-sb3 RUN OUT --trust-pickle --model best --settings '{"damper_delay_s": 0.003}'

What the run trained on comes from the run's own records, so the card says it and
:meth:`ridegym.controllers.policy.PolicyController.load` replays the policy at those settings:

* an RL Zoo run (``python -m rl_zoo3.train``): ``<env>/args.yml`` (``env_kwargs``, the command
  line's) and ``<env>/config.yml`` (the hyperparameters, their ``env_kwargs`` and ``normalize``),
  read as data (RL Zoo's ``OrderedDict`` tag is the one non-plain construct accepted);
* an older ridegym folder: its ``card.json``;
* ``settings`` (``--settings``, JSON or ``key=value`` pairs) for what neither records; a setting
  given there that contradicts a recorded one is refused;
* anything still unsaid: the env's own defaults (what ``gymnasium.make`` would have used).

Each model is paired with the normalisation saved with it, or refused:

* the final model ``<env>.zip``: ``<env>/vecnormalize.pkl``, which RL Zoo writes at the end;
* ``best_model.zip``: RL Zoo saves the statistics of a new best into that same
  ``<env>/vecnormalize.pkl`` and overwrites them with the final statistics when the run ends,
  so the best model pairs only with a run that never reached its end (no ``<env>.zip``);
* a checkpoint ``rl_model_<n>_steps.zip``: ``rl_model_vecnormalize_<n>_steps.pkl`` (SB3's
  ``CheckpointCallback(save_vecnormalize=True)``), never the run's other statistics;
* a run trained without ``normalize``: no statistics (the identity).

This EXECUTES pickle (SB3's zip holds cloudpickled fields, ``vecnormalize.pkl`` is a pickle):
it runs only with ``trust_pickle=True``. Needs the ``train`` extra (torch, stable-baselines3).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ridegym.controllers.policy_format import (
    ACTIVATIONS,
    CARD,
    OPTIONAL_JSON,
    parse_policy_kwargs,
    policy_card_fields,
    write_policy_folder,
)
from ridegym.physics.actions import DampingRange

__all__ = ["import_sb3", "import_main", "read_zoo_yaml", "parse_settings", "ZooRun", "find_zoo_run"]

FINAL_STATS = "vecnormalize.pkl"
BEST_MODEL = "best_model.zip"
_CHECKPOINT = re.compile(r"rl_model_(\d+)_steps\.zip")
# the env settings a card records; a key outside these in env_kwargs is kept as given
_JSON_SCALARS = (str, int, float, bool, type(None))


# ----------------------------------------------------------------------------- RL Zoo's records

def read_zoo_yaml(path: Path) -> dict[str, Any]:
    """An RL Zoo ``args.yml`` / ``config.yml`` as a dict, read as data.

    RL Zoo dumps an ``OrderedDict`` (``!!python/object/apply:collections.OrderedDict``, a list of
    ``[key, value]`` pairs); that tag is built as a plain dict. Any other Python tag is refused.

    :raises ValueError: naming the file.
    """
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
        (pairs,) = loader.construct_sequence(node, deep=True)
        if not all(isinstance(p, list) and len(p) == 2 for p in pairs):
            raise yaml.constructor.ConstructorError(None, None, "OrderedDict entries must be [key, value]", node.start_mark)
        return {k: v for k, v in pairs}

    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered_dict)
    try:
        data = yaml.load(path.read_text(), Loader=Loader)  # noqa: S506 - a SafeLoader with one data-only tag
    except (yaml.YAMLError, ValueError, TypeError) as exc:
        raise ValueError(f"{path} is not RL Zoo's YAML read as data: {' '.join(str(exc).split())}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path} must hold a mapping")
    return data


class ZooRun:
    """What an RL Zoo run folder records: ``params_dir`` (``<env>/``), ``args``, ``config``."""

    def __init__(self, run_dir: Path, params_dir: Path) -> None:
        self.run_dir, self.params_dir = run_dir, params_dir
        self.args = read_zoo_yaml(params_dir / "args.yml") if (params_dir / "args.yml").is_file() else {}
        self.config = read_zoo_yaml(params_dir / "config.yml") if (params_dir / "config.yml").is_file() else {}

    @property
    def final_model(self) -> Path:
        return self.run_dir / f"{self.params_dir.name}.zip"

    def env_kwargs(self) -> dict[str, Any]:
        """The env keyword arguments of the run: the hyperparameters' ``env_kwargs`` with the
        command line's over them (RL Zoo's own precedence)."""
        out: dict[str, Any] = {}
        for where, source in (("config.yml", self.config), ("args.yml", self.args)):
            value = source.get("env_kwargs")
            if value is None:
                continue
            if isinstance(value, str):
                value = parse_policy_kwargs(value)
            if not isinstance(value, dict):
                raise ValueError(f"{self.params_dir / where}: env_kwargs must be a mapping, got {value!r}")
            out |= value
        return out

    def normalize(self) -> dict[str, Any] | None:
        """``normalize`` of config.yml as VecNormalize keyword arguments; None: not normalised."""
        value = self.config.get("normalize", False)
        if isinstance(value, str):
            value = True if value.strip().lower() == "true" else parse_policy_kwargs(value)
        if value is False or value is None:
            return None
        return {} if value is True else dict(value)


def find_zoo_run(src: Path) -> ZooRun | None:
    """The RL Zoo run in ``src``: the one sub-folder holding ``args.yml`` or ``config.yml``."""
    found = sorted({p.parent for name in ("args.yml", "config.yml") for p in src.glob(f"*/{name}")})
    if not found:
        return None
    if len(found) > 1:
        raise ValueError(f"{src} holds several RL Zoo runs ({[p.name for p in found]}): give one run folder")
    return ZooRun(src, found[0])


# ----------------------------------------------------------------------------- model and statistics

def _pair(src: Path, zoo: ZooRun | None, model: str | None) -> tuple[Path, Path | None]:
    """(model zip, its statistics or None when the run had none); ValueError when it has none."""
    zips = sorted(p for p in src.iterdir() if p.suffix == ".zip" and p.is_file())
    if zoo is None:  # a plain SB3 folder (or ridegym's earlier export): one model, one statistics file
        if model is not None:
            chosen = src / model if (src / model).is_file() else None
        else:
            preferred = [p for p in zips if p.name in ("policy.zip", BEST_MODEL)]
            chosen = (preferred or zips)[0] if len(preferred or zips) == 1 else None
        if chosen is None:
            raise ValueError(f"{src}: expected one *.zip (or --model NAME), found {[p.name for p in zips] or 'none'}")
        stats = src / FINAL_STATS
        return chosen, stats if stats.is_file() else None
    final = zoo.final_model
    if model is None:
        name = final.name if final.is_file() else BEST_MODEL
    else:
        name = {"final": final.name, "best": BEST_MODEL}.get(model, model)
    chosen = src / Path(name).name
    if not chosen.is_file():
        raise ValueError(f"{src}: no model {chosen.name} (models here: {[p.name for p in zips] or 'none'})")
    normalised = zoo.normalize() is not None
    if (m := _CHECKPOINT.fullmatch(chosen.name)) is not None:
        stats = src / f"rl_model_vecnormalize_{m.group(1)}_steps.pkl"
        if normalised and not stats.is_file():
            raise ValueError(f"{chosen}: no {stats.name} beside it (the checkpoint was saved without its "
                             f"normalisation; {zoo.params_dir.name}/{FINAL_STATS} is another model's): refused")
        return chosen, stats if normalised else None
    stats = zoo.params_dir / FINAL_STATS
    if chosen.name == BEST_MODEL and final.is_file() and normalised:
        raise ValueError(f"{chosen}: RL Zoo overwrote the best model's normalisation ({zoo.params_dir.name}/"
                         f"{FINAL_STATS}) with the final model's when the run ended: import the final model "
                         f"(--model final) or a checkpoint saved with its normalisation")
    if chosen.name not in (BEST_MODEL, final.name):
        raise ValueError(f"{chosen}: not a model RL Zoo pairs with statistics (final {final.name}, {BEST_MODEL}, "
                         "rl_model_<n>_steps.zip)")
    if normalised and not stats.is_file():
        raise ValueError(f"{src}: the run was normalised but {zoo.params_dir.name}/{FINAL_STATS} is missing: refused")
    return chosen, stats if normalised else None


def _normalisation(stats_path: Path | None, obs_dim: int) -> dict[str, Any]:
    import pickle

    if stats_path is None:  # trained without VecNormalize: the identity
        return {"obs_mean": np.zeros(obs_dim), "obs_var": np.ones(obs_dim), "clip_obs": 10.0, "epsilon": 1e-8,
                "norm_obs": False}
    with open(stats_path, "rb") as f:
        stats = pickle.load(f)  # trusted by the caller (trust_pickle)
    if isinstance(stats, dict):  # ridegym's earlier format: plain arrays
        norm = {"obs_mean": stats["obs_mean"], "obs_var": stats["obs_var"], "clip_obs": stats["clip_obs"],
                "epsilon": stats["epsilon"], "norm_obs": True}
    else:  # a VecNormalize object
        norm = {"obs_mean": stats.obs_rms.mean, "obs_var": stats.obs_rms.var, "obs_count": float(stats.obs_rms.count),
                "clip_obs": float(stats.clip_obs), "epsilon": float(stats.epsilon), "norm_obs": bool(stats.norm_obs),
                "norm_reward": bool(stats.norm_reward), "clip_reward": float(stats.clip_reward),
                "gamma": float(stats.gamma), "ret_mean": float(np.asarray(stats.ret_rms.mean)),
                "ret_var": float(np.asarray(stats.ret_rms.var)), "ret_count": float(stats.ret_rms.count)}
    return {k: (np.asarray(v, dtype=np.float64) if k in ("obs_mean", "obs_var") else v) for k, v in norm.items()}


# ----------------------------------------------------------------------------- settings

def parse_settings(text: str | None) -> dict[str, Any]:
    """``--settings``: a JSON object, or ``key=value`` pairs (comma or space separated; each value
    read as JSON, else kept as a string), e.g. ``damper_delay_s=0.003 wheelbase_preview=true``.

    :raises ValueError: for an entry that is neither.
    """
    if text is None or not text.strip():
        return {}
    text = text.strip()
    if text.startswith("{"):
        try:
            value = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"--settings {text!r} is not a JSON object: {exc}") from exc
        if not isinstance(value, dict):
            raise ValueError(f"--settings {text!r} must be a JSON object")
        return value
    out: dict[str, Any] = {}
    for item in re.split(r"[,\s]+", text):
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--settings entry {item!r} must be key=value")
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def _env_defaults() -> dict[str, Any]:
    """The settings a card records, at the env's defaults (what ``gymnasium.make`` uses)."""
    from ridegym.envs.episodes import EnvSettings

    d = EnvSettings()
    return {"scenario": "training", "damper_delay_s": d.damper_delay_s, "delay_model": d.delay_model,
            "control_hz": d.control_hz, "physics_hz": d.physics_hz, "objective": d.objective,
            "observation": d.observation}


def _run_settings(src: Path, zoo: ZooRun | None, old_card: Mapping[str, Any], given: Mapping[str, Any]
                  ) -> tuple[dict[str, Any], dict[str, str]]:
    """(settings, where each came from): env defaults < recorded < ``given`` (for what is not recorded)."""
    recorded: dict[str, Any] = {}
    source = "defaults"
    if zoo is not None:
        recorded = zoo.env_kwargs()
        source = f"{zoo.params_dir.name}/args.yml + config.yml"
    elif old_card:
        recorded = dict(old_card.get("settings", {}))
        recorded.setdefault("delay_model", "thesis")  # ridegym folders written before the setting existed
        source = CARD
    for key, value in recorded.items():
        if not isinstance(value, _JSON_SCALARS) and not (isinstance(value, list)
                                                          and all(isinstance(v, _JSON_SCALARS) for v in value)):
            raise ValueError(f"{src}: env setting {key}={value!r} is not plain data; a card cannot record it")
    clashes = [f"{k}: recorded {recorded[k]!r}, given {v!r}" for k, v in given.items() if k in recorded and recorded[k] != v]
    if clashes:
        raise ValueError(f"--settings contradicts what the run recorded ({'; '.join(clashes)}): drop them")
    merged = _env_defaults() | recorded | dict(given)
    origin = {k: ("--settings" if k in given else source if k in recorded else "env default") for k in merged}
    from ridegym.envs.episodes import EnvSettings

    try:
        EnvSettings(**merged)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{src}: the run's env settings are not valid: {exc}") from exc
    return merged, origin


# ----------------------------------------------------------------------------- the import

def import_sb3(src_dir: str | Path, out_dir: str | Path, trust_pickle: bool = False,
               settings: Mapping[str, Any] | None = None, model: str | None = None) -> dict[str, Any]:
    """Convert a stable-baselines3 / RL Zoo run folder to a policy folder; return its card.

    :param settings: env settings the run does not record (refused where they contradict it).
    :param model: ``"final"``, ``"best"`` or a model file name (an RL Zoo checkpoint); None: the
        final model, else the best (module docstring: which statistics each pairs with).
    :raises ValueError: without ``trust_pickle``; for a model without its own statistics, settings
        that contradict the run's, or a policy this format cannot hold (one line, naming the file).
    """
    src = Path(src_dir)
    if not trust_pickle:
        raise ValueError(f"importing {src} would execute pickle (SB3 zip fields and vecnormalize.pkl can run "
                         "code): pass --trust-pickle only for files you trust")
    if not src.is_dir():
        raise ValueError(f"{src} is not a folder")
    zoo = find_zoo_run(src)
    zip_path, stats_path = _pair(src, zoo, model)
    old_card: dict[str, Any] = json.loads((src / CARD).read_text()) if (src / CARD).is_file() else {}
    merged, origin = _run_settings(src, zoo, old_card, dict(settings or {}))

    from stable_baselines3 import PPO

    from ridegym.envs.episodes import EnvSettings

    sb3_model = PPO.load(str(zip_path), device="cpu")
    obs_dim = int(np.prod(sb3_model.observation_space.shape))
    norm = _normalisation(stats_path, obs_dim)
    damping_range = (DampingRange(**old_card["damping_range"]) if "damping_range" in old_card
                     else EnvSettings(**merged).damping_range)
    pk = sb3_model.policy_kwargs
    act_cls = pk.get("activation_fn", sb3_model.policy.activation_fn)
    activation = ACTIVATIONS.get(getattr(act_cls, "__name__", str(act_cls)))
    if activation is None:
        raise ValueError(f"{zip_path}: activation {act_cls!r} is not one of {sorted(ACTIVATIONS)}")
    if getattr(sb3_model.policy, "squash_output", False):
        raise ValueError(f"{zip_path}: squashed (tanh) outputs are not supported")
    fields = policy_card_fields(merged, damping_range, activation, pk.get("net_arch"), norm)
    if len(fields["observation"]["names"]) != obs_dim:
        raise ValueError(f"{zip_path}: the policy takes {obs_dim} observations, settings "
                         f"{ {k: merged[k] for k in ('observation', 'observation_history') if k in merged} } give "
                         f"{len(fields['observation']['names'])}: pass the run's settings with --settings "
                         "(e.g. observation_history=3 wheelbase_preview=true)")
    weights = {k: v.detach().cpu().numpy() for k, v in sb3_model.policy.state_dict().items()}
    card = {k: v for k, v in old_card.items() if k not in ("files",)}
    card |= {"algo": "PPO", "imported_from": {"zip": zip_path.name,
                                              "vecnormalize": None if stats_path is None else str(stats_path.relative_to(src)),
                                              "settings_from": origin}}
    if zoo is not None:
        card["env_id"] = zoo.args.get("env", card.get("env_id"))
        card["seed"] = zoo.args.get("seed", card.get("seed"))
        card["hyperparams"] = json.loads(json.dumps(zoo.config, default=str))
    card.setdefault("timesteps", int(sb3_model.num_timesteps))
    card |= fields
    card["architecture"]["log_std_init"] = pk.get("log_std_init")
    records = {name: (src / name).read_bytes() for name in OPTIONAL_JSON if (src / name).is_file()}
    return write_policy_folder(out_dir, card, weights, norm, records)


def import_main(argv: list[str] | None = None) -> int:
    """``ridegym import-sb3 SRC_DIR OUT_DIR --trust-pickle [--model M] [--settings S]``."""
    parser = argparse.ArgumentParser(
        prog="ridegym import-sb3",
        description="Convert a stable-baselines3 / RL Zoo run folder (*.zip + vecnormalize.pkl, RL Zoo's args.yml / "
                    "config.yml) into ridegym's safe policy folder, at the settings the run recorded. This executes "
                    "pickle from SRC_DIR: use it only on files you trust.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("src_dir", help="an RL Zoo run folder (logs/ppo/<env>_<n>) or a folder of one SB3 model")
    parser.add_argument("out_dir", help="the policy folder to write (the shipped format: ridegym/controllers/policy_format.py)")
    parser.add_argument("--trust-pickle", action="store_true",
                        help="confirm that SRC_DIR is trusted: its files are unpickled (they can run code)")
    parser.add_argument("--model", default=None,
                        help="final | best | a checkpoint's file name (default: final, else best)")
    parser.add_argument("--settings", default=None,
                        help="env settings the run does not record: JSON or key=value pairs, "
                             "e.g. 'damper_delay_s=0.003 observation_history=3'")
    args = parser.parse_args(argv)
    from ridegym.core.extras import missing_extra

    if (message := missing_extra("import-sb3", "torch", "stable_baselines3")) is not None:
        print(message, file=sys.stderr)
        return 2
    try:
        card = import_sb3(args.src_dir, args.out_dir, trust_pickle=args.trust_pickle,
                          settings=parse_settings(args.settings), model=args.model)
    except ValueError as exc:
        print(f"ridegym import-sb3: {exc}", file=sys.stderr)
        return 2
    s = card["settings"]
    print(f"wrote {args.out_dir} ({', '.join(sorted(card['files']))} + {CARD}) from {card['imported_from']['zip']}: "
          + ", ".join(f"{k}={s[k]}" for k in sorted(s)))
    return 0
