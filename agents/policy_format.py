"""The policy folder: data only, every file hashed in the card, loaded without unpickling.

A policy folder holds exactly these files (see docs/SECURITY.md)::

    card.json             settings, architecture, provenance, evaluations, files: {name: sha256}
    weights.safetensors   the SB3 policy's tensors (safetensors: a JSON header and raw arrays)
    normalisation.json    observation (and reward) normalisation statistics
    policy.onnx           the deployable graph: normalisation, actor, clip, action -> damping
    eval.json             optional: the held-out evaluation history (plain JSON)
    run.json              optional: the training run's configuration (plain JSON)

:func:`read_policy_folder` refuses a folder with a missing, unlisted or altered file, naming it;
nothing it calls unpickles or evaluates. Sub-folders (a run's ``checkpoints/``, ``tb/``) are
never read. :func:`import_sb3` converts a stable-baselines3 / RL Zoo folder (``*.zip`` +
``vecnormalize.pkl``): that one path does unpickle, so it runs only with ``trust_pickle=True``.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import json
import math
import sys
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ridegym.actions import DampingRange
from ridegym.files import atomic_write_bytes, output_set
from ridegym.features import MAX_HISTORY, feature_names
from ridegym.observation import observation_names

__all__ = [
    "CARD", "WEIGHTS", "NORMALISATION", "ONNX", "EVAL", "RUN", "ACTIVATIONS",
    "PolicyFolder", "sha256", "parse_policy_kwargs", "policy_card_fields", "actor_layers", "numpy_actor", "check_normalisation",
    "read_policy_folder", "write_policy_files", "write_policy_folder", "import_sb3", "import_main",
]

CARD = "card.json"
WEIGHTS = "weights.safetensors"
NORMALISATION = "normalisation.json"
ONNX = "policy.onnx"
EVAL = "eval.json"
RUN = "run.json"
REQUIRED = (WEIGHTS, NORMALISATION, ONNX)
OPTIONAL_JSON = (EVAL, RUN)  # plain JSON records, hashed but never needed to act
ALLOWED = frozenset((*REQUIRED, *OPTIONAL_JSON))

# activation name (card) <- torch.nn class name (policy_kwargs); the only names a card may hold
ACTIVATIONS = {"Tanh": "tanh", "ReLU": "relu", "ELU": "elu", "LeakyReLU": "leaky_relu", "Sigmoid": "sigmoid"}
_NUMPY_ACTIVATIONS = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
    "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))),
    "leaky_relu": lambda x: np.where(x > 0, x, 0.01 * x),
    "sigmoid": lambda x: 1.0 / (1.0 + np.exp(-x)),
}


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


# ----------------------------------------------------------------------------- policy_kwargs as data

def parse_policy_kwargs(text: str) -> dict[str, Any]:
    """Parse the RL Zoo's ``policy_kwargs`` string as data, never evaluating it.

    Allowed: ``dict(key=value, ...)`` calls, ``{...}`` / ``[...]`` / ``(...)`` displays, numbers,
    strings, True/False/None, a unary minus, and the activation names ``nn.Tanh``, ``nn.ReLU``,
    ``nn.ELU``, ``nn.LeakyReLU``, ``nn.Sigmoid`` (returned as the strings ``"Tanh"`` ...).

    :raises ValueError: naming the first construct that is not data.
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"policy_kwargs {text!r} is not valid: {exc}") from exc

    def value(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool, type(None))):
            return node.value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            inner = value(node.operand)
            if isinstance(inner, (int, float)) and not isinstance(inner, bool):
                return -inner
        if isinstance(node, (ast.List, ast.Tuple)):
            return [value(e) for e in node.elts]
        if isinstance(node, ast.Dict) and all(k is not None for k in node.keys):
            return {value(k): value(v) for k, v in zip(node.keys, node.values)}
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict"
                and not node.args and all(k.arg is not None for k in node.keywords)):
            return {k.arg: value(k.value) for k in node.keywords}
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "nn"
                and node.attr in ACTIVATIONS):
            return node.attr
        raise ValueError(f"policy_kwargs {text!r}: {ast.unparse(node)!r} is not data (allowed: dict(...), "
                         f"literals, nn.{', nn.'.join(ACTIVATIONS)})")

    out = value(tree.body)
    if not isinstance(out, dict):
        raise ValueError(f"policy_kwargs {text!r} must be a dict")
    return out


