"""The deployable ONNX graph of a policy, built from its arrays with ``onnx.helper`` (no torch).

One graph, input ``observation`` float32 ``[batch, obs_dim]`` (the env's observation, see
:mod:`ridegym.physics.observation`), outputs ``action`` float32 ``[batch, 4]`` in [-1, 1] and
``damping_n_s_per_m`` float64 ``[batch, 4]``:

1. normalisation as VecNormalize does it, in float64: ``clip((obs - mean) / sqrt(var + eps), +-clip_obs)``;
2. the actor MLP in float32 (PPO: SB3's ``policy_net`` then ``action_net``, the Gaussian's mean;
   SAC / TQC: ``actor.latent_pi`` then ``actor.mu``; TD3: ``actor.mu``), the deterministic action;
3. bounded to [-1, 1] as SB3's deterministic ``predict`` bounds it: clipped for PPO, tanh for SAC,
   TD3 and TQC (:data:`ridegym.controllers.policy_graph.ACTOR_LAYOUTS`);
4. the action -> damping map of :func:`ridegym.physics.actions.action_to_damping` for the card's range
   (``log``: ``c_min (c_max / c_min) ** u``, ``linear``: ``c_min + u (c_max - c_min)``, ``u = (a + 1) / 2``).

``ridegym export POLICY_DIR OUT.onnx`` writes the verified folder's graph (rebuilt from its
weights) to ``OUT.onnx``. Two kinds of policy get more, beside it:

* a policy that drives a semi-active law (``action_mode`` ``law_gains`` / ``law_residual``):
  its actions set no damping, so its graph's second output is ``law_factors`` float64
  ``[batch, 4]``, ``residual_ratio ** action``: the factors on the law's front gain, front off
  value, rear gain and rear off value (``law_gains``) or on the law's four coefficients, front
  compression, front rebound, rear compression, rear rebound (``law_residual``), the law running
  inside every control step at ``inner_law_hz`` (:mod:`ridegym.physics.laws`);
* a policy whose observation appends features (``observation_history``, ``wheelbase_preview``):
  the graph takes the whole feature vector, which ``OUT_features.py`` builds from raw base
  observations (numpy only; the functions ridegym itself runs, written out as reference code, not
  imported by ridegym) following the card's ``features`` recipe (window depth and order, the
  preview's look-back, interpolation and wheelbase).

``OUT.json`` (the deployment sheet: inputs, outputs and what they mean, the settings, the
feature recipe) is written for both; a plain damping policy gets its graph alone, byte for byte
the folder's ``policy.onnx``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ridegym.controllers.policy_format import read_policy_folder
from ridegym.controllers.policy_graph import INPUT, OPSET, OUTPUTS, card_feature_recipe
from ridegym.core.files import atomic_write_bytes

__all__ = ["LAW_OUTPUT", "build_law_onnx", "deployment_sheet", "feature_code", "export", "main"]




LAW_OUTPUT = "law_factors"
# what each of the four law factors multiplies, per action mode (ridegym.physics.laws)
LAW_FACTOR_TARGETS = {
    "law_gains": ("front gain", "front off value", "rear gain", "rear off value"),
    "law_residual": ("front compression coefficient", "front rebound coefficient", "rear compression coefficient",
                     "rear rebound coefficient"),
}


def build_law_onnx(graph_bytes: bytes, card: Mapping[str, Any]) -> bytes:
    """The graph of a law-driving policy from its folder's graph (:func:`build_onnx`'s
    normalisation, actor and clip), with ``law_factors = residual_ratio ** action`` in place of
    the damping (module docstring)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    s = card["settings"]
    mode = s["action_mode"]
    model = onnx.load_model_from_string(graph_bytes)
    graph = model.graph
    # the nodes after the clip (the action -> damping map) go; the factors take their place
    keep = [n for n in graph.node if n.output[0] in _upstream(graph, OUTPUTS[0])]
    used = {i for n in keep for i in n.input}
    inits = [t for t in graph.initializer if t.name in used]
    inits.append(numpy_helper.from_array(np.asarray(math.log(float(s["residual_ratio"])), dtype=np.float64),
                                         "log_residual_ratio"))
    nodes = keep + [helper.make_node("Cast", [OUTPUTS[0]], ["action64"], to=TensorProto.DOUBLE),
                    helper.make_node("Mul", ["action64", "log_residual_ratio"], ["log_factor"]),
                    helper.make_node("Exp", ["log_factor"], [LAW_OUTPUT])]
    new_graph = helper.make_graph(
        nodes, "ridegym_law_policy", list(graph.input),
        [graph.output[0], helper.make_tensor_value_info(LAW_OUTPUT, TensorProto.DOUBLE, ["batch", 4])], inits)
    out = helper.make_model(new_graph, opset_imports=list(model.opset_import), producer_name="ridegym")
    out.ir_version = model.ir_version
    props = {p.key: p.value for p in model.metadata_props if p.key != "damping_order"}
    props |= {"action_mode": mode, "inner_law": str(s["inner_law"]), "inner_law_hz": f"{float(s['inner_law_hz']):g}",
              "residual_ratio": f"{float(s['residual_ratio']):g}",
              "law_factors_order": ",".join(LAW_FACTOR_TARGETS[mode])}
    helper.set_model_props(out, props)
    onnx.checker.check_model(out)
    return out.SerializeToString(deterministic=True)


