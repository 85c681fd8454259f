"""PPO training, resuming, the RL Zoo entry point and the PPO controller."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from ridegym.agents.ppo import TrainConfig, held_out_scenarios, load_hyperparams, train  # noqa: E402

from ridegym import simulate  # noqa: E402
from ridegym.controllers.policy import PolicyController
from ridegym.physics.observation import SENSOR_NAMES  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
SMALL = dict(n_steps=64, batch_size=128, n_epochs=1)


def _small_config(out: Path, total: int, **kw) -> TrainConfig:
    return TrainConfig(**dict(out_dir=str(out), total_timesteps=total, n_envs=4, n_eval_episodes=2, progress_bar=False,
                              tensorboard=False, extra_hyperparams=SMALL, eval_freq_steps=512,
                              checkpoint_freq_steps=256) | kw)


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ppo")
    train(_small_config(out, 512), baselines={"impossible": 1e9, "trivial": 0.0})
    return out


def test_training_writes_policy_folder_and_card(trained: Path):
    for name in ("weights.safetensors", "normalisation.json", "policy.onnx", "card.json", "eval.json", "run.json"):
        assert (trained / name).is_file(), name
    assert not list(trained.glob("*.pkl")) and not list(trained.glob("*.zip"))
    card = json.loads((trained / "card.json").read_text())
    assert set(card["files"]) == {"weights.safetensors", "normalisation.json", "policy.onnx", "eval.json", "run.json"}
    assert card["observation"]["names"] == list(SENSOR_NAMES)
    assert card["architecture"]["activation"] == "tanh" and card["settings"]["delay_model"]
    assert card["timesteps"] == 512
    assert card["settings"]["control_hz"] == 100
    assert card["evaluations"] and card["evaluations"][-1]["timesteps"] == 512
    assert np.isfinite(card["evaluations"][-1]["average_grip_index"])
    assert "trivial" in card["passed_baselines_at_wall_s"]
    assert "impossible" not in card["passed_baselines_at_wall_s"]


def test_controller_acts_in_range_and_batches_alike(trained: Path):
    ctrl = PolicyController.load(trained)
    result = simulate("braking", controller=ctrl, record_trace=False)
    assert result.metrics["failure"] == "" and result.metrics["average_grip_index"] > 0
    obs = np.zeros((3, len(SENSOR_NAMES)), dtype=np.float32)
    obs[:, 2] = 20.0
    obs[1, 0] = 10.0
    single = np.stack([ctrl.act(o) for o in obs])
    np.testing.assert_allclose(ctrl.act_batch(obs), single, rtol=1e-6)
    assert np.all((single >= 200.0 - 1e-9) & (single <= 30_000.0 + 1e-9))


class Stop(Exception):
    pass


def test_resume_continues_to_the_same_step_count(tmp_path: Path):
    # a time line of 64-step units (a rollout of 4 envs x 16 steps; an evaluation every unit, a
    # checkpoint every two) at 5 Hz control (a held-out evaluation: one policy call per control
    # step): what a resume keeps does not depend on the lengths
    unit = 64
    kw = dict(eval_freq_steps=unit, checkpoint_freq_steps=2 * unit, control_hz=5.0,
              extra_hyperparams=dict(n_steps=unit // 4, batch_size=unit, n_epochs=1))

    def stop_at_3_units(steps: int, grip: float) -> None:
        if steps >= 3 * unit:
            raise Stop

    with pytest.raises(Stop):
        train(_small_config(tmp_path, 4 * unit, **kw), on_evaluation=stop_at_3_units)
    assert (tmp_path / "checkpoints" / f"step_{2 * unit:09d}").is_dir()
    card = train(_small_config(tmp_path, 4 * unit, **kw))  # from unit 2
    assert card["timesteps"] == 4 * unit and card["resumed_from_timesteps"] == 2 * unit
    history = json.loads((tmp_path / "eval.json").read_text())["history"]
    # the first run's evaluations up to unit 2 kept, the one at unit 3 made again
    assert [h["timesteps"] for h in history] == [unit, 2 * unit, 3 * unit, 4 * unit]


@pytest.mark.slow
def test_training_killed_mid_run_resumes(tmp_path: Path):
    """A training process killed after its first checkpoint resumes and ends at the asked step count.
    At 5 Hz control: a held-out evaluation costs a policy call per control step, and the rate plays
    no part in a resume."""
    code = (
        "import sys; from ridegym.agents.ppo import TrainConfig, train\n"
        f"train(TrainConfig(out_dir={str(tmp_path)!r}, total_timesteps=100_000, n_envs=4, eval_freq_steps=512,"
        f" n_eval_episodes=2, checkpoint_freq_steps=256, progress_bar=False, tensorboard=False,"
        f" control_hz=5.0, extra_hyperparams={SMALL!r}))\n"
    )
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, cwd=REPO)
    try:
        ckpt_dir = tmp_path / "checkpoints"
        for _ in range(600):
            if ckpt_dir.exists() and len(list(ckpt_dir.glob("step_*/manifest.json"))) >= 2:
                break
            if proc.poll() is not None:
                break
            import time

            time.sleep(0.1)
    finally:
        proc.kill()
        proc.wait()
    assert not (tmp_path / "card.json").exists(), "the run should have been killed before it finished"
    card = train(_small_config(tmp_path, 2048, control_hz=5.0))
    assert card["timesteps"] == 2048


def test_missing_or_corrupt_policy_raises(tmp_path: Path, trained: Path):
    with pytest.raises(ValueError, match="card.json"):
        PolicyController.load(tmp_path)
    for name in ("weights.safetensors", "normalisation.json", "policy.onnx", "eval.json", "run.json", "card.json"):
        (tmp_path / name).write_bytes((trained / name).read_bytes())
    PolicyController.load(tmp_path)
    (tmp_path / "policy.onnx").write_bytes(b"not a graph")
    with pytest.raises(ValueError, match="policy.onnx does not match its SHA-256"):
        PolicyController.load(tmp_path)


def test_held_out_scenarios_are_fixed_and_unseen():
    a, b = held_out_scenarios(4), held_out_scenarios(4)
    assert a == b
    assert all(s.road_seed >= 1_000_000 for s in a)


def test_hyperparams_file_is_the_zoo_entry():
    hp = load_hyperparams()
    assert hp["policy"] == "MlpPolicy" and hp["normalize"] is True and int(hp["n_envs"]) >= 1


@pytest.mark.slow
def test_rl_zoo_trains_a_few_hundred_steps(tmp_path: Path):
    pytest.importorskip("rl_zoo3")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "ridegym/Motorcycle5DOF-v0",
           "--gym-packages", "ridegym", "--conf-file", str(REPO / "agents" / "hyperparams" / "ppo.yml"),
           "-n", "256", "--log-folder", str(tmp_path), "--eval-freq", "-1", "--seed", "0",
           "--hyperparams", "n_steps:32", "batch_size:64", "n_epochs:1"]
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO))
    done = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert list(tmp_path.rglob("*.zip")), "RL Zoo saved no model"


def test_training_is_reproducible_from_its_settings(tmp_path: Path, trained: Path):
    """The same settings and seed give the same policy (what a card's command relies on)."""
    from ridegym.controllers.policy_format import read_policy_folder

    train(_small_config(tmp_path, 512), baselines={"impossible": 1e9, "trivial": 0.0})
    a, b = read_policy_folder(trained), read_policy_folder(tmp_path)
    assert a.weights.keys() == b.weights.keys()
    for name in a.weights:
        assert np.array_equal(a.weights[name], b.weights[name]), name
    np.testing.assert_array_equal(a.normalisation["obs_mean"], b.normalisation["obs_mean"])
    assert (trained / "policy.onnx").read_bytes() == (tmp_path / "policy.onnx").read_bytes()


@pytest.mark.slow
def test_training_logs_rollout_curves_to_tensorboard(tmp_path: Path):
    """The episodes' returns reach TensorBoard as rollout/ep_rew_mean (a VecMonitor in training)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    # 2 envs x 640 steps: every env ends at least one 5 s episode (500 control steps)
    train(TrainConfig(out_dir=str(tmp_path), total_timesteps=1280, n_envs=2, n_eval_episodes=1, progress_bar=False,
                      eval_freq_steps=10_000, checkpoint_freq_steps=10_000, extra_hyperparams=SMALL))
    (events,) = [p.parent for p in (tmp_path / "tb").rglob("events.out.tfevents.*")]
    tags = EventAccumulator(str(events)).Reload().Tags()["scalars"]
    assert "rollout/ep_rew_mean" in tags and "rollout/ep_len_mean" in tags