# ----------------------------------------------------------------------------- the actor as arrays

def actor_layers(weights: Mapping[str, np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """(W, b) of the actor in order: SB3's ``mlp_extractor.policy_net.<i>`` then ``action_net``.

    :raises ValueError: when a layer is missing or the shapes do not chain.
    """
    indices = sorted({int(k.split(".")[2]) for k in weights
                      if k.startswith("mlp_extractor.policy_net.") and k.endswith(".weight")})
    names = [f"mlp_extractor.policy_net.{i}" for i in indices] + ["action_net"]
    layers = []
    for name in names:
        w, b = weights.get(f"{name}.weight"), weights.get(f"{name}.bias")
        if w is None or b is None:
            raise ValueError(f"{WEIGHTS} has no {name}.weight / {name}.bias")
        w, b = np.asarray(w), np.asarray(b)
        if w.ndim != 2 or b.shape != (w.shape[0],) or (layers and layers[-1][0].shape[0] != w.shape[1]):
            raise ValueError(f"{WEIGHTS}: {name} has shapes {w.shape} / {b.shape} that do not chain")
        layers.append((w, b))
    if layers[-1][0].shape[0] != 4:
        raise ValueError(f"{WEIGHTS}: action_net gives {layers[-1][0].shape[0]} outputs, the env takes 4")
    return layers


def numpy_actor(weights: Mapping[str, np.ndarray], normalisation: Mapping[str, Any], activation: str,
                observations: np.ndarray) -> np.ndarray:
    """Reference forward pass in float64: normalise, actor MLP, clip to [-1, 1] (as SB3's predict)."""
    z = np.asarray(observations, dtype=np.float64)
    if normalisation.get("norm_obs", True):
        std = np.sqrt(np.asarray(normalisation["obs_var"]) + normalisation["epsilon"])
        z = np.clip((z - np.asarray(normalisation["obs_mean"])) / std, -normalisation["clip_obs"],
                    normalisation["clip_obs"])
    z = z.astype(np.float32).astype(np.float64)  # the policy sees float32, as in SB3
    layers = actor_layers(weights)
    f = _NUMPY_ACTIVATIONS[activation]
    for w, b in layers[:-1]:
        z = f(z @ w.T.astype(np.float64) + b)
    w, b = layers[-1]
    return np.clip(z @ w.T.astype(np.float64) + b, -1.0, 1.0)


def check_normalisation(norm: Any, obs_dim: int | None = None, where: str = NORMALISATION) -> dict[str, Any]:
    """Validate normalisation statistics (a JSON object); returns them with arrays as float64."""
    if not isinstance(norm, dict):
        raise ValueError(f"{where} must be a JSON object")
    for key in ("obs_mean", "obs_var", "clip_obs", "epsilon"):
        if key not in norm:
            raise ValueError(f"{where} has no {key!r}")
    out = dict(norm)
    for key in ("obs_mean", "obs_var"):
        try:
            arr = np.asarray(norm[key], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {key} is not a list of numbers") from exc
        if arr.ndim != 1 or not np.all(np.isfinite(arr)) or (obs_dim is not None and arr.size != obs_dim):
            raise ValueError(f"{where}: {key} must be {obs_dim or 'N'} finite numbers, got shape {arr.shape}")
        out[key] = arr
    if np.any(out["obs_var"] < 0):
        raise ValueError(f"{where}: obs_var has a negative entry")
    for key in ("clip_obs", "epsilon"):
        v = norm[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise ValueError(f"{where}: {key} must be a positive number, got {v!r}")
    return out


# ----------------------------------------------------------------------------- reading

@dataclass
class PolicyFolder:
    """A verified policy folder's contents (``onnx_bytes`` as read and hashed)."""

    path: Path
    card: dict[str, Any]
    weights: dict[str, np.ndarray]
    normalisation: dict[str, Any]
    onnx_bytes: bytes

    @property
    def activation(self) -> str:
        return self.card["architecture"]["activation"]

    @property
    def damping_range(self) -> DampingRange:
        return DampingRange(**self.card["damping_range"])

    @property
    def observation_kind(self) -> str:
        return self.card["observation"]["kind"]


def card_observation_names(kind: Any, settings: Mapping[str, Any]) -> tuple[str, ...]:
    """The observation's entries of a policy trained with ``settings``: the ``kind`` layout and
    the features appended (``observation_history``, ``wheelbase_preview``, :mod:`ridegym.features`)."""
    base = observation_names(kind)
    history = settings.get("observation_history", 0)
    preview = settings.get("wheelbase_preview", False)
    history = int(history) if isinstance(history, np.integer) else history
    preview = bool(preview) if isinstance(preview, np.bool_) else preview
    if not (isinstance(history, int) and not isinstance(history, bool) and 0 <= history <= MAX_HISTORY):
        raise ValueError(f"observation_history must be an integer in [0, {MAX_HISTORY}], got {history!r}")
    if not isinstance(preview, bool):
        raise ValueError(f"wheelbase_preview must be true or false, got {preview!r}")
    return base + feature_names(base, history, preview)


def _check_card(card: Any, where: Path) -> None:
    if not isinstance(card, dict):
        raise ValueError(f"{where} must be a JSON object")
    for key, kind in (("settings", dict), ("damping_range", dict), ("observation", dict), ("architecture", dict),
                      ("files", dict)):
        if not isinstance(card.get(key), kind):
            raise ValueError(f"{where} has no {key!r} object")
    try:
        DampingRange(**card["damping_range"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where} has an invalid damping_range: {exc}") from exc
    obs = card["observation"]
    try:
        names = card_observation_names(obs.get("kind"), card["settings"])
    except ValueError as exc:
        raise ValueError(f"{where}: observation: {exc}") from exc
    if list(obs.get("names", [])) != list(names):
        raise ValueError(f"{where}: observation names differ from ridegym's {obs.get('kind')!r} layout")
    if card["architecture"].get("activation") not in _NUMPY_ACTIVATIONS:
        raise ValueError(f"{where}: architecture activation must be one of {sorted(_NUMPY_ACTIVATIONS)}, "
                         f"got {card['architecture'].get('activation')!r}")


def read_policy_folder(path: str | Path) -> PolicyFolder:
    """Read and verify a policy folder; no file is unpickled or evaluated.

    :raises ValueError: naming the folder and file for a missing, unlisted, altered or malformed file.
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load as load_safetensors

    folder = Path(path)
    card_path = folder / CARD
    if not card_path.is_file():
        raise ValueError(f"policy folder {folder} has no {CARD}")
    try:
        card = json.loads(card_path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{card_path} is not valid JSON: {exc}") from exc
    _check_card(card, card_path)
    listed = card["files"]
    for name in listed:
        if name not in ALLOWED:
            raise ValueError(f"{card_path} lists {name!r}, which a policy folder may not hold "
                             f"(allowed: {sorted(ALLOWED)})")
    for name in REQUIRED:
        if name not in listed:
            raise ValueError(f"{card_path} does not list {name}")
    present = {p.name for p in folder.iterdir() if not p.is_dir()}
    unlisted = sorted(present - set(listed) - {CARD})
    if unlisted:
        raise ValueError(f"policy folder {folder} holds unlisted file(s) {unlisted}: refused "
                         f"(only files named with their SHA-256 in {CARD} may be present)")
    data: dict[str, bytes] = {}
    for name, digest in listed.items():
        f = folder / name
        if not f.is_file():
            raise ValueError(f"policy folder {folder} has no {name} (listed in {CARD})")
        data[name] = f.read_bytes()
        if sha256(data[name]) != digest:
            raise ValueError(f"{f} does not match its SHA-256 in {CARD}: altered or corrupt, refused")
    try:
        weights = load_safetensors(data[WEIGHTS])
    except (SafetensorError, ValueError, OSError) as exc:
        raise ValueError(f"{folder / WEIGHTS} is corrupt: {exc}") from exc
    try:
        norm = json.loads(data[NORMALISATION])
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{folder / NORMALISATION} is not valid JSON: {exc}") from exc
    obs_dim = len(card["observation"]["names"])
    norm = check_normalisation(norm, obs_dim, str(folder / NORMALISATION))
    layers = actor_layers(weights)
    if layers[0][0].shape[1] != obs_dim:
        raise ValueError(f"{folder / WEIGHTS}: the actor takes {layers[0][0].shape[1]} inputs, the card's "
                         f"observation has {obs_dim}")
    return PolicyFolder(folder, card, weights, norm, data[ONNX])


# ----------------------------------------------------------------------------- writing

def _json_bytes(obj: Any) -> bytes:
    return json.dumps(obj, indent=2, default=_json_default).encode()


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)


def write_policy_files(folder: str | Path, card: dict[str, Any], weights: Mapping[str, np.ndarray],
                       normalisation: Mapping[str, Any], records: Mapping[str, bytes] | None = None) -> dict[str, Any]:
    """Write a policy folder's files into ``folder`` (each atomically, the card last) and return the card.

    The card gets ``files`` (SHA-256 of each file); ``policy.onnx`` is built from the weights;
    ``records`` maps ``eval.json`` / ``run.json`` to their (JSON) bytes.
    """
    from safetensors.numpy import save as save_safetensors

    from .onnx_export import build_onnx

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.ascontiguousarray(v) for k, v in weights.items()}
    norm = {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in normalisation.items()}
    card = dict(card)
    card.pop("files", None)
    _check_card(card | {"files": {}}, folder / CARD)
    check_normalisation(norm, len(card["observation"]["names"]))
    blobs = {WEIGHTS: save_safetensors(arrays), NORMALISATION: _json_bytes(norm),
             ONNX: build_onnx(arrays, norm, card)}
    for name, blob in (records or {}).items():
        if name not in OPTIONAL_JSON:
            raise ValueError(f"a policy folder's records are {OPTIONAL_JSON}, not {name!r}")
        json.loads(blob)  # plain JSON only
        blobs[name] = blob
    for name, blob in blobs.items():
        atomic_write_bytes(folder / name, blob)
    card["files"] = {name: sha256(blob) for name, blob in blobs.items()}
    atomic_write_bytes(folder / CARD, _json_bytes(card))
    return card


def write_policy_folder(folder: str | Path, card: dict[str, Any], weights: Mapping[str, np.ndarray],
                        normalisation: Mapping[str, Any], records: Mapping[str, bytes] | None = None) -> dict[str, Any]:
    """:func:`write_policy_files` into a fresh folder moved into place as a whole."""
    with output_set(folder) as tmp:
        card = write_policy_files(tmp, card, weights, normalisation, records)
    return card


def ship_policy_folder(src: str | Path, dst: str | Path) -> Path:
    """Copy a trained policy (a run folder: the policy's files beside checkpoints and logs) to
    ``dst``: the card and the files it lists, verified first (:func:`read_policy_folder`) and
    written whole or not at all; ``dst`` must not exist."""
    import shutil

    from ridegym.files import output_set

    folder = read_policy_folder(src)
    dst = Path(dst)
    if dst.exists():
        raise ValueError(f"{dst} exists: remove it first to replace the policy")
    names = [CARD, *sorted(folder.card["files"])]
    with output_set(dst) as tmp:
        for name in names:
            shutil.copyfile(Path(src) / name, Path(tmp) / name)
    read_policy_folder(dst)
    return dst


def policy_card_fields(settings: Mapping[str, Any], damping_range: DampingRange, activation: str,
                       net_arch: Any, normalisation: Mapping[str, Any]) -> dict[str, Any]:
    """The card entries the loader and the exporter need (settings, range, observation, architecture)."""
    kind = settings.get("observation", "sensors")
    return {
        "settings": dict(settings),
        "damping_range": asdict(damping_range),
        "observation": {"kind": kind, "names": list(card_observation_names(kind, settings))},
        "architecture": {"net_arch": net_arch, "activation": activation},
        "normalisation": {k: v for k, v in normalisation.items() if not isinstance(v, (list, np.ndarray))},
    }


# ----------------------------------------------------------------------------- SB3 / RL Zoo import

def _find_one(src: Path, pattern: str) -> Path:
    found = sorted(p for p in src.rglob(pattern) if p.is_file())
    preferred = [p for p in found if p.name in ("policy.zip", "best_model.zip", "vecnormalize.pkl")]
    found = preferred or found
    if len(found) != 1:
        raise ValueError(f"{src}: expected one {pattern} file, found {[str(p) for p in found] or 'none'}")
    return found[0]


def import_sb3(src_dir: str | Path, out_dir: str | Path, trust_pickle: bool = False,
               settings: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Convert a stable-baselines3 / RL Zoo folder (``*.zip`` + ``vecnormalize.pkl``) to a policy folder.

    This EXECUTES pickle (SB3's zip holds cloudpickled fields, ``vecnormalize.pkl`` is a pickle):
    run it only on files you trust, with ``trust_pickle=True``. Settings come from the folder's
    ``card.json`` (an older ridegym folder), else from ``settings``, else ridegym's defaults.
    Needs the ``train`` extra (torch, stable-baselines3).

    :raises ValueError: without ``trust_pickle``, or when the source is not a PPO MlpPolicy folder.
    """
    src = Path(src_dir)
    if not trust_pickle:
        raise ValueError(f"importing {src} would execute pickle (SB3 zip fields and vecnormalize.pkl can run "
                         "code): pass --trust-pickle only for files you trust")
    import pickle

    from stable_baselines3 import PPO

    from ridegym.episodes import EnvSettings

    if not src.is_dir():
        raise ValueError(f"{src} is not a folder")
    zip_path = _find_one(src, "*.zip")
    stats_path = _find_one(src, "vecnormalize.pkl")
    model = PPO.load(str(zip_path), device="cpu")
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
    norm = {k: (np.asarray(v, dtype=np.float64) if k in ("obs_mean", "obs_var") else v) for k, v in norm.items()}
    old_card: dict[str, Any] = {}
    if (src / CARD).is_file():
        old_card = json.loads((src / CARD).read_text())
    defaults = EnvSettings()
    base = {"scenario": "training", "damper_delay_s": defaults.damper_delay_s, "control_hz": defaults.control_hz,
            "physics_hz": defaults.physics_hz, "objective": defaults.objective, "observation": defaults.observation}
    merged = base | dict(old_card.get("settings", {})) | dict(settings or {})
    merged.setdefault("delay_model", "thesis")  # folders written before the setting existed
    damping_range = DampingRange(**old_card["damping_range"]) if "damping_range" in old_card else defaults.damping_range
    pk = model.policy_kwargs
    act_cls = pk.get("activation_fn", model.policy.activation_fn)
    activation = ACTIVATIONS.get(getattr(act_cls, "__name__", str(act_cls)))
    if activation is None:
        raise ValueError(f"{zip_path}: activation {act_cls!r} is not one of {sorted(ACTIVATIONS)}")
    if getattr(model.policy, "squash_output", False):
        raise ValueError(f"{zip_path}: squashed (tanh) outputs are not supported")
    weights = {k: v.detach().cpu().numpy() for k, v in model.policy.state_dict().items()}
    card = {k: v for k, v in old_card.items() if k not in ("files",)}
    card |= {"algo": "PPO", "imported_from": {"zip": zip_path.name, "vecnormalize": stats_path.name}}
    card.setdefault("timesteps", int(model.num_timesteps))
    card |= policy_card_fields(merged, damping_range, activation, pk.get("net_arch"), norm)
    card["architecture"]["log_std_init"] = pk.get("log_std_init")
    records = {name: (src / name).read_bytes() for name in OPTIONAL_JSON if (src / name).is_file()}
    return write_policy_folder(out_dir, card, weights, norm, records)


def import_main(argv: list[str] | None = None) -> int:
    """``ridegym import-sb3 SRC_DIR OUT_DIR --trust-pickle``."""
    parser = argparse.ArgumentParser(
        prog="ridegym import-sb3",
        description="Convert a stable-baselines3 / RL Zoo policy folder (*.zip + vecnormalize.pkl) into ridegym's "
                    "safe policy folder. This executes pickle from SRC_DIR: use it only on files you trust.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("src_dir", help="the stable-baselines3 / RL Zoo folder (*.zip + vecnormalize.pkl)")
    parser.add_argument("out_dir", help="the policy folder to write (the shipped format: agents/policy_format.py)")
    parser.add_argument("--trust-pickle", action="store_true",
                        help="confirm that SRC_DIR is trusted: its files are unpickled (they can run code)")
    args = parser.parse_args(argv)
    try:
        card = import_sb3(args.src_dir, args.out_dir, trust_pickle=args.trust_pickle)
    except ValueError as exc:
        print(f"ridegym import-sb3: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out_dir} ({', '.join(sorted(card['files']))} + {CARD})")
    return 0
