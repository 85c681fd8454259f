"""PPO, SAC, TD3 and TQC (stable-baselines3, sb3-contrib) on the native vector env: training and resuming.

A trained policy is a folder of data files, each hashed in its card (see
:mod:`ridegym.controllers.policy_format` and docs/SECURITY.md)::

    card.json  weights.safetensors  normalisation.json  policy.onnx  eval.json

:class:`ridegym.controllers.policy.PolicyController` runs ``policy.onnx`` with onnxruntime, so inference needs neither torch
nor stable-baselines3. :func:`train` needs the ``train`` extra (imported inside it); its run
folder also holds ``run.json`` (the configuration it belongs to), ``checkpoints/step_<n>/``
(whole, hashed sets of model, statistics and, for an off-policy learner, its replay buffer) and
``tb/``. Hyperparameters come from ``agents/hyperparams/<algo>.yml``, the files RL Zoo reads too;
the learners and what differs between them are in :mod:`ridegym.agents.algorithms`.
"""

from __future__ import annotations

import io
import json
import re
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from ridegym.agents.algorithms import has_replay
from ridegym.agents.algorithms import policy_kwargs as _policy_kwargs

from ridegym import ENV_ID
from ridegym.controllers.policy_format import (
    ACTIVATIONS,
    CARD,
    EVAL,
    check_normalisation,
    policy_card_fields,
    read_policy_folder,
    sha256,
    write_policy_files,
)
from ridegym.controllers.policy_format import RUN as RUN_FILE
from ridegym.core.field_flags import fields_dataclass, flag_fields
from ridegym.core.files import atomic_write_bytes, load_json_bounded, output_set, parse_json_bounded
from ridegym.envs.episodes import LAW_FIELDS, EnvSettings
from ridegym.physics.scenarios import Scenario, TrainingSampler

__all__ = ["TrainConfig", "finetune_config", "TrainEnv", "ENV_FIELDS", "CARD_SETTINGS", "card_settings", "train",
           "load_hyperparams", "held_out_scenarios", "default_run_dir", "evaluation_entry", "HYPERPARAMS_PATH", "RUNS_DIR"]

HYPERPARAMS_PATH = Path(__file__).resolve().parent / "hyperparams" / "ppo.yml"
RUNS_DIR = Path("runs") / "ppo"
CHECKPOINT_RE = re.compile(r"step_(\d{9})")
CHECKPOINT_MODEL = "model.pt"
CHECKPOINT_STATS = "normalisation.json"
CHECKPOINT_MANIFEST = "manifest.json"
CHECKPOINT_REPLAY = "replay.safetensors"
#: an off-policy run keeps its newest checkpoints only (each holds the replay buffer)
KEEP_REPLAY_CHECKPOINTS = 2


def load_hyperparams(path: Path = HYPERPARAMS_PATH, env_id: str = ENV_ID) -> dict[str, Any]:
    """The RL Zoo YAML entry for ``env_id`` (zoo keys kept; see :data:`ridegym.agents.algorithms.ZOO_ONLY_KEYS`)."""
    from ridegym.core.files import load_yaml_bounded

    data = load_yaml_bounded(path)
    if not isinstance(data, dict) or env_id not in data:
        raise ValueError(f"{path} has no entry for {env_id!r}")
    return dict(data[env_id])


#: the env settings of a training run: every :class:`~ridegym.envs.episodes.EnvSettings` field a
#: command line can give, at the env's defaults (a field added there is a training setting here)
TrainEnv = fields_dataclass("TrainEnv", EnvSettings)
ENV_FIELDS = tuple(f.name for f in fields(TrainEnv))
#: the env settings every card and run record holds; the others only where they differ from the env's default
CARD_SETTINGS = ("scenario", "damper_delay_s", "delay_model", "control_hz", "physics_hz", "objective", "observation")
_ENV_DEFAULTS = {f.name: f.default for f in fields(TrainEnv)}


def card_settings(config: object, always: tuple[str, ...] = CARD_SETTINGS) -> dict[str, Any]:
    """The env's keyword settings of a configuration holding them as fields (:data:`TrainEnv`'s,
    or some of them): ``always`` each, then every other one the configuration has that differs
    from the env's default, and the law fields all when ``action_mode`` is a law's (what the
    actions mean: part of the policy, kept on its card). The one rule of the cards' ``settings``."""
    source = getattr(type(config), "FIELD_SOURCE", EnvSettings)  # the class its fields were made from
    env_defaults = {f.name: f.default for f in flag_fields(source)}
    settings = {name: getattr(config, name) for name in always}
    law_mode = getattr(config, "action_mode", "damping") != "damping"
    rest = [n for n in env_defaults if n not in always and hasattr(config, n)]
    for name in sorted(rest, key=lambda n: n in LAW_FIELDS):  # the law's last, as the cards have them
        value = getattr(config, name)
        if value != env_defaults[name] or (law_mode and name in LAW_FIELDS):
            settings[name] = value
    return settings


