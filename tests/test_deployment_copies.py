"""A shipped policy folder without its weights (the wheel's deployment copy) loads and acts as the
full folder does; a folder a user hands in without its weights is refused."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from ridegym.agents.benchmark_runs import POLICY_DIR

from ridegym.controllers import policy_format
from ridegym.controllers.policy import PolicyController
from ridegym.controllers.policy_format import WEIGHTS, read_policy_folder

SHIPPED = sorted(p for p in POLICY_DIR.glob("mpc_distilled_delay0ms_seed*") if (p / "card.json").is_file())[0]


def _copy(dst_parent):
    dst = dst_parent / SHIPPED.name
    shutil.copytree(SHIPPED, dst, ignore=shutil.ignore_patterns("checkpoints", "tb", WEIGHTS))
    return dst


def test_a_deployment_copy_acts_as_the_full_folder(tmp_path, monkeypatch):
    copy = _copy(tmp_path / "policies")
    monkeypatch.setattr(policy_format, "SHIPPED_POLICY_DIR", tmp_path / "policies")
    folder = read_policy_folder(copy)
    assert folder.weights is None and folder.onnx_bytes == (SHIPPED / "policy.onnx").read_bytes()
    full, copied = PolicyController.load(SHIPPED), PolicyController.load(copy)
    obs = np.random.default_rng(0).normal(size=(16, full.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(full.act_batch(obs), copied.act_batch(obs))


def test_a_users_folder_without_weights_is_refused(tmp_path):
    copy = _copy(tmp_path / "mine")
    with pytest.raises(ValueError, match=f"has no {WEIGHTS}"):
        read_policy_folder(copy)


def test_a_deployment_copy_still_checks_its_graph(tmp_path, monkeypatch):
    import json

    copy = _copy(tmp_path / "policies")
    monkeypatch.setattr(policy_format, "SHIPPED_POLICY_DIR", tmp_path / "policies")
    bad = b"not a graph"
    (copy / "policy.onnx").write_bytes(bad)
    card = json.loads((copy / "card.json").read_text())
    card["files"]["policy.onnx"] = policy_format.sha256(bad)
    (copy / "card.json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match="is not a valid ONNX model"):
        read_policy_folder(copy)
