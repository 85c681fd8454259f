"""The ONNX policy: agreement with the torch SB3 policy in closed loop, the graph's interface,
``ridegym export``, and inference without torch, stable-baselines3 or any unpickling."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ridegym.agents.ppo import held_out_scenarios

from ridegym.controllers.policy import PolicyController
from ridegym.envs.episodes import EnvSettings
from ridegym.envs.evaluation import evaluate_controllers
from ridegym.physics.actions import action_to_damping
from ridegym.physics.scenarios import study

REPO = Path(__file__).resolve().parent.parent
SHIPPED = REPO / "agents" / "policies" / "ppo_delay3ms_command_seed0"
AGREEMENT_RTOL = 1e-5


class TorchController:
    """The same policy run by torch through SB3's ActorCriticPolicy (the training-time path),
    comparing the ONNX controller's output on every observation it sees."""

    def __init__(self, onnx: PolicyController) -> None:
        import torch
        from gymnasium import spaces
        from stable_baselines3.common.policies import ActorCriticPolicy

        torch.set_num_threads(1)
        folder = onnx.folder
        arch = folder.card["architecture"]
        activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[arch["activation"]]
        low, high = EnvSettings(observation=onnx.observation).observation_bounds()
        self.policy = ActorCriticPolicy(spaces.Box(low, high, dtype=np.float32),
                                        spaces.Box(-1.0, 1.0, (4,), dtype=np.float32), lambda _: 0.0,
                                        net_arch=arch["net_arch"], activation_fn=activation,
                                        log_std_init=arch.get("log_std_init") or 0.0)
        self.policy.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in folder.weights.items()})
        self.policy.set_training_mode(False)
        norm = folder.normalisation
        self.mean, self.std, self.clip = norm["obs_mean"], np.sqrt(norm["obs_var"] + norm["epsilon"]), norm["clip_obs"]
        self.onnx = onnx
        self.worst = 0.0
        self.calls = 0

    def reset(self) -> None:
        pass

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        z = np.clip((obs - self.mean) / self.std, -self.clip, self.clip)  # as VecNormalize.normalize_obs
        action, _ = self.policy.predict(z, deterministic=True)
        damping = action_to_damping(np.clip(action, -1.0, 1.0), self.onnx.damping_range)
        other = self.onnx.act_batch(obs)
        self.worst = max(self.worst, float(np.max(np.abs(other - damping) / damping)))
        self.calls += 1
        return damping


@pytest.fixture(scope="module")
def controller() -> PolicyController:
    return PolicyController.load(SHIPPED)


def test_card_settings_are_exposed(controller: PolicyController):
    card = json.loads((SHIPPED / "card.json").read_text())
    assert controller.control_hz == card["settings"]["control_hz"] == 100
    assert controller.damper_delay_s == card["settings"]["damper_delay_s"] == 0.003
    assert controller.delay_model == card["settings"].get("delay_model", "thesis")
    assert controller.observation == "sensors" and controller.obs_dim == 16


def test_onnx_agrees_with_the_torch_policy_in_closed_loop(controller: PolicyController):
    pytest.importorskip("stable_baselines3")
    torch_ctrl = TorchController(controller)
    settings = EnvSettings(damper_delay_s=controller.damper_delay_s, control_hz=controller.control_hz)
    scenarios = [study("braking_sweep")[-1], study("bank_brake_grid")[-1], *held_out_scenarios(2)]
    by_torch = evaluate_controllers(lambda: torch_ctrl, scenarios, settings)
    assert torch_ctrl.calls > 100
    assert torch_ctrl.worst <= AGREEMENT_RTOL, torch_ctrl.worst  # same observations, every step
    by_onnx = evaluate_controllers(lambda: controller, scenarios, settings)  # its own closed loop
    for a, b in zip(by_torch, by_onnx):
        assert a["failure"] == b["failure"]
        for key in ("average_grip_index", "front_grip_index", "rear_grip_index", "return"):
            assert abs(a[key] - b[key]) <= AGREEMENT_RTOL * abs(a[key]), (key, a[key], b[key])


def test_graph_interface(controller: PolicyController):
    import onnx

    model = onnx.load_model_from_string((SHIPPED / "policy.onnx").read_bytes())
    (inp,) = model.graph.input
    assert inp.name == "observation" and inp.type.tensor_type.elem_type == onnx.TensorProto.FLOAT
    assert [d.dim_param or d.dim_value for d in inp.type.tensor_type.shape.dim] == ["batch", 16]
    assert [o.name for o in model.graph.output] == ["action", "damping_n_s_per_m"]
    assert {n.op_type for n in model.graph.node} <= {"Cast", "Sub", "Div", "Max", "Min", "Gemm", "Tanh", "Add", "Mul",
                                                      "Exp"}