@dataclass
class TrainConfig(TrainEnv):  # type: ignore[misc, valid-type]  # its env fields are made from EnvSettings's
    """Everything a training run depends on (saved in the run's ``run.json`` and the policy card):
    the env's settings (the fields of :data:`TrainEnv`, one per setting of
    :class:`~ridegym.envs.episodes.EnvSettings`) and the run's own.

    The string under each of the run's own fields is its flag's help (``ridegym train``).
    """

    out_dir: str | None = None
    """run folder (None: runs/<algo>/<name from the settings>, e.g. runs/ppo/delay3ms_command_100hz_seed0)"""
    algo: str = "PPO"
    """the learner: PPO, SAC, TD3 or TQC (ridegym.agents.algorithms)"""
    seed: int = 0
    """seed of the training (the learner's, the env's scenario draws)"""
    total_timesteps: int | None = None
    """environment steps to train for (None: the YAML's n_timesteps)"""
    n_envs: int | None = None
    """parallel envs of the native vector env (None: the YAML's n_envs)"""
    eval_freq_steps: int = 50_000
    """steps between held-out evaluations"""
    n_eval_episodes: int = 16
    """held-out scenarios of each evaluation"""
    checkpoint_freq_steps: int = 50_000
    """steps between checkpoints (resume points)"""
    progress_bar: bool = True
    """show SB3's progress bar (stderr)"""
    tensorboard: bool = True
    """write tensorboard logs into <run folder>/tb"""
    hyperparams_path: str | None = None
    """RL Zoo YAML of the hyperparameters (None: agents/hyperparams/<algo>.yml)"""
    extra_hyperparams: dict[str, Any] = field(default_factory=dict)
    init_from: str | None = None
    """policy folder to start from: its actor and its observation normalisation (frozen) are copied,
    its env settings and the fine-tuning hyperparameters used (agents/finetune.py); None: from scratch"""
    critic_warmup_steps: int | None = None
    """with --init-from: environment steps during which only the critic learns, before the actor moves
    (None: agents/finetune.py's DEFAULT_CRITIC_WARMUP_STEPS)"""

    def __post_init__(self) -> None:
        from ridegym.agents.algorithms import algorithm

        self.algo = algorithm(self.algo).name  # ValueError naming the field; the canonical spelling
        if self.init_from and self.algo != "PPO":
            raise ValueError(f"init_from: fine-tuning from a policy folder is PPO's (algo {self.algo!r} asked)")

    def env_settings(self) -> dict[str, Any]:
        """The env's keyword settings (:func:`card_settings`)."""
        return card_settings(self)

    def hyperparams_file(self) -> Path:
        """The YAML the run reads: ``hyperparams_path``, else the algorithm's."""
        from ridegym.agents.algorithms import algorithm

        return Path(self.hyperparams_path) if self.hyperparams_path else algorithm(self.algo).hyperparams_path

    def run_dir(self) -> Path:
        return Path(self.out_dir) if self.out_dir else default_run_dir(self)


def finetune_config(folder: str | Path, critic_warmup_steps: int | None = None, **overrides: Any) -> TrainConfig:
    """A :class:`TrainConfig` that fine-tunes the policy folder (:mod:`ridegym.agents.finetune`):
    its env settings (observation, features, delay, rates), its hidden layers and activation for
    the actor and a critic as wide, the hyperparameters of
    :data:`~ridegym.agents.finetune.FINETUNE_HYPERPARAMS_PATH`; ``overrides`` replace any field
    (``extra_hyperparams`` are merged over the folder's architecture).

    :raises ValueError: naming the folder when it has no weights or its card holds a setting a
        training run does not have."""
    from ridegym.agents.finetune import FINETUNE_HYPERPARAMS_PATH, actor_settings

    actor = actor_settings(folder)
    torch_name = {v: k for k, v in ACTIVATIONS.items()}[actor["activation"]]
    yaml_kwargs = _policy_kwargs(load_hyperparams(FINETUNE_HYPERPARAMS_PATH))  # its log_std_init, say
    architecture = {"policy_kwargs": yaml_kwargs | {"activation_fn": torch_name,
                                                    "net_arch": {"pi": actor["hidden"], "vf": actor["hidden"]}}}
    extra = architecture | dict(overrides.pop("extra_hyperparams", {}))
    settings = dict(actor["settings"])
    unknown = sorted(set(settings) - set(TrainConfig.__dataclass_fields__))
    if unknown:  # a setting the run could not reproduce would train the actor on another env
        raise ValueError(f"policy folder {folder}: its card's settings {unknown} are not training settings")
    kwargs: dict[str, Any] = settings | dict(init_from=str(Path(folder)), critic_warmup_steps=critic_warmup_steps,
                                             hyperparams_path=str(FINETUNE_HYPERPARAMS_PATH), extra_hyperparams=extra)
    return TrainConfig(**(kwargs | overrides))