def _upstream(graph, name: str) -> set[str]:
    """The names of every value ``name`` is computed from (itself included)."""
    producer = {o: n for n in graph.node for o in n.output}
    seen, todo = set(), [name]
    while todo:
        v = todo.pop()
        if v in seen:
            continue
        seen.add(v)
        if v in producer:
            todo += list(producer[v].input)
    return seen


def deployment_sheet(card: Mapping[str, Any], onnx_name: str) -> dict[str, Any]:
    """What a deployer needs beside the graph: its input and outputs and what they mean, the
    settings it was trained at, and the feature recipe (None entries: not used)."""
    s = card["settings"]
    mode = s.get("action_mode", "damping")
    outputs = {OUTPUTS[0]: "float32 [batch, 4]: the env's actions in [-1, 1]"}
    if mode == "damping":
        dr = card["damping_range"]
        outputs[OUTPUTS[1]] = (f"float64 [batch, 4] N s/m: front compression, front rebound, rear compression, rear "
                               f"rebound damping, {dr['mapping']} map of the action over [{dr['min_n_s_per_m']}, "
                               f"{dr['max_n_s_per_m']}]")
    else:
        outputs[LAW_OUTPUT] = (f"float64 [batch, 4]: residual_ratio ** action ({s['residual_ratio']:g} ** a), the "
                               f"factors on the {s['inner_law']} law's {', '.join(LAW_FACTOR_TARGETS[mode])}; the law "
                               f"runs at {s['inner_law_hz']:g} Hz inside each control step (ridegym.physics.laws, {mode})")
    recipe = card_feature_recipe(card)
    stem = Path(onnx_name).stem
    return {
        "graph": onnx_name,
        "input": {INPUT: f"float32 [batch, {len(card['observation']['names'])}]: the names in 'observation_names'"
                         + (f", built from raw base observations by {stem}_features.py (recipe in 'features')"
                            if recipe else " (the base observation)")},
        "outputs": outputs,
        "observation_names": list(card["observation"]["names"]),
        "settings": dict(s),
        "features": recipe,
        "feature_code": f"{stem}_features.py" if recipe else None,
    }


