"""A policy's graph and actor, from its arrays: what a policy folder is verified against.

:func:`build_onnx` builds the deployable ONNX graph (normalisation, actor, clip, action ->
damping) with ``onnx.helper`` from the folder's weights, normalisation and card (no torch);
:func:`verified_graph` rebuilds it at load and compares the stored graph byte for byte;
:func:`check_onnx` checks a graph's interface. :func:`actor_layers` reads the actor's layers
from SB3's tensor names and :func:`card_feature_recipe` the card's feature recipe. Both the
folder format (:mod:`ridegym.controllers.policy_format`) and the export command (:mod:`ridegym.controllers.onnx_export`)
build on this module.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ridegym.physics.actions import DampingRange
from ridegym.physics.observation import observation_names

__all__ = ["OPSET", "INPUT", "OUTPUTS", "WEIGHTS", "ACTOR_LAYOUTS", "actor_layout", "actor_squash", "actor_layers",
           "build_onnx", "card_feature_recipe", "check_onnx",
           "verified_graph"]

WEIGHTS = "weights.safetensors"  # the folder's tensor file, named in the errors about it
OPSET = 17
IR_VERSION = 8
INPUT = "observation"
OUTPUTS = ("action", "damping_n_s_per_m")
_ACTIVATION_OPS: dict[str, tuple[str, dict[str, Any]]] = {
    "tanh": ("Tanh", {}), "relu": ("Relu", {}), "elu": ("Elu", {"alpha": 1.0}),
    "leaky_relu": ("LeakyRelu", {"alpha": 0.01}), "sigmoid": ("Sigmoid", {})}


#: SB3's actor tensors by learner: (hidden layers' prefix, output layer, how the output is bounded).
#: PPO's deterministic action is the Gaussian's mean, which ``predict`` clips to the action space;
#: SAC's and TQC's is tanh of the squashed Gaussian's mean; TD3's actor ends in tanh itself (its
#: ``actor.mu`` holds every layer, the last one the output).
ACTOR_LAYOUTS: dict[str, tuple[str, str | None, str]] = {
    "PPO": ("mlp_extractor.policy_net.", "action_net", "clip"),
    "SAC": ("actor.latent_pi.", "actor.mu", "tanh"),
    "TD3": ("actor.mu.", None, "tanh"),
}


def actor_layout(weights: Mapping[str, np.ndarray]) -> str:
    """Which learner's actor ``weights`` hold (a key of :data:`ACTOR_LAYOUTS`; TQC's is SAC's).

    :raises ValueError: when they hold none of them.
    """
    if "action_net.weight" in weights:
        return "PPO"
    if "actor.mu.weight" in weights:
        return "SAC"
    if any(k.startswith("actor.mu.") and k.endswith(".weight") for k in weights):
        return "TD3"
    raise ValueError(f"{WEIGHTS} holds no actor ridegym knows (PPO's action_net, SAC's / TQC's actor.mu, "
                     "TD3's actor.mu.<i>)")


def actor_squash(weights: Mapping[str, np.ndarray]) -> str:
    """How the actor's output is bounded to [-1, 1]: ``clip`` (PPO) or ``tanh`` (SAC, TD3, TQC)."""
    return ACTOR_LAYOUTS[actor_layout(weights)][2]


