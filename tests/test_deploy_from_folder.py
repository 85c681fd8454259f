"""Deployable from the folder alone: ``ridegym export`` of a shipped distilled policy (history and
wheelbase preview) writes a graph, a deployment sheet and numpy feature code from which a deployer,
using numpy and onnxruntime only, drives the bike exactly as :class:`ridegym.controllers.policy.PolicyController`
does, in closed loop; a law-driving policy's export names its output for what it sets.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ridegym import simulate
from ridegym.controllers.onnx_export import LAW_OUTPUT
from ridegym.controllers.onnx_export import main as export_main
from ridegym.controllers.policy import PolicyController

POLICIES = Path(__file__).resolve().parent.parent / "agents" / "policies"
DISTILLED = POLICIES / "mpc_distilled_delay3ms_command_seed0"
RESIDUAL = POLICIES / "ppo_residual_delay0ms_seed0"


def deployer(onnx_path: Path, features_path: Path):
    """A deployer's side: numpy, onnxruntime and the exported files, nothing of ridegym.
    Returns (reset, step): ``step(base_observation (16,)) -> damping (4,) [N s/m]``."""
    import importlib.util

    import onnxruntime as ort

    spec = importlib.util.spec_from_file_location("exported_features", features_path)
    features = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(features)
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(str(onnx_path), sess_options=options, providers=["CPUExecutionProvider"])
    window = features.FeatureWindow(1)

    def step(base_observation: np.ndarray) -> np.ndarray:
        x = window.push(np.asarray(base_observation, dtype=np.float32)[None, :])
        return session.run(["damping_n_s_per_m"], {"observation": x})[0][0]

    return window.reset, step


class _Deployed:
    """The harness: the deployer's step as a controller for ridegym.simulate."""

    def __init__(self, reset, step) -> None:
        self.reset, self.act = reset, step


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("export") / "winner.onnx"
    assert export_main([str(DISTILLED), str(out)]) == 0
    return out


def test_sheet_and_feature_code_name_everything_the_features_need(exported: Path):
    sheet = json.loads(exported.with_suffix(".json").read_text())
    recipe = sheet["features"]
    assert recipe["history"]["steps"] == 3 and recipe["history"]["order"].startswith("newest first")
    assert recipe["preview"]["wheelbase_m"] == pytest.approx(1.4) and recipe["preview"]["look_back_samples"] == 51
    assert recipe["window"]["samples"] == 51 and "linear" in recipe["preview"]["interpolation"]
    assert sheet["feature_code"] == "winner_features.py" and len(sheet["observation_names"]) == 70
    code = exported.with_name("winner_features.py").read_text()
    assert "ridegym" not in "".join(line for line in code.splitlines() if line.startswith(("import", "from")))
    assert "WHEELBASE_M = 1.4" in code and "SAMPLES = 51" in code


def test_deployer_with_numpy_and_onnxruntime_reproduces_the_controller_in_closed_loop(exported: Path):
    ctrl = PolicyController.load(DISTILLED)
    reset, step = deployer(exported, exported.with_name("winner_features.py"))
    ours = simulate("braking", controller=ctrl)
    theirs = simulate("braking", controller=_Deployed(reset, step), **ctrl.trained_settings)
    cols = [c for c in ours.trace.columns if c.endswith("_damping_nspm")] + ["front_travel_m", "rear_tyre_force_n"]
    a, b = ours.trace[cols].to_numpy(), theirs.trace[cols].to_numpy()
    assert np.ptp(a[:, 0]) > 100.0  # the policy does vary the damping over the scenario
    np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-9)
    assert theirs.metrics["average_grip_index"] == pytest.approx(ours.metrics["average_grip_index"], rel=1e-5)


def test_card_names_the_features_and_a_changed_wheelbase_is_refused(tmp_path: Path):
    from ridegym.controllers.policy_format import read_policy_folder
    from ridegym.controllers.policy_graph import card_feature_recipe

    card = read_policy_folder(DISTILLED).card
    recipe = card_feature_recipe(card)
    assert recipe == card["features"]  # the shipped card names it itself
    assert recipe["history"]["steps"] == card["settings"]["observation_history"]
    assert recipe["preview"]["wheelbase_m"] == pytest.approx(1.4)
    bad = dict(card, features=dict(recipe, preview=dict(recipe["preview"], wheelbase_m=-1.0)))
    with pytest.raises(ValueError, match="wheelbase_m"):
        card_feature_recipe(bad)


def test_a_law_driving_policys_export_outputs_law_factors(tmp_path: Path):
    import onnx
    import onnxruntime as ort

    out = tmp_path / "residual.onnx"
    assert export_main([str(RESIDUAL), str(out)]) == 0
    model = onnx.load(str(out))
    assert [o.name for o in model.graph.output] == ["action", LAW_OUTPUT]
    props = {p.key: p.value for p in model.metadata_props}
    assert props["action_mode"] == "law_residual" and props["law_factors_order"].startswith("front compression")
    ctrl = PolicyController.load(RESIDUAL)
    obs = ctrl.folder.normalisation["obs_mean"][None, :].astype(np.float32).repeat(3, 0)
    obs[1] *= 1.1
    obs[2] *= 0.8
    action, factors = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).run(None, {"observation": obs})
    np.testing.assert_allclose(action, ctrl.action(obs), rtol=0, atol=1e-6)
    np.testing.assert_allclose(factors, ctrl.settings["residual_ratio"] ** action.astype(np.float64), rtol=1e-12)
    sheet = json.loads(out.with_suffix(".json").read_text())
    assert "front compression coefficient" in sheet["outputs"][LAW_OUTPUT] and "damping_n_s_per_m" not in sheet["outputs"]


def test_a_plain_policys_export_is_the_folders_graph_alone(tmp_path: Path):
    plain = POLICIES / "ppo_delay0ms_seed0"
    out = tmp_path / "plain.onnx"
    assert export_main([str(plain), str(out)]) == 0
    assert out.read_bytes() == (plain / "policy.onnx").read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain.onnx"]