def test_batch_and_single_agree_and_shapes_are_checked(controller: PolicyController):
    obs = np.tile(controller.folder.normalisation["obs_mean"].astype(np.float32), (64, 1))
    obs[:, 0] = np.linspace(0.0, 14.0, 64)
    batch = controller.act_batch(obs)
    assert batch.shape == (64, 4) and np.all((batch >= 200.0 - 1e-9) & (batch <= 30_000.0 + 1e-9))
    np.testing.assert_allclose(np.stack([controller.act(o) for o in obs]), batch, rtol=1e-12)
    with pytest.raises(ValueError, match=r"shape \(N, 16\)"):
        controller.act_batch(obs[:, :10])
    with pytest.raises(ValueError, match="one observation"):
        controller.act(obs)
    obs[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        controller.act_batch(obs)


def test_export_writes_the_graph(tmp_path: Path, controller: PolicyController):
    import onnxruntime as ort

    from ridegym.controllers.onnx_export import main

    out = tmp_path / "deploy" / "bike.onnx"
    assert main([str(SHIPPED), str(out)]) == 0
    session = ort.InferenceSession(out.read_bytes(), providers=["CPUExecutionProvider"])
    obs = np.tile(controller.folder.normalisation["obs_mean"].astype(np.float32), (5, 1))
    action, damping = session.run(None, {"observation": obs})
    np.testing.assert_array_equal(damping, controller.act_batch(obs))
    np.testing.assert_allclose(damping, action_to_damping(action, controller.damping_range), rtol=1e-12)
    assert main([str(tmp_path / "nowhere"), str(tmp_path / "x.onnx")]) == 2


@pytest.mark.slow
def test_inference_needs_no_torch_and_unpickles_nothing(tmp_path: Path):
    """Importing ridegym.agents.ppo / ridegym.agents.benchmark and benchmarking a PPO policy loads neither torch nor
    stable-baselines3, and loading and running the policy unpickles nothing (audit hook; the second
    run, after numba's own kernel cache is loaded, loads the policy folder afresh)."""
    code = f"""
import json, sys
events = []
recording = [False]
sys.addaudithook(lambda e, a: events.append(a[:2]) if recording[0] and e == "pickle.find_class" else None)
import ridegym.agents.ppo, ridegym.agents.benchmark
from ridegym.agents.benchmark_runs import benchmark_suite, run_job
suite = benchmark_suite(quick=True)[:2]
# numba's own kernel cache (written here at compile time) is loaded with pickle: load it first
run_job(dict(name="ppo_3ms_command", delay_ms=3, delay_model="command", control_hz=100, policy={str(SHIPPED)!r}), suite)
recording[0] = True
rows = run_job(dict(name="ppo_3ms_command", delay_ms=3, delay_model="command", control_hz=100, policy={str(SHIPPED)!r}), suite)
recording[0] = False
heavy = sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "stable_baselines3", "cloudpickle"))
print(json.dumps({{"heavy": heavy, "events": [list(map(str, e)) for e in events], "rows": len(rows)}}))
"""
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    done = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["rows"] == 2
    assert report["heavy"] == []
    assert report["events"] == []


def test_default_dependencies_hold_no_torch():
    import tomllib

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]

    def names(specs: list[str]) -> set[str]:
        return {s.split(">")[0].split("=")[0].split("<")[0].strip().lower() for s in specs}

    default = names(project["dependencies"])
    assert not default & {"torch", "stable-baselines3", "stable_baselines3", "rl_zoo3"}
    assert {"onnxruntime", "onnx", "safetensors"} <= default
    assert {"torch", "stable-baselines3"} <= names(project["optional-dependencies"]["train"])


def test_simulate_runs_a_loaded_policy_as_trained():
    """A loaded policy knows its control rate, delay, delay model and observation layout;
    simulate(scenario, controller=policy) uses them without the caller repeating them."""
    import ridegym
    from ridegym.controllers.policy import PolicyController

    policy = PolicyController.load(SHIPPED)
    assert policy.trained_settings["delay_model"] == "command" and policy.trained_settings["damper_delay_s"] == 0.003
    implicit = ridegym.simulate("braking", controller=policy, record_trace=False).metrics
    explicit = ridegym.simulate("braking", controller=PolicyController.load(SHIPPED), record_trace=False,
                                damper_delay_s=0.003, delay_model="command", control_hz=policy.control_hz).metrics
    assert implicit == explicit
    other = ridegym.simulate("braking", controller=policy, record_trace=False, damper_delay_s=0.0).metrics
    assert other != implicit  # the caller's setting overrides the trained one
