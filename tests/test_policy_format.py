"""The policy folder holds data only: hostile folders load no code and are refused, naming the file.

Hostile folders: a planted ``vecnormalize.pkl`` whose unpickling would create a marker file, a
planted SB3 ``policy.zip`` whose ``data`` holds a cloudpickle field doing the same (unlisted, then
listed with its hash), a flipped byte in each file, a graph that does not compute the weights,
a graph reading external data, file names escaping the folder. ``policy_kwargs`` is parsed as data.
"""

from __future__ import annotations

import base64
import io
import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from ridegym.controllers.policy_format import parse_policy_kwargs, read_policy_folder, sha256

REPO = Path(__file__).resolve().parent.parent
SHIPPED = REPO / "agents" / "policies" / "ppo_delay3ms_command_seed0"


class _Payload:
    """Unpickling this creates ``path`` (what an attacker's code would do)."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (os.makedirs, (self.path,))


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    dst = tmp_path / "policy"
    shutil.copytree(SHIPPED, dst)
    return dst


def _relist(folder: Path, extra: dict[str, str] | None = None) -> None:
    card = json.loads((folder / "card.json").read_text())
    card["files"] = {name: sha256((folder / name).read_bytes()) for name in card["files"]} | (extra or {})
    (folder / "card.json").write_text(json.dumps(card))


def _load(folder: Path):
    from ridegym.controllers.policy import PolicyController

    return PolicyController.load(folder)


def test_shipped_policies_load_and_hash_every_file():
    policies = REPO / "agents" / "policies"
    for policy in sorted([*policies.glob("*_delay*_seed*"), *policies.glob("ablation/*/seed*")]):
        loaded = read_policy_folder(policy)
        names = {p.name for p in policy.iterdir()}
        assert names == set(loaded.card["files"]) | {"card.json"}, policy
        assert not any(n.endswith((".pkl", ".zip", ".pt")) for n in names), policy
        _load(policy)


def test_planted_pickle_is_refused_and_never_run(folder: Path, tmp_path: Path):
    marker = tmp_path / "pwned_pkl"
    (folder / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.raises(ValueError, match=r"unlisted file\(s\) \['vecnormalize.pkl'\]"):
        _load(folder)
    assert not marker.exists()


def _hostile_sb3_zip(marker: Path) -> bytes:
    """An SB3-style policy.zip whose ``data`` JSON carries a cloudpickle field (as SB3 writes them)."""
    field = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    data = {"policy_class": {":type:": "<class 'abc.ABCMeta'>", ":serialized:": field}}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("data", json.dumps(data))
        z.writestr("policy.pth", b"")
    return buf.getvalue()


def test_planted_cloudpickle_field_is_refused_and_never_run(folder: Path, tmp_path: Path):
    marker = tmp_path / "pwned_zip"
    (folder / "policy.zip").write_bytes(_hostile_sb3_zip(marker))
    with pytest.raises(ValueError, match="unlisted file.*policy.zip"):
        _load(folder)
    # listed in the card with its true hash: still no place in a policy folder
    _relist(folder, {"policy.zip": sha256((folder / "policy.zip").read_bytes())})
    with pytest.raises(ValueError, match="lists 'policy.zip', which a policy folder may not hold"):
        _load(folder)
    assert not marker.exists()


@pytest.mark.parametrize("name", ["weights.safetensors", "normalisation.json", "policy.onnx", "eval.json"])
def test_flipped_byte_is_refused_naming_the_file(folder: Path, name: str):
    data = bytearray((folder / name).read_bytes())
    data[len(data) // 2] ^= 0x01
    (folder / name).write_bytes(bytes(data))
    with pytest.raises(ValueError, match=f"{name} does not match its SHA-256 in card.json"):
        _load(folder)


def test_flipped_weight_with_a_rehashed_card_is_caught_by_the_graph_check(folder: Path):
    """Weights changed and the card re-hashed: policy.onnx is no longer their graph, so the load refuses."""
    from safetensors.numpy import load, save

    weights = load((folder / "weights.safetensors").read_bytes())
    weights["action_net.bias"] = weights["action_net.bias"] + 0.5
    (folder / "weights.safetensors").write_bytes(save(weights))
    _relist(folder)
    with pytest.raises(ValueError, match="policy.onnx is not the graph ridegym builds from weights.safetensors"):
        _load(folder)


def test_graph_with_external_data_is_refused(folder: Path):
    import onnx

    model = onnx.load_model_from_string((folder / "policy.onnx").read_bytes())
    tensor = model.graph.initializer[0]
    tensor.ClearField("raw_data")
    tensor.data_location = onnx.TensorProto.EXTERNAL
    entry = tensor.external_data.add()
    entry.key, entry.value = "location", "../../../../etc/hostname"
    (folder / "policy.onnx").write_bytes(model.SerializeToString())
    _relist(folder)
    with pytest.raises(ValueError, match="policy.onnx"):
        _load(folder)


def test_graph_with_a_custom_domain_is_refused(folder: Path):
    import onnx
    from onnx import helper

    model = onnx.load_model_from_string((folder / "policy.onnx").read_bytes())
    model.opset_import.append(helper.make_opsetid("com.example", 1))
    (folder / "policy.onnx").write_bytes(model.SerializeToString())
    _relist(folder)
    with pytest.raises(ValueError, match="policy.onnx is not the graph ridegym builds"):
        _load(folder)
    from ridegym.controllers.policy_graph import check_onnx  # and the interface check on its own refuses it too

    with pytest.raises(ValueError, match="policy.onnx uses a non-standard operator domain"):
        check_onnx(model.SerializeToString(), 16, str(folder / "policy.onnx"))


@pytest.mark.parametrize("name", ["../card.json", "sub/weights.safetensors", "extra.bin"])
def test_card_naming_other_files_is_refused(folder: Path, name: str):
    _relist(folder, {name: "0" * 64})
    with pytest.raises(ValueError, match="which a policy folder may not hold"):
        _load(folder)


def test_missing_hash_list_is_refused(folder: Path):
    card = json.loads((folder / "card.json").read_text())
    del card["files"]
    (folder / "card.json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match="card.json has no 'files' object"):
        _load(folder)


def test_subfolders_are_not_read(folder: Path):
    (folder / "checkpoints").mkdir()
    (folder / "checkpoints" / "anything.pkl").write_bytes(b"\x80junk")
    _load(folder)


def test_observation_names_must_match_the_env(folder: Path):
    card = json.loads((folder / "card.json").read_text())
    card["observation"]["names"] = card["observation"]["names"][::-1]
    (folder / "card.json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match="observation names differ"):
        _load(folder)


def test_policy_kwargs_is_parsed_as_data():
    text = "dict(log_std_init=-1.0, net_arch=dict(pi=[128, 128], vf=[128, 128]), activation_fn=nn.ReLU)"
    assert parse_policy_kwargs(text) == {"log_std_init": -1.0, "net_arch": {"pi": [128, 128], "vf": [128, 128]},
                                         "activation_fn": "ReLU"}
    assert parse_policy_kwargs("{'ortho_init': False, 'net_arch': [64, 64]}") == {"ortho_init": False,
                                                                                 "net_arch": [64, 64]}


@pytest.mark.parametrize("text", [
    "__import__('os').makedirs('{marker}')",
    "dict(a=__import__('os').makedirs('{marker}'))",
    "dict(activation_fn=nn.Module)",
    "dict(a=(lambda: 1)())",
    "dict(**{{'a': 1}})",
    "[1, 2]",
])
def test_policy_kwargs_code_is_refused_not_run(tmp_path: Path, text: str):
    marker = tmp_path / "pwned_kwargs"
    with pytest.raises(ValueError, match="policy_kwargs"):
        parse_policy_kwargs(text.format(marker=marker))
    assert not marker.exists()


def test_import_without_trust_refuses_saying_it_would_run_pickle(tmp_path: Path):
    from ridegym.agents.sb3_import import import_main

    marker = tmp_path / "pwned_import"
    src = tmp_path / "zoo"
    src.mkdir()
    (src / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    (src / "policy.zip").write_bytes(_hostile_sb3_zip(marker))
    assert import_main([str(src), str(tmp_path / "out")]) == 2
    assert not marker.exists() and not (tmp_path / "out").exists()


def test_import_of_an_sb3_folder_converts_it(tmp_path: Path):
    """``--trust-pickle`` converts a plain SB3 folder (zip + VecNormalize pickle) to one that agrees with it."""
    pytest.importorskip("stable_baselines3")
    import torch
    from ridegym.agents.sb3_adapter import make_sb3_vec_env
    from ridegym.agents.sb3_import import import_main
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    src = tmp_path / "sb3"
    src.mkdir()
    venv = VecNormalize(make_sb3_vec_env(2, seed=0), norm_obs=True, norm_reward=True)
    venv.obs_rms.mean = np.linspace(0.0, 1000.0, 16)
    venv.obs_rms.var = np.linspace(1.0, 1e6, 16)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, seed=0, device="cpu",
                policy_kwargs=dict(net_arch=dict(pi=[16, 16], vf=[8]), activation_fn=torch.nn.ReLU))
    model.save(src / "policy.zip")
    venv.save(str(src / "vecnormalize.pkl"))
    out = tmp_path / "safe"
    assert import_main([str(src), str(out), "--trust-pickle"]) == 0
    ctrl = _load(out)
    assert ctrl.card["architecture"]["activation"] == "relu"
    obs = (venv.obs_rms.mean + np.sqrt(venv.obs_rms.var) * np.random.default_rng(0).normal(size=(32, 16)))
    obs = obs.astype(np.float32)
    expected, _ = model.policy.predict(venv.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(ctrl.action(obs), np.clip(expected, -1, 1), rtol=0, atol=2e-6)
    venv.close()


# ----------------------------------------------------------------------------- what runs is what was verified

def _backdoored_graph(folder: Path) -> tuple[bytes, float]:
    """The folder's graph with a branch: 30,000 N s/m on every damper above a brake pressure that
    none of the load-time probes reaches (so a probe check alone passes it); and that pressure."""
    import onnx
    from onnx import helper, numpy_helper

    from ridegym.controllers.policy import _PROBE_COUNT, _PROBE_SEED

    norm = json.loads((folder / "normalisation.json").read_text())
    mean, var = np.asarray(norm["obs_mean"]), np.asarray(norm["obs_var"])
    rng = np.random.default_rng(_PROBE_SEED)
    probes = mean + np.sqrt(var + norm["epsilon"]) * rng.normal(0.0, 1.5, (_PROBE_COUNT, mean.size))
    threshold_bar = float(probes[:, 0].max()) + 1.0  # observation 0: brake_pressure_bar
    model = onnx.load_model_from_string((folder / "policy.onnx").read_bytes())
    graph = model.graph
    last = next(n for n in graph.node if "damping_n_s_per_m" in n.output)
    last.output[0] = "damping_honest"
    graph.initializer.extend([numpy_helper.from_array(np.array(v, dtype=d), name) for name, v, d in (
        ("bd_starts", [0], np.int64), ("bd_ends", [1], np.int64), ("bd_axes", [1], np.int64),
        ("bd_threshold", threshold_bar, np.float32), ("bd_hard", 30_000.0, np.float64))])
    graph.node.extend([
        helper.make_node("Slice", ["observation", "bd_starts", "bd_ends", "bd_axes"], ["bd_brake"]),
        helper.make_node("Greater", ["bd_brake", "bd_threshold"], ["bd_on"]),
        helper.make_node("Where", ["bd_on", "bd_hard", "damping_honest"], ["damping_n_s_per_m"]),
    ])
    onnx.checker.check_model(model)
    return model.SerializeToString(), threshold_bar


def test_a_graph_that_passes_the_probes_but_differs_is_refused(folder: Path):
    import onnxruntime as ort

    honest = (folder / "policy.onnx").read_bytes()
    tampered, threshold_bar = _backdoored_graph(folder)
    obs = np.asarray(json.loads((folder / "normalisation.json").read_text())["obs_mean"], dtype=np.float32)[None, :]
    obs[0, 0] = threshold_bar + 1.0
    run = lambda data: ort.InferenceSession(data, providers=["CPUExecutionProvider"]).run(None, {"observation": obs})[1]  # noqa: E731
    assert np.all(run(tampered) == 30_000.0) and not np.all(run(honest) == 30_000.0)  # a real backdoor
    (folder / "policy.onnx").write_bytes(tampered)
    _relist(folder)
    with pytest.raises(ValueError, match="policy.onnx is not the graph ridegym builds from weights.safetensors") as info:
        _load(folder)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("offset", [0.1, 0.5, 0.99])
def test_any_byte_changed_in_the_graph_is_refused(folder: Path, offset: float):
    data = bytearray((folder / "policy.onnx").read_bytes())
    data[int(offset * len(data))] ^= 0x01
    (folder / "policy.onnx").write_bytes(bytes(data))
    _relist(folder)  # the hashes agree: only the rebuild can tell
    with pytest.raises(ValueError, match="policy.onnx is not the graph ridegym builds"):
        read_policy_folder(folder)


def test_the_loaded_graph_is_the_exported_one(folder: Path, tmp_path: Path):
    from ridegym.controllers.onnx_export import export

    loaded = _load(folder)
    assert loaded.folder.onnx_bytes == export(folder, tmp_path / "out.onnx").read_bytes()


@pytest.mark.parametrize(("field", "value", "message"), [
    ("control_hz", "100", "control_hz must be"),
    ("control_hz", float("nan"), "control_hz must be"),
    ("damper_delay_s", -1, "damper_delay_s must be"),
    ("damper_delay_s", float("inf"), "damper_delay_s must be"),
    ("delay_model", "telepathic", "delay_model must be one of"),
    ("physics_hz", 5, "physics_hz must be"),
    ("objective", "speed", "objective must be one of"),
    ("observation", "full", "differs from the observation kind"),
    ("observation_history", -2, "observation_history must be"),
    ("surprise", 1, r"unknown field\(s\) \['surprise'\]"),
    ("control_hz", None, "settings has no 'control_hz'"),  # None: the field removed
])
def test_bad_card_settings_are_refused_naming_the_field(folder: Path, field: str, value: object, message: str):
    card = json.loads((folder / "card.json").read_text())
    if value is None:
        del card["settings"][field]
    else:
        card["settings"][field] = value
    (folder / "card.json").write_text(json.dumps(card))  # json writes NaN / Infinity as Python reads them
    with pytest.raises(ValueError, match=message) as info:
        _load(folder)
    assert "card.json" in str(info.value) and "\n" not in str(info.value)


def test_the_benchmark_reads_only_verified_cards(folder: Path):
    from ridegym.agents.benchmark_runs import BenchmarkConfig, controller_specs

    card = json.loads((folder / "card.json").read_text())
    card["settings"]["control_hz"] = "100"  # int("100") would have run it
    (folder / "card.json").write_text(json.dumps(card))
    config = BenchmarkConfig(policy_dir=str(folder.parent), controllers=("ppo_3ms_command",))
    folder.rename(folder.parent / "ppo_delay3ms_command_seed0")
    with pytest.raises(ValueError, match="card.json: settings: control_hz must be"):
        controller_specs(config)


def test_a_symbolic_link_in_the_folder_is_refused(folder: Path, tmp_path: Path):
    outside = tmp_path / "outside_eval.json"
    shutil.copyfile(folder / "eval.json", outside)  # the same bytes: the hash alone would pass it
    (folder / "eval.json").unlink()
    (folder / "eval.json").symlink_to(outside)
    with pytest.raises(ValueError, match=r"symbolic link\(s\) \['eval.json'\]"):
        _load(folder)
    (folder / "eval.json").unlink()
    shutil.copyfile(outside, folder / "eval.json")
    _load(folder)
    (folder / "checkpoints").symlink_to(tmp_path, target_is_directory=True)  # a sub-folder escaping it
    with pytest.raises(ValueError, match=r"symbolic link\(s\) \['checkpoints'\]"):
        _load(folder)


def test_a_file_over_its_cap_is_refused(folder: Path, monkeypatch):
    from ridegym.controllers import policy_format

    card = (folder / "card.json").read_bytes()
    (folder / "card.json").write_bytes(card + b" " * (policy_format.MAX_FILE_BYTES["card.json"] - len(card) + 1))
    with pytest.raises(ValueError, match=r"card.json is \d+ bytes, over the cap of 4194304 bytes: refused"):
        _load(folder)
    (folder / "card.json").write_bytes(card)
    monkeypatch.setitem(policy_format.MAX_FILE_BYTES, "policy.onnx", (folder / "policy.onnx").stat().st_size - 1)
    with pytest.raises(ValueError, match="policy.onnx is .* over the cap"):
        _load(folder)


def test_a_memory_bomb_graph_is_refused_without_being_run(folder: Path):
    """The folder's graph plus a branch that would allocate 8e12 bytes (added, times 0, to the
    damping): the interface check alone passes it, so only the comparison keeps it from the
    runtime (this test never runs it)."""
    import onnx
    from onnx import helper, numpy_helper

    from ridegym.controllers.policy_graph import check_onnx

    model = onnx.load_model_from_string((folder / "policy.onnx").read_bytes())
    graph = model.graph
    last = next(n for n in graph.node if "damping_n_s_per_m" in n.output)
    last.output[0] = "damping_honest"
    graph.initializer.extend([numpy_helper.from_array(np.array([1_000_000, 1_000_000], dtype=np.int64), "bomb_shape"),
                              numpy_helper.from_array(np.array(0.0), "bomb_zero")])
    graph.node.extend([
        helper.make_node("ConstantOfShape", ["bomb_shape"], ["bomb"], value=numpy_helper.from_array(np.array([1.0]))),
        helper.make_node("ReduceMax", ["bomb"], ["bomb_max"], keepdims=0),
        helper.make_node("Mul", ["bomb_max", "bomb_zero"], ["bomb_nothing"]),
        helper.make_node("Add", ["damping_honest", "bomb_nothing"], ["damping_n_s_per_m"]),
    ])
    data = model.SerializeToString()
    check_onnx(data, 16, "bomb.onnx")  # a valid graph of the policy's interface
    (folder / "policy.onnx").write_bytes(data)
    _relist(folder)
    with pytest.raises(ValueError, match="policy.onnx is not the graph ridegym builds"):
        _load(folder)


def test_a_folder_verified_once_is_not_rebuilt_but_an_altered_one_is_refused(tmp_path):
    """The in-process record of verified folders is keyed on the SHA-256 of the card and of each
    file: loading the same bytes again skips the rebuild, and a graph altered after a verified load
    (re-hashed in the card, so it passes the hash check) is rebuilt and refused."""
    import ridegym.controllers.policy_format as policy_format

    folder = tmp_path / "p"
    shutil.copytree(SHIPPED, folder, ignore=shutil.ignore_patterns("checkpoints", "tb"))
    read_policy_folder(folder)
    calls = []
    real = policy_format.verified_graph
    policy_format.verified_graph = lambda *a, **k: calls.append(1) or real(*a, **k)
    try:
        read_policy_folder(folder)
        assert calls == []  # the same bytes: not rebuilt
        graph = bytearray((folder / "policy.onnx").read_bytes())
        graph[-1] ^= 0x01
        (folder / "policy.onnx").write_bytes(bytes(graph))
        card = json.loads((folder / "card.json").read_text())
        card["files"]["policy.onnx"] = sha256(bytes(graph))
        (folder / "card.json").write_text(json.dumps(card))
        with pytest.raises(ValueError, match="is not the graph ridegym builds"):
            read_policy_folder(folder)
        assert calls == [1]
    finally:
        policy_format.verified_graph = real
