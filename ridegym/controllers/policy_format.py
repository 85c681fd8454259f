"""The policy folder: data only, every file hashed in the card, loaded without unpickling.

A policy folder holds exactly these files (see docs/SECURITY.md)::

    card.json             settings, architecture, provenance, evaluations, files: {name: sha256}
    weights.safetensors   the SB3 policy's tensors (safetensors: a JSON header and raw arrays)
    normalisation.json    observation (and reward) normalisation statistics
    policy.onnx           the deployable graph: normalisation, actor, clip, action -> damping
    eval.json             optional: the held-out evaluation history (plain JSON)
    run.json              optional: the training run's configuration (plain JSON)

:func:`read_policy_folder` refuses a folder with a missing, unlisted or altered file, a symbolic
link, a file over its size cap (:data:`MAX_FILE_BYTES`), invalid card settings, or a graph that is
not the one ridegym builds from the weights, naming it; nothing it calls unpickles or evaluates.
Sub-folders (a run's ``checkpoints/``, ``tb/``) are never read. :func:`ridegym.agents.sb3_import.import_sb3`
converts a stable-baselines3 / RL Zoo run: that one path does unpickle, so it runs only with
``trust_pickle=True``.
"""

from __future__ import annotations

import ast
import hashlib
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from ridegym.controllers.policy_graph import (
    WEIGHTS,
    actor_layers,
    actor_squash,
    build_onnx,
    card_feature_recipe,
    check_onnx,
    verified_graph,
)
from ridegym.core.files import atomic_write_bytes, load_json_bounded, output_set, parse_json_bounded, read_capped
from ridegym.core.paths import LAB_DIR
from ridegym.envs.features import MAX_HISTORY, feature_names
from ridegym.physics.actions import DampingRange
from ridegym.physics.observation import observation_names

__all__ = [
    "CARD", "WEIGHTS", "NORMALISATION", "ONNX", "EVAL", "RUN", "ACTIVATIONS", "MAX_FILE_BYTES",
    "PolicyFolder", "sha256", "parse_policy_kwargs", "policy_card_fields",
    "numpy_actor", "check_normalisation", "read_policy_folder", "write_policy_files", "write_policy_folder",
]

CARD = "card.json"
NORMALISATION = "normalisation.json"
ONNX = "policy.onnx"
EVAL = "eval.json"
RUN = "run.json"
REQUIRED = (WEIGHTS, NORMALISATION, ONNX)
OPTIONAL_JSON = (EVAL, RUN)  # plain JSON records, hashed but never needed to act
ALLOWED = frozenset((*REQUIRED, *OPTIONAL_JSON))
SHIPPED_POLICY_DIR = LAB_DIR / "policies"
"""The installed package's policy folders (the lab's ``policies/``), the only ones that may come without weights."""
_MIB = 1 << 20
#: the largest size of each file of a policy folder [bytes]; each is read once, with its cap (the
#: shipped policies' files are under 0.4 MB: the caps leave room for much wider networks)
MAX_FILE_BYTES = {CARD: 4 * _MIB, WEIGHTS: 64 * _MIB, NORMALISATION: 4 * _MIB, ONNX: 64 * _MIB, EVAL: 16 * _MIB,
                  RUN: 4 * _MIB}
#: the card settings a loaded policy reads directly (the others have defaults)
REQUIRED_SETTINGS = ("control_hz", "damper_delay_s")

# activation name (card) <- torch.nn class name (policy_kwargs); the only names a card may hold
ACTIVATIONS = {"Tanh": "tanh", "ReLU": "relu", "ELU": "elu", "LeakyReLU": "leaky_relu", "Sigmoid": "sigmoid"}
_NUMPY_ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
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
            return {value(k): value(v) for k, v in zip(node.keys, node.values) if k is not None}  # none is None (above)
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