def feature_code(recipe: Mapping[str, Any], base_names: list[str]) -> str:
    """The numpy-only reference that builds the feature vector from raw base observations: the
    constants of ``recipe`` and the source of the functions ridegym runs (:mod:`ridegym.envs.features`)."""
    import inspect

    from ridegym.envs import features
    from ridegym.physics.observation import OBS_SPEED

    preview = recipe.get("preview")
    signals = tuple((idx, name) for name, idx in (preview["signals"] if preview else {}).items())
    lines = [
        '"""Builds a ridegym policy\'s graph input from raw base observations (numpy only).',
        "",
        "Written by ``ridegym export`` beside the graph, with the deployment sheet (the JSON of the same",
        "name): reference code, the functions ridegym runs (ridegym.envs.features) with the policy's constants.",
        "Per control step, per bike: ``window.push(base_observation)`` gives the graph's ``observation``.",
        "Call ``FeatureWindow`` anew (or ``reset``) at each episode start.",
        "",
        "Base observation entries, in order: " + ", ".join(base_names) + ".",
        '"""',
        "",
        "import numpy as np",
        "",
        f"BASE_DIM = {int(recipe['base_dim'])}",
        f"HISTORY = {int(recipe['history']['steps'])}  # past samples appended, newest first",
        f"PREVIEW = {bool(preview)}",
        f"CONTROL_HZ = {float(recipe['control_hz'])!r}",
        "DT_S = 1.0 / CONTROL_HZ",
        f"SAMPLES = {int(recipe['window']['samples'])}  # the look-back window (row 0: now)",
        f"WHEELBASE_M = {float(preview['wheelbase_m']) if preview else 0.0!r}",
        f"OBS_SPEED = {int(preview['speed_index']) if preview else OBS_SPEED}",
        f"PREVIEW_STEPS = {int(preview['steps']) if preview else 0}",
        f"_PREVIEW_SIGNALS = {signals!r}",
        "",
        "",
        inspect.getsource(features.shift_in).rstrip(),
        "",
        "",
        inspect.getsource(features.build_features).rstrip(),
        "",
        "",
        "class FeatureWindow:",
        '    """The look-back window of ``n`` bikes; ``push`` one base observation each per control step."""',
        "",
        "    def __init__(self, n: int = 1) -> None:",
        "        self.ring = np.zeros((n, SAMPLES, BASE_DIM), dtype=np.float32)",
        "        dim = BASE_DIM * (HISTORY + 1) + (len(_PREVIEW_SIGNALS) * PREVIEW_STEPS if PREVIEW else 0)",
        "        self.out = np.zeros((n, dim), dtype=np.float32)",
        "        self.started = False",
        "",
        "    def reset(self) -> None:",
        "        self.started = False",
        "",
        "    def push(self, base_obs: np.ndarray) -> np.ndarray:",
        '        """(n, BASE_DIM) raw base observations -> (n, dim) float32, the graph\'s ``observation``."""',
        "        base = np.asarray(base_obs, dtype=np.float32).reshape(self.ring.shape[0], BASE_DIM)",
        "        if not self.started:  # an episode's first sample fills the whole window",
        "            self.ring[:] = base[:, None, :]",
        "            self.started = True",
        "        else:",
        "            shift_in(self.ring, base)",
        "        return build_features(self.ring, HISTORY, PREVIEW, DT_S, WHEELBASE_M, self.out).copy()",
        "",
    ]
    return "\n".join(lines)


def export(policy_dir: str | Path, out_path: str | Path) -> Path:
    """Verify ``policy_dir`` and write its graph (the one verified against its weights) to ``out_path``; for a
    law-driving policy or one with features, also the deployment sheet and the feature code
    beside it (module docstring)."""
    import json

    from ridegym.physics.observation import observation_names

    folder = read_policy_folder(policy_dir)
    card = folder.card
    law = card["settings"].get("action_mode", "damping") != "damping"
    data = build_law_onnx(folder.onnx_bytes, card) if law else folder.onnx_bytes
    out = Path(out_path)
    recipe = card_feature_recipe(card)
    if law or recipe is not None:
        sheet = deployment_sheet(card, out.name)
        atomic_write_bytes(out.with_suffix(".json"), json.dumps(sheet, indent=2).encode())
        if recipe is not None:
            code = feature_code(recipe, list(observation_names(folder.observation_kind)))
            atomic_write_bytes(out.with_name(f"{out.stem}_features.py"), code.encode())
    atomic_write_bytes(out, data)
    return out


def main(argv: list[str] | None = None) -> int:
    """``ridegym export POLICY_DIR OUT.onnx``."""
    parser = argparse.ArgumentParser(
        prog="ridegym export",
        description="Write a policy folder's ONNX graph (normalisation, actor, clip, action -> damping) to one file; "
                    f"input 'observation' float32 [batch, obs_dim], outputs 'action' and 'damping_n_s_per_m' (opset "
                    f"{OPSET}); a law-driving policy's second output is '{LAW_OUTPUT}'. A policy with history / "
                    "preview features also gets OUT.json (the deployment sheet) and OUT_features.py (numpy code "
                    "that builds its input from raw sensor samples).", formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("policy_dir", help="a policy folder (card.json, weights.safetensors, normalisation.json)")
    parser.add_argument("out_onnx", nargs="?", default="policy.onnx", help="the ONNX file to write")
    args = parser.parse_args(argv)
    try:
        out = export(args.policy_dir, args.out_onnx)
    except ValueError as exc:
        print(f"ridegym export: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0