def _flag_words(settings: dict[str, Any]) -> str:
    """``settings`` as the command line's flags (``--name value``; a flag alone for True)."""
    words = []
    for name, value in settings.items():
        flag = "--" + name.replace("_", "-")
        if isinstance(value, bool):
            words.append(flag if value else "--no-" + flag[2:])
        else:
            words.append(f"{flag} {value:g}" if isinstance(value, float) or name.endswith("_hz") else f"{flag} {value}")
    return " ".join(words)


def default_run_dir(config: TrainConfig) -> Path:
    """``runs/ppo/delay3ms_command_100hz_seed0`` (plus the objective / observation when not the
    default, and every other setting that is not the env's default)."""
    name = f"delay{config.damper_delay_s * 1000:g}ms_{config.delay_model}_{config.control_hz:g}hz"
    if config.objective != "average":
        name += f"_{config.objective}"
    if config.observation != "sensors":
        name += f"_{config.observation}"
    if config.scenario != "training":
        name += f"_{config.scenario}"
    if config.action_mode != "damping":
        name += f"_{config.action_mode}_{config.inner_law}_{config.inner_law_hz:g}hz"
    if config.observation_history:
        name += f"_history{config.observation_history}"
    if config.wheelbase_preview:
        name += "_preview"
    named = {"damper_delay_s", "delay_model", "control_hz", "physics_hz", "objective", "observation", "scenario",
             "observation_history", "wheelbase_preview", *LAW_FIELDS}
    for key, value in config.env_settings().items():
        if key not in named and value != _ENV_DEFAULTS[key]:
            name += f"_{key}{value:g}" if isinstance(value, float) else f"_{key}{value}"
    runs = RUNS_DIR if config.algo == "PPO" else RUNS_DIR.parent / config.algo.lower()
    return runs / f"{name}_seed{config.seed}"


EVAL_SEED = 20_131_001  # held-out evaluation scenarios are drawn with this seed


def held_out_scenarios(n: int, seed: int = EVAL_SEED) -> list[Scenario]:
    """``n`` fixed scenarios from the held-out split of the training sampler."""
    rng = np.random.default_rng(seed)
    sampler = TrainingSampler(split="held_out")
    return [sampler.sample(rng).replace(name=f"held_out_{i}") for i in range(n)]


# ----------------------------------------------------------------------------- run records

def _run_identity(config: TrainConfig, hp: dict[str, Any], n_envs: int) -> dict[str, Any]:
    """What makes two runs the same run (a resume must match it; the step budget may grow)."""
    return json.loads(json.dumps({
        "settings": config.env_settings(), "seed": config.seed, "n_envs": n_envs,
        **({"algo": config.algo} if config.algo != "PPO" else {}),  # a PPO run's identity as before
        "hyperparams": {k: v for k, v in hp.items() if k != "n_timesteps"},
        "eval_freq_steps": config.eval_freq_steps, "n_eval_episodes": config.n_eval_episodes,
        # a fine-tuning run is also the policy it starts from (by its weights' hash) and its warm-up
        **({"init_from": {"policy": config.init_from, "files": read_policy_folder(config.init_from).card["files"]},
            "critic_warmup_steps": config.critic_warmup_steps} if config.init_from else {}),
    }, default=str))


def _differences(old: Any, new: Any, prefix: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new), key=str):
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in old or key not in new:
                out.append(f"{name}: {old.get(key, '<absent>')!r} -> {new.get(key, '<absent>')!r}")
            else:
                out += _differences(old[key], new[key], name)
        return out
    return [] if old == new else [f"{prefix}: {old!r} -> {new!r}"]


def _claim_run_dir(out: Path, identity: dict[str, Any]) -> None:
    """Refuse a finished run or a run of another configuration; else record the configuration."""
    if (out / CARD).exists():
        raise ValueError(f"{out} holds a finished run ({CARD} present): it is never overwritten; "
                         "choose another --out-dir")
    run_file = out / RUN_FILE
    if run_file.exists():
        try:
            saved = load_json_bounded(run_file)["config"]
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{run_file} is corrupt ({exc}): cannot tell which run {out} holds") from exc
        diff = _differences(saved, identity)
        if diff:
            raise ValueError(f"{out} holds a run of another configuration; resuming it would mix them. "
                             f"Differences (saved -> asked): {'; '.join(diff)}. Choose another --out-dir.")
        return
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(run_file, json.dumps({"config": identity}, indent=2).encode())