def actor_layers(weights: Mapping[str, np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """(W, b) of the actor in order (:data:`ACTOR_LAYOUTS`): for PPO SB3's
    ``mlp_extractor.policy_net.<i>`` then ``action_net``.

    :raises ValueError: when a layer is missing or the shapes do not chain.
    """
    prefix, output, _ = ACTOR_LAYOUTS[actor_layout(weights)]
    depth = prefix.count(".")
    indices = sorted({int(k.split(".")[depth]) for k in weights
                      if k.startswith(prefix) and k.endswith(".weight") and k.count(".") == depth + 1})
    names = [f"{prefix}{i}" for i in indices] + ([output] if output else [])
    layers: list[tuple[np.ndarray, np.ndarray]] = []
    for name in names:
        w, b = weights.get(f"{name}.weight"), weights.get(f"{name}.bias")
        if w is None or b is None:
            raise ValueError(f"{WEIGHTS} has no {name}.weight / {name}.bias")
        w, b = np.asarray(w), np.asarray(b)
        if w.ndim != 2 or b.shape != (w.shape[0],) or (layers and layers[-1][0].shape[0] != w.shape[1]):
            raise ValueError(f"{WEIGHTS}: {name} has shapes {w.shape} / {b.shape} that do not chain")
        layers.append((w, b))
    if len(layers) < 1:
        raise ValueError(f"{WEIGHTS}: the actor has no layers")
    if layers[-1][0].shape[0] != 4:
        raise ValueError(f"{WEIGHTS}: the actor's output layer {names[-1]} gives {layers[-1][0].shape[0]} outputs, "
                         "the env takes 4")
    return layers


def card_feature_recipe(card: Mapping[str, Any]) -> dict[str, Any] | None:
    """How the card's appended features are built from raw base observations
    (:func:`ridegym.envs.features.feature_recipe`): the card's own ``features`` entry, else derived
    from its settings and the thesis bike's wheelbase (what a loaded policy uses); None without features."""
    s = card["settings"]
    history, preview = int(s.get("observation_history", 0)), bool(s.get("wheelbase_preview", False))
    if "features" in card:
        recipe = card["features"]
        ok = isinstance(recipe, dict) and (history or preview)
        ok = ok and isinstance(recipe.get("history"), dict) and recipe["history"].get("steps") == history
        ok = ok and ("preview" in recipe) == preview
        if ok and preview:
            wheelbase = recipe["preview"].get("wheelbase_m") if isinstance(recipe["preview"], dict) else None
            ok = isinstance(wheelbase, (int, float)) and not isinstance(wheelbase, bool) and 0 < wheelbase < 10
        if not ok:
            raise ValueError("features does not match the settings' observation_history / wheelbase_preview "
                             "(or has no wheelbase_m in (0, 10) m)")
        return dict(recipe)
    if not (history or preview):
        return None
    from ridegym.envs.features import feature_recipe
    from ridegym.physics.params import VehicleParams

    base_dim = len(observation_names(s.get("observation", "sensors")))
    return feature_recipe(base_dim, history, preview, float(s["control_hz"]), VehicleParams().wheelbase_m)


def build_onnx(weights: Mapping[str, np.ndarray], normalisation: Mapping[str, Any], card: Mapping[str, Any]) -> bytes:
    """The serialised ONNX model of the policy described by ``weights``, ``normalisation`` and ``card``."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    layers = actor_layers(weights)
    obs_dim = layers[0][0].shape[1]
    damping_range = DampingRange(**card["damping_range"])
    op, attrs = _ACTIVATION_OPS[card["architecture"]["activation"]]
    inits: list = []
    nodes: list = []

    def const(name: str, value: Any, dtype: Any) -> str:
        inits.append(numpy_helper.from_array(np.asarray(value, dtype=dtype), name))
        return name

    x = INPUT
    if normalisation.get("norm_obs", True):
        mean = np.asarray(normalisation["obs_mean"], dtype=np.float64)
        std = np.sqrt(np.asarray(normalisation["obs_var"], dtype=np.float64) + float(normalisation["epsilon"]))
        clip = float(normalisation["clip_obs"])
        nodes += [
            helper.make_node("Cast", [x], ["obs64"], to=TensorProto.DOUBLE),
            helper.make_node("Sub", ["obs64", const("obs_mean", mean, np.float64)], ["centred"]),
            helper.make_node("Div", ["centred", const("obs_std", std, np.float64)], ["scaled"]),
            helper.make_node("Max", ["scaled", const("neg_clip_obs", -clip, np.float64)], ["clipped_low"]),
            helper.make_node("Min", ["clipped_low", const("clip_obs", clip, np.float64)], ["clipped"]),
            helper.make_node("Cast", ["clipped"], ["normalised"], to=TensorProto.FLOAT),
        ]
        x = "normalised"
    for i, (w, b) in enumerate(layers):
        out = f"layer{i}"
        nodes.append(helper.make_node("Gemm", [x, const(f"w{i}", w, np.float32), const(f"b{i}", b, np.float32)],
                                      [out], transB=1))
        x = out
        if i < len(layers) - 1:
            nodes.append(helper.make_node(op, [x], [f"{out}_act"], **attrs))
            x = f"{out}_act"
    if actor_squash(weights) == "tanh":
        nodes.append(helper.make_node("Tanh", [x], [OUTPUTS[0]]))
    else:
        nodes += [helper.make_node("Max", [x, const("minus_one", -1.0, np.float32)], ["action_low"]),
                  helper.make_node("Min", ["action_low", const("one", 1.0, np.float32)], [OUTPUTS[0]])]
    nodes += [
        helper.make_node("Cast", [OUTPUTS[0]], ["action64"], to=TensorProto.DOUBLE),
        helper.make_node("Add", ["action64", const("one64", 1.0, np.float64)], ["action_plus_one"]),
        helper.make_node("Mul", ["action_plus_one", const("half", 0.5, np.float64)], ["u"]),
    ]
    lo, hi = damping_range.min_n_s_per_m, damping_range.max_n_s_per_m
    if damping_range.mapping == "log":
        nodes += [helper.make_node("Mul", ["u", const("log_ratio", math.log(hi / lo), np.float64)], ["log_gain"]),
                  helper.make_node("Exp", ["log_gain"], ["gain"]),
                  helper.make_node("Mul", ["gain", const("c_min", lo, np.float64)], [OUTPUTS[1]])]
    else:
        nodes += [helper.make_node("Mul", ["u", const("c_span", hi - lo, np.float64)], ["above_min"]),
                  helper.make_node("Add", ["above_min", const("c_min", lo, np.float64)], [OUTPUTS[1]])]
    graph = helper.make_graph(
        nodes, "ridegym_policy",
        [helper.make_tensor_value_info(INPUT, TensorProto.FLOAT, ["batch", obs_dim])],
        [helper.make_tensor_value_info(OUTPUTS[0], TensorProto.FLOAT, ["batch", 4]),
         helper.make_tensor_value_info(OUTPUTS[1], TensorProto.DOUBLE, ["batch", 4])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="ridegym")
    model.ir_version = IR_VERSION
    names = card["observation"]["names"]
    helper.set_model_props(model, {"observation_names": ",".join(names),
                                   "damping_order": "front_compression,front_rebound,rear_compression,rear_rebound"})
    onnx.checker.check_model(model)
    return model.SerializeToString(deterministic=True)


def check_onnx(data: bytes, obs_dim: int, where: str) -> None:
    """Refuse a graph that is not plain standard-domain data of the expected interface.

    No custom-op domain, no local functions, no external-data reference (which would make the
    runtime read another file), input ``observation`` [batch, obs_dim], outputs as above.
    """
    import onnx
    from onnx.external_data_helper import uses_external_data

    try:
        model = onnx.load_model_from_string(data)
        onnx.checker.check_model(model)
    except Exception as exc:  # protobuf DecodeError, ValidationError
        raise ValueError(f"{where} is not a valid ONNX model: {exc}") from exc
    graph = model.graph
    if any(o.domain not in ("", "ai.onnx") for o in model.opset_import) or model.functions:
        raise ValueError(f"{where} uses a non-standard operator domain or local functions: refused")
    if any(n.domain not in ("", "ai.onnx") for n in graph.node) or any(n.op_type in ("If", "Loop", "Scan")
                                                                       for n in graph.node):
        raise ValueError(f"{where} holds operators outside the policy graph's set: refused")
    if any(uses_external_data(t) for t in graph.initializer):
        raise ValueError(f"{where} refers to external data files: refused")
    inputs = [i.name for i in graph.input if i.name not in {t.name for t in graph.initializer}]
    if inputs != [INPUT] or [o.name for o in graph.output] != list(OUTPUTS):
        raise ValueError(f"{where} must have input {INPUT!r} and outputs {list(OUTPUTS)}, has {inputs} -> "
                         f"{[o.name for o in graph.output]}")
    dim = graph.input[0].type.tensor_type.shape.dim
    if len(dim) != 2 or dim[1].dim_value != obs_dim:
        raise ValueError(f"{where}: input {INPUT!r} must be [batch, {obs_dim}]")


def verified_graph(weights: Mapping[str, np.ndarray], normalisation: Mapping[str, Any], card: Mapping[str, Any],
                   stored: bytes, where: str) -> bytes:
    """The graph of a policy folder, as run: :func:`build_onnx` rebuilt from the folder's weights,
    normalisation and card, which the stored graph ``stored`` must equal byte for byte.

    The stored bytes are compared, never parsed: a graph that differs anywhere (an extra branch,
    an altered initializer, another exporter's output) is refused before onnx or onnxruntime sees
    it, so what runs is what ``ridegym export`` writes.

    :raises ValueError: naming ``where`` (the stored graph's path).
    """
    try:
        rebuilt = build_onnx(weights, normalisation, card)
    except Exception as exc:  # onnx's checker raises its own types
        raise ValueError(f"{where}: the graph cannot be rebuilt from the folder's weights and card: {exc}") from exc
    if rebuilt != stored:
        raise ValueError(f"{where} is not the graph ridegym builds from weights.safetensors, normalisation.json and "
                         "card.json (altered, or written by another exporter): refused; `ridegym export` writes it")
    return rebuilt