def numpy_actor(weights: Mapping[str, np.ndarray], normalisation: Mapping[str, Any], activation: str,
                observations: np.ndarray) -> np.ndarray:
    """Reference forward pass in float64: normalise, actor MLP, then bounded to [-1, 1] as SB3's
    deterministic ``predict`` bounds it (clipped for PPO, tanh for SAC, TD3 and TQC)."""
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
    out = z @ w.T.astype(np.float64) + b
    return np.tanh(out) if actor_squash(weights) == "tanh" else np.clip(out, -1.0, 1.0)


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
    """A verified policy folder's contents (``onnx_bytes`` as read and hashed); ``weights`` is
    None for a shipped deployment copy (:func:`read_policy_folder`), whose graph is the artefact."""

    path: Path
    card: dict[str, Any]
    weights: dict[str, np.ndarray] | None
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
    the features appended (``observation_history``, ``wheelbase_preview``, :mod:`ridegym.envs.features`)."""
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
    try:
        card_feature_recipe(card)
    except (ValueError, TypeError, KeyError) as exc:
        raise ValueError(f"{where}: {exc}") from exc
    if card["architecture"].get("activation") not in _NUMPY_ACTIVATIONS:
        raise ValueError(f"{where}: architecture activation must be one of {sorted(_NUMPY_ACTIVATIONS)}, "
                         f"got {card['architecture'].get('activation')!r}")


def _check_settings(card: dict[str, Any], where: Path) -> None:
    """The card's settings through the env's own validators (:class:`ridegym.envs.episodes.EnvSettings`,
    one range per setting), with its damping range: ValueError naming the card and the field."""
    from ridegym.envs.episodes import EnvSettings

    settings = card["settings"]
    known = {f.name for f in fields(EnvSettings)} - {"params", "damping_range"}
    unknown = sorted(str(k) for k in settings if k not in known)
    if unknown:
        raise ValueError(f"{where}: settings holds unknown field(s) {unknown}")
    for name in REQUIRED_SETTINGS:
        if name not in settings:
            raise ValueError(f"{where}: settings has no {name!r}")
    try:
        checked = EnvSettings(**settings, damping_range=DampingRange(**card["damping_range"]))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: settings: {exc}") from exc
    if checked.observation != card["observation"].get("kind"):
        raise ValueError(f"{where}: settings observation {checked.observation!r} differs from the observation kind "
                         f"{card['observation'].get('kind')!r}")


def read_policy_folder(path: str | Path) -> PolicyFolder:
    """Read and verify a policy folder; no file is unpickled or evaluated.

    The folder may hold no symbolic link; each file is read once, within its size cap
    (:data:`MAX_FILE_BYTES`), and the bytes checked are the bytes used. The card's settings pass
    the env's validators before anything reads them. The graph is rebuilt from the weights
    (:func:`ridegym.controllers.policy_graph.verified_graph`) and must equal the stored one byte for byte.

    One exception, for the installed package alone: a folder of the package's own ``policies/``
    (:data:`SHIPPED_POLICY_DIR`) may lack its listed weights. The wheel ships those folders as
    deployment copies (card, normalisation, graph, records; the weights stay in the repository,
    so each is stored once); the graph is then the artefact, checked by
    :func:`ridegym.controllers.policy_graph.check_onnx`. A folder a user hands in needs its weights.

    :raises ValueError: naming the folder and file for a missing, unlisted, altered or malformed file.
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load as load_safetensors


    folder = Path(path)
    card_path = folder / CARD
    if not folder.is_dir():
        raise ValueError(f"policy folder {folder} is not a folder")
    links = sorted(p.name for p in folder.iterdir() if p.is_symlink())
    if links:
        raise ValueError(f"policy folder {folder} holds symbolic link(s) {links}: refused "
                         "(a policy folder's files must be its own)")
    if not card_path.is_file():
        raise ValueError(f"policy folder {folder} has no {CARD}")
    card_bytes = read_capped(card_path, MAX_FILE_BYTES[CARD], follow_links=False)
    card = parse_json_bounded(card_bytes, card_path)
    _check_card(card, card_path)
    _check_settings(card, card_path)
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
    graph_only = not (folder / WEIGHTS).exists() and _shipped(folder)
    for name, digest in listed.items():
        f = folder / name
        if name == WEIGHTS and graph_only:
            continue
        if not f.is_file():
            raise ValueError(f"policy folder {folder} has no {name} (listed in {CARD})")
        data[name] = read_capped(f, MAX_FILE_BYTES[name], follow_links=False)
        if sha256(data[name]) != digest:
            raise ValueError(f"{f} does not match its SHA-256 in {CARD}: altered or corrupt, refused")
    norm = parse_json_bounded(data[NORMALISATION], folder / NORMALISATION)
    obs_dim = len(card["observation"]["names"])
    norm = check_normalisation(norm, obs_dim, str(folder / NORMALISATION))
    if graph_only:  # a shipped deployment copy: the graph is the artefact
        check_onnx(data[ONNX], obs_dim, str(folder / ONNX))
        return PolicyFolder(folder, card, None, norm, data[ONNX])
    try:
        weights = load_safetensors(data[WEIGHTS])
    except (SafetensorError, ValueError, OSError) as exc:
        raise ValueError(f"{folder / WEIGHTS} is corrupt: {exc}") from exc
    layers = actor_layers(weights)
    if layers[0][0].shape[1] != obs_dim:
        raise ValueError(f"{folder / WEIGHTS}: the actor takes {layers[0][0].shape[1]} inputs, the card's "
                         f"observation has {obs_dim}")
    # the rebuild is the costly step (about 50 ms): a folder whose card and files this process has
    # verified already (the same SHA-256 of each, so the same bytes) is not rebuilt again
    key = sha256(card_bytes) + "".join(sorted(listed.values()))
    if key in _VERIFIED:
        graph = data[ONNX]
    else:
        graph = verified_graph(weights, norm, card, data[ONNX], str(folder / ONNX))
        _VERIFIED.add(key)
    return PolicyFolder(folder, card, weights, norm, graph)