def _vecnormalize_stats(venv) -> dict[str, Any]:
    """VecNormalize's whole state as JSON-able data (observation and return statistics)."""
    return {
        "norm_obs": bool(venv.norm_obs), "norm_reward": bool(venv.norm_reward),
        "obs_mean": np.asarray(venv.obs_rms.mean, dtype=np.float64).tolist(),
        "obs_var": np.asarray(venv.obs_rms.var, dtype=np.float64).tolist(),
        "obs_count": float(venv.obs_rms.count),
        "ret_mean": float(np.asarray(venv.ret_rms.mean)), "ret_var": float(np.asarray(venv.ret_rms.var)),
        "ret_count": float(venv.ret_rms.count),
        "clip_obs": float(venv.clip_obs), "clip_reward": float(venv.clip_reward),
        "gamma": float(venv.gamma), "epsilon": float(venv.epsilon),
    }


def _restore_vecnormalize(venv, stats: dict[str, Any]) -> None:
    venv.obs_rms.mean = np.asarray(stats["obs_mean"], dtype=np.float64)
    venv.obs_rms.var = np.asarray(stats["obs_var"], dtype=np.float64)
    venv.obs_rms.count = float(stats["obs_count"])
    venv.ret_rms.mean = np.float64(stats["ret_mean"])
    venv.ret_rms.var = np.float64(stats["ret_var"])
    venv.ret_rms.count = float(stats["ret_count"])


def _checkpoint_files(folder: Path) -> set[str]:
    """What ridegym writes in a checkpoint folder (a folder holding anything else is not replaced)."""
    return {CHECKPOINT_MODEL, CHECKPOINT_STATS, CHECKPOINT_MANIFEST, CHECKPOINT_REPLAY}


def _model_state(model) -> dict[str, Any]:
    """The tensors a checkpoint keeps: ``{"policy", "optimizers": {name: state}, "variables":
    {name: tensor}}`` (SB3's own list, :func:`ridegym.agents.algorithms.state_names`: each
    optimiser, SAC's and TQC's entropy coefficient)."""
    from ridegym.agents.algorithms import state_names
    from stable_baselines3.common.save_util import recursive_getattr

    dicts, variables = state_names(model)
    return {"policy": model.policy.state_dict(),
            "optimizers": {name: recursive_getattr(model, name).state_dict() for name in dicts if name != "policy"},
            "variables": {name: recursive_getattr(model, name).detach().clone() for name in variables}}


def _saved_optimizers(tensors: Mapping[str, Any]) -> dict[str, Any] | None:
    """A checkpoint's optimiser states by attribute name (PPO's earlier ``{"policy", "optimizer"}``
    checkpoints read as well)."""
    if "optimizer" in tensors:
        return {"policy.optimizer": tensors["optimizer"]}
    found = tensors.get("optimizers")
    return dict(found) if isinstance(found, dict) else None


def _load_model_state(model, tensors: Mapping[str, Any]) -> None:
    """Put a checkpoint's tensors (:func:`_model_state`, checked by :func:`_check_fits`) into ``model``."""
    import torch
    from stable_baselines3.common.save_util import recursive_getattr

    model.policy.load_state_dict(tensors["policy"])
    for name, state in (_saved_optimizers(tensors) or {}).items():
        recursive_getattr(model, name).load_state_dict(state)
    with torch.no_grad():
        for name, value in (tensors.get("variables") or {}).items():
            recursive_getattr(model, name).copy_(value)


def _write_checkpoint(ckpt_dir: Path, model, venv, identity_sha: str) -> Path:
    """``checkpoints/step_<n>/``: model + optimizer tensors, statistics, an off-policy learner's
    replay buffer, manifest; moved in whole. An off-policy run keeps only its
    :data:`KEEP_REPLAY_CHECKPOINTS` newest (each holds the buffer)."""
    import torch

    buf = io.BytesIO()
    torch.save(_model_state(model), buf)
    blobs = {CHECKPOINT_MODEL: buf.getvalue(),
             CHECKPOINT_STATS: json.dumps(_vecnormalize_stats(venv)).encode()}
    manifest: dict[str, Any] = {"timesteps": int(model.num_timesteps), "n_updates": int(model._n_updates),
                                "run": identity_sha}
    off_policy = has_replay(model)
    if off_policy:
        from ridegym.agents.algorithms import replay_arrays
        from safetensors.numpy import save as save_safetensors

        arrays, position = replay_arrays(model)
        blobs[CHECKPOINT_REPLAY] = save_safetensors(arrays)
        manifest["replay"] = position
    manifest["files"] = {name: sha256(blob) for name, blob in blobs.items()}
    final = ckpt_dir / f"step_{int(model.num_timesteps):09d}"
    with output_set(final, index=_checkpoint_files) as tmp:  # the names below: ridegym's, in any version
        for name, blob in blobs.items():
            (tmp / name).write_bytes(blob)
        (tmp / CHECKPOINT_MANIFEST).write_bytes(json.dumps(manifest).encode())
    if off_policy:
        import shutil

        older = sorted((int(m.group(1)), p) for p in ckpt_dir.iterdir()
                       if p.is_dir() and (m := CHECKPOINT_RE.fullmatch(p.name)))[:-KEEP_REPLAY_CHECKPOINTS]
        for _, folder in older:
            if {p.name for p in folder.iterdir()} <= _checkpoint_files(folder):  # ridegym's files only
                shutil.rmtree(folder)
    return final


def _read_checkpoint(folder: Path, identity_sha: str) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """(manifest, tensors, statistics) of a checkpoint folder, verified; ValueError naming the bad file.
    An off-policy checkpoint's replay rows are ``tensors["replay"]`` (arrays)."""
    import torch

    manifest_path = folder / CHECKPOINT_MANIFEST
    try:
        manifest = parse_json_bounded(manifest_path.read_bytes(), manifest_path)
        files, steps = manifest["files"], int(manifest["timesteps"])
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{manifest_path} is missing or corrupt ({exc})") from exc
    if manifest.get("run") != identity_sha:
        raise ValueError(f"{manifest_path} belongs to another run configuration")
    match = CHECKPOINT_RE.fullmatch(folder.name)
    if match is None or steps != int(match.group(1)):
        raise ValueError(f"{manifest_path} says {steps} steps, the folder name another")
    data = {}
    names = (CHECKPOINT_MODEL, CHECKPOINT_STATS) + ((CHECKPOINT_REPLAY,) if "replay" in manifest else ())
    for name in names:
        try:
            data[name] = (folder / name).read_bytes()
        except OSError as exc:
            raise ValueError(f"{folder / name} is missing ({exc})") from exc
        if sha256(data[name]) != files.get(name):
            raise ValueError(f"{folder / name} does not match its SHA-256 in {CHECKPOINT_MANIFEST} (truncated or altered)")
    try:
        tensors = torch.load(io.BytesIO(data[CHECKPOINT_MODEL]), weights_only=True, map_location="cpu")
        stats = check_normalisation(json.loads(data[CHECKPOINT_STATS]), where=str(folder / CHECKPOINT_STATS))
        if CHECKPOINT_REPLAY in data:
            from safetensors.numpy import load as load_safetensors

            tensors["replay"] = load_safetensors(data[CHECKPOINT_REPLAY])
    except Exception as exc:  # torch's unpickler-free loader and safetensors raise several kinds
        raise ValueError(f"{folder}: cannot read the checkpoint ({exc})") from exc
    return manifest, tensors, stats


def _shape_mismatch(saved: Mapping[str, Any], current: Mapping[str, Any]) -> str | None:
    """The first difference in tensor names or shapes between two state dicts (None: they fit)."""
    if set(saved) != set(current):
        return f"tensors {sorted(set(saved) ^ set(current))[:3]} are in one of the two only"
    for name, tensor in current.items():
        shape = tuple(getattr(saved[name], "shape", ()))
        if shape != tuple(tensor.shape):
            return f"{name} is {list(shape)} in the checkpoint, {list(tensor.shape)} in this run's network"
    return None


def _check_fits(folder: Path, tensors: dict[str, Any], stats: dict[str, Any], model, venv,
               manifest: Mapping[str, Any] | None = None) -> None:
    """Refuse a checkpoint whose tensors, statistics or replay rows do not fit this run's network,
    learner and env (loading it would fail half-way, leaving the network partly overwritten).

    :raises ValueError: naming the checkpoint and the first mismatch.
    """
    from ridegym.agents.algorithms import check_replay, state_names
    from stable_baselines3.common.save_util import recursive_getattr

    policy, optimizers = tensors.get("policy"), _saved_optimizers(tensors)
    if not isinstance(policy, dict) or optimizers is None:
        raise ValueError(f"{folder}: the checkpoint has no policy and optimizer state")
    dicts, variables = state_names(model)
    problem = _shape_mismatch(policy, model.policy.state_dict())
    if problem is None and sorted(optimizers) != sorted(n for n in dicts if n != "policy"):
        problem = f"its optimisers {sorted(optimizers)} are not this learner's {sorted(n for n in dicts if n != 'policy')}"
    for name, optimizer in optimizers.items() if problem is None else ():
        problem = _optimizer_mismatch(optimizer, recursive_getattr(model, name))
        if problem:
            problem = f"{name}: {problem}"
            break
    saved_vars = tensors.get("variables") or {}
    if problem is None and sorted(saved_vars) != sorted(variables):
        problem = f"its tensors {sorted(saved_vars)} are not this learner's {sorted(variables)}"
    for name in variables if problem is None else ():
        if tuple(getattr(saved_vars[name], "shape", ())) != tuple(recursive_getattr(model, name).shape):
            problem = f"{name} has another shape"
    obs_dim = int(np.prod(venv.observation_space.shape))
    if problem is None and len(np.ravel(stats["obs_mean"])) != obs_dim:
        problem = f"the observation statistics have {len(np.ravel(stats['obs_mean']))} entries, the env {obs_dim}"
    off_policy = has_replay(model)
    if problem is None and off_policy != ("replay" in tensors):
        problem = "an off-policy learner needs its replay buffer" if off_policy else "it holds a replay buffer"
    if problem is None and off_policy:
        try:
            check_replay(model, tensors["replay"], (manifest or {}).get("replay") or {})
        except (ValueError, KeyError, TypeError) as exc:
            problem = str(exc)
    if problem:
        raise ValueError(f"{folder}: the checkpoint does not fit this run: {problem}")