def _shipped(folder: Path) -> bool:
    """Whether ``folder`` is one of the installed package's own policy folders."""
    try:
        return folder.resolve().parent == SHIPPED_POLICY_DIR.resolve()
    except OSError:
        return False


_VERIFIED: set[str] = set()
"""Keys (card SHA-256 and its files' SHA-256) of the folders whose graph this process rebuilt and
found equal to the stored one."""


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


    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.ascontiguousarray(v) for k, v in weights.items()}
    norm = {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in normalisation.items()}
    card = dict(card)
    card.pop("files", None)
    _check_card(card | {"files": {}}, folder / CARD)
    _check_settings(card, folder / CARD)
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


def _written_policy_files(folder: Path) -> set[str]:
    """What ridegym wrote in an existing policy folder: its card and the files the card lists
    (none when the card is absent or unreadable, so every file there counts as another's)."""
    try:
        return {CARD, *(str(name) for name in load_json_bounded(folder / CARD)["files"])}
    except (ValueError, KeyError, TypeError):
        return set()


def write_policy_folder(folder: str | Path, card: dict[str, Any], weights: Mapping[str, np.ndarray],
                        normalisation: Mapping[str, Any], records: Mapping[str, bytes] | None = None) -> dict[str, Any]:
    """:func:`write_policy_files` into a fresh folder moved into place as a whole; an existing
    folder is replaced only when it holds nothing but a policy ridegym wrote (ValueError else)."""
    with output_set(folder, index=_written_policy_files) as tmp:
        card = write_policy_files(tmp, card, weights, normalisation, records)
    return card


def ship_policy_folder(src: str | Path, dst: str | Path) -> Path:
    """Copy a trained policy (a run folder: the policy's files beside checkpoints and logs) to
    ``dst``: the card and the files it lists, verified first (:func:`read_policy_folder`) and
    written whole or not at all; ``dst`` must not exist."""
    import shutil

    from ridegym.core.files import output_set

    folder = read_policy_folder(src)
    dst = Path(dst)
    if dst.exists():
        raise ValueError(f"{dst} exists: remove it first to replace the policy")
    names = [CARD, *sorted(folder.card["files"])]
    with output_set(dst, index=_written_policy_files) as tmp:
        for name in names:
            shutil.copyfile(Path(src) / name, Path(tmp) / name)
    read_policy_folder(dst)
    return dst


def policy_card_fields(settings: Mapping[str, Any], damping_range: DampingRange, activation: str,
                       net_arch: Any, normalisation: Mapping[str, Any]) -> dict[str, Any]:
    """The card entries the loader and the exporter need (settings, range, observation, architecture)."""
    kind = settings.get("observation", "sensors")
    fields = {
        "settings": dict(settings),
        "damping_range": asdict(damping_range),
        "observation": {"kind": kind, "names": list(card_observation_names(kind, settings))},
        "architecture": {"net_arch": net_arch, "activation": activation},
        "normalisation": {k: v for k, v in normalisation.items() if not isinstance(v, (list, np.ndarray))},
    }
    recipe = card_feature_recipe(fields)
    if recipe is not None:
        fields["features"] = recipe
    return fields