def _optimizer_mismatch(saved: Any, optimizer) -> str | None:
    """The first difference between a saved optimiser state and ``optimizer`` (None: it fits)."""
    params = [p for group in optimizer.param_groups for p in group["params"]]
    groups = saved.get("param_groups") if isinstance(saved, dict) else None
    if not isinstance(groups, list) or ([len(g.get("params", ())) for g in groups]
                                        != [len(g["params"]) for g in optimizer.param_groups]):
        return "the optimizer's parameter groups differ"
    for index, state in (saved.get("state") or {}).items():
        for key, value in state.items():
            shape = tuple(getattr(value, "shape", ()))
            if shape and not (isinstance(index, int) and 0 <= index < len(params)
                              and shape == tuple(params[index].shape)):
                return f"optimizer state {index}.{key} is {list(shape)}, not the shape of its parameter"
    return None


def _latest_checkpoint(ckpt_dir: Path, identity_sha: str, model=None, venv=None) -> tuple[tuple | None, list[str]]:
    """The newest whole, verified checkpoint (manifest, tensors, stats) and the bad ones skipped.

    Only folders named ``step_<9 digits>`` are considered; any other name is ignored. With
    ``model`` and ``venv``, a checkpoint whose tensor shapes or statistics do not fit them is
    skipped too (hashes can match on a checkpoint of another network).
    """
    skipped: list[str] = []
    if not ckpt_dir.is_dir():
        return None, skipped
    candidates = sorted((int(m.group(1)), p) for p in ckpt_dir.iterdir()
                        if p.is_dir() and (m := CHECKPOINT_RE.fullmatch(p.name)))
    for _, folder in reversed(candidates):
        try:
            found = _read_checkpoint(folder, identity_sha)
            if model is not None:
                _check_fits(folder, found[1], found[2], model, venv, found[0])
            return found, skipped
        except ValueError as exc:
            skipped.append(str(exc))
            print(f"ridegym train: skipped checkpoint {folder.name}: {exc}", file=sys.stderr)
    return None, skipped


# ----------------------------------------------------------------------------- training

def evaluation_entry(results: list[dict]) -> dict[str, Any]:
    """A held-out evaluation's record (one entry of ``eval.json``'s history and the card's
    ``evaluations``) from its episodes' metrics: ``average_grip_index`` is the mean score
    (:func:`ridegym.physics.metrics.mean_score`: 0 for a failed episode), ``failures`` the failed episodes
    behind it, ``mean_return`` the mean return."""
    from ridegym.physics.metrics import mean_score

    score = mean_score(results)
    return {"average_grip_index": score.mean, "mean_return": float(np.mean([r["return"] for r in results])),
            "failures": score.n_failed}


def _check_env_kwargs(env_kwargs: Any, settings: dict[str, Any], where: Path) -> None:
    """A hyperparameter file's ``env_kwargs`` (RL Zoo's, written by ``ridegym tune``) must be the
    run's settings: training elsewhere would not be the tuned run. Unset settings are the env's defaults."""
    if not env_kwargs:
        return
    defaults = TrainConfig()
    wanted = {k: getattr(defaults, k) for k in env_kwargs if hasattr(defaults, k)}
    asked = wanted | settings
    diff = [f"{k}: file {v!r}, run {asked.get(k, '<unset>')!r}" for k, v in dict(env_kwargs).items() if asked.get(k) != v]
    if diff:
        raise ValueError(f"{where}: env_kwargs differ from this run's settings ({'; '.join(diff)}): "
                         "pass the matching flags")


def train(config: TrainConfig, baselines: dict[str, float] | None = None,
          on_evaluation: Callable[[int, float], None] | None = None) -> dict[str, Any]:
    """Train (or resume) the run's learner (``config.algo``: PPO, SAC, TD3, TQC); write the policy
    folder into the run folder; return the card.

    The run folder is ``config.out_dir`` or :func:`default_run_dir`. A folder holding a finished
    run (``card.json``) is refused; one holding a run of another configuration is refused naming
    the differences; otherwise training resumes from the newest whole, verified checkpoint and
    keeps only the evaluations made up to it.

    :param baselines: name -> a baseline's mean score on the held-out evaluation scenarios
        (:func:`ridegym.physics.metrics.mean_score`); the card records the wall time at which the policy's mean
        score (:func:`evaluation_entry`: a failed episode scores 0) first passed each.
    :param on_evaluation: called after every held-out evaluation with (timesteps, mean score);
        an exception it raises ends training and propagates (the run stays resumable).
    """
    import torch
    from ridegym.agents.algorithms import algorithm, model_kwargs, restore_replay
    from ridegym.agents.sb3_adapter import make_sb3_vec_env
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from ridegym.envs.evaluation import evaluate_batch

    torch.set_num_threads(1)
    algo = algorithm(config.algo)
    hp_file = config.hyperparams_file()
    hp = load_hyperparams(hp_file) | config.extra_hyperparams
    total = int(config.total_timesteps or float(hp["n_timesteps"]))
    n_envs = int(config.n_envs or hp.get("n_envs", 8))
    settings = config.env_settings()
    EnvSettings(**settings)  # bad settings fail before any file is written
    _check_env_kwargs(hp.get("env_kwargs"), settings, hp_file)
    pk = _policy_kwargs(hp, algo.default_activation)
    kwargs = model_kwargs(hp, algo, pk)  # a bad learner setting fails before any file is written too
    learner = algo.load_class()
    out = config.run_dir()
    identity = _run_identity(config, hp, n_envs)
    identity_sha = sha256(json.dumps(identity, sort_keys=True).encode())
    _claim_run_dir(out, identity)
    ckpt_dir = out / "checkpoints"

    # VecMonitor: the episodes' raw returns and lengths, which SB3 logs as rollout/* (as RL Zoo's Monitor does)
    venv = VecNormalize(VecMonitor(make_sb3_vec_env(n_envs, seed=config.seed, **settings)), norm_obs=True,
                        norm_reward=True, gamma=float(hp.get("gamma", 0.99)))
    try:
        model = learner(hp.get("policy", "MlpPolicy"), venv, seed=config.seed, device="cpu", verbose=0,
                        tensorboard_log=str(out / "tb") if config.tensorboard else None, **kwargs)
        initialisation: dict[str, Any] | None = None
        freeze = None
        if config.init_from:
            from ridegym.agents.finetune import ActorFreeze, initialise_from_folder, warmup_steps

            # copied before a checkpoint is looked for: the checkpoint then replaces the weights, and
            # the folder's normalisation stays frozen either way
            initialisation = initialise_from_folder(model, venv, config.init_from)
            freeze = ActorFreeze(warmup_steps(config.critic_warmup_steps))
        resume, skipped = _latest_checkpoint(ckpt_dir, identity_sha, model, venv)
        history: list[dict[str, Any]] = []
        resumed_from = 0
        if resume is not None:
            manifest, tensors, stats = resume
            _load_model_state(model, tensors)
            if algo.off_policy:
                restore_replay(model, tensors["replay"], manifest["replay"])
            _restore_vecnormalize(venv, stats)
            model.num_timesteps = resumed_from = int(manifest["timesteps"])
            model._n_updates = int(manifest["n_updates"])
            if (out / EVAL).is_file():
                try:
                    saved = load_json_bounded(out / EVAL)["history"]
                except (ValueError, KeyError, TypeError):
                    saved = []
                # the abandoned branch's evaluations (after the checkpoint) are dropped
                history = [h for h in saved if int(h["timesteps"]) <= resumed_from]
        passed: dict[str, float] = {}
        for entry in history:
            for name, score in (baselines or {}).items():
                if name not in passed and entry["average_grip_index"] > score:
                    passed[name] = entry["wall_time_s"]
        scenarios = held_out_scenarios(config.n_eval_episodes)
        eval_settings = EnvSettings(**settings)

        class RunCallback(BaseCallback):
            """Held-out evaluations every ``eval_freq_steps``; a checkpoint at the first rollout
            start after every ``checkpoint_freq_steps`` (weights just updated, so a consistent set;
            an off-policy learner's rollout is its ``train_freq`` steps, its update after it)."""

            def _on_training_start(self) -> None:
                self.next_eval = (self.num_timesteps // config.eval_freq_steps + 1) * config.eval_freq_steps
                self.next_ckpt = (self.num_timesteps // config.checkpoint_freq_steps + 1) * config.checkpoint_freq_steps
                self.wall_offset = history[-1]["wall_time_s"] if history else 0.0
                self.t0 = time.perf_counter()
                if initialisation is not None and not history:
                    self.evaluate()  # step 0: the policy it starts from, as copied

            def _on_rollout_start(self) -> None:
                if freeze is not None:  # the update after this rollout: the critic alone during the warm-up
                    freeze.apply(self.model)
                if self.num_timesteps >= self.next_ckpt:
                    _write_checkpoint(ckpt_dir, self.model, venv, identity_sha)
                    self.next_ckpt = (self.num_timesteps // config.checkpoint_freq_steps + 1) * config.checkpoint_freq_steps

            def _on_step(self) -> bool:
                if self.num_timesteps >= self.next_eval:
                    self.next_eval += config.eval_freq_steps
                    self.evaluate()
                return True

            def _on_training_end(self) -> None:
                if not history or history[-1]["timesteps"] != self.num_timesteps:
                    self.evaluate()

            def evaluate(self) -> None:
                policy = self.model.policy

                def act(obs: np.ndarray) -> np.ndarray:
                    actions, _ = policy.predict(venv.normalize_obs(obs), deterministic=True)
                    return actions

                results = evaluate_batch(act, scenarios, eval_settings)
                wall = self.wall_offset + time.perf_counter() - self.t0
                entry: dict[str, Any] = ({"timesteps": int(self.num_timesteps), "wall_time_s": round(wall, 1)}
                                         | evaluation_entry(results))
                grip = entry["average_grip_index"]
                history.append(entry)
                for name, score in (baselines or {}).items():
                    if name not in passed and grip > score:
                        passed[name] = entry["wall_time_s"]
                self.logger.record("eval/average_grip_index", grip)
                self.logger.record("eval/mean_return", entry["mean_return"])
                atomic_write_bytes(out / EVAL, json.dumps({"history": history, "passed": passed}).encode())
                if on_evaluation is not None:
                    on_evaluation(entry["timesteps"], grip)

        callback = RunCallback()
        remaining = max(0, total - model.num_timesteps)
        if remaining > 0:
            model.learn(remaining, callback=callback, progress_bar=config.progress_bar, reset_num_timesteps=False,
                        tb_log_name=algo.name.lower())
        wall = history[-1]["wall_time_s"] if history else 0.0
        eval_json = json.dumps({"history": history, "passed": passed}).encode()
        stats = _vecnormalize_stats(venv)
        card = {
            "algo": algo.name,
            "git_commit": _git_commit(),
            "env_id": ENV_ID,
            **policy_card_fields(config.env_settings(), EnvSettings(**settings).damping_range,
                                 ACTIVATIONS[pk["activation_fn"]], pk.get("net_arch"), stats),
            "seed": config.seed,
            "timesteps": int(model.num_timesteps),
            "n_envs": n_envs,
            "wall_time_s": round(wall, 1),
            "hyperparams": dict(hp),
            "evaluations": history,
            "passed_baselines_at_wall_s": passed,
            "resumed_from_timesteps": resumed_from,
            "skipped_checkpoints": skipped,
            "command": f"python scripts/train.py --out-dir {out} --seed {config.seed} "
                       + (f"--algo {algo.name} " if algo.name != "PPO" else "")
                       + f"--damper-delay-s {config.damper_delay_s} --delay-model {config.delay_model} "
                       f"--control-hz {config.control_hz} --total-timesteps {total}"
                       + "".join(f" {_flag_words({k: v})}" for k, v in config.env_settings().items()
                                 if k not in ("damper_delay_s", "delay_model", "control_hz")
                                 and (v != _ENV_DEFAULTS[k] or k in LAW_FIELDS)),
        }
        if initialisation is not None and freeze is not None:
            card["initialisation"] = initialisation
            card["critic_warmup_steps"] = freeze.until_steps
            card["command"] += f" --init-from {config.init_from} --critic-warmup-steps {freeze.until_steps}"
        if algo.name == "PPO":
            card["architecture"]["log_std_init"] = pk.get("log_std_init")
        weights = {k: v.detach().cpu().numpy() for k, v in model.policy.state_dict().items()}
        return write_policy_files(out, card, weights, stats, {EVAL: eval_json, RUN_FILE: (out / RUN_FILE).read_bytes()})
    finally:
        venv.close()


def _git_commit() -> str:
    """The checkout's commit, or "" outside a git checkout (provenance only)."""
    import subprocess

    try:
        done = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent, capture_output=True,
                              text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return ""
    return done.stdout.strip() if done.returncode == 0 else ""
