"""SAC, TD3 and TQC through ``ridegym train``: the settings refused by name, the policy folder's
graph computing the learner's deterministic action, the replay buffer kept across a resume.

The graph tests build each learner on the env (no learning) and compare the folder's ONNX
actions with SB3's ``predict`` on the same normalised observations. The training tests (slow
layer) run a few hundred steps: they are about the run's records, not its learning.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from ridegym.agents.algorithms import ALGORITHMS, algorithm, model_kwargs  # noqa: E402
from ridegym.agents.ppo import TrainConfig, _policy_kwargs, default_run_dir, load_hyperparams, train  # noqa: E402

from ridegym.controllers.policy_graph import actor_layout, actor_squash  # noqa: E402

OFF_POLICY = ("SAC", "TD3", "TQC")
CONTROL_HZ = 5.0  # a held-out evaluation: 25 policy calls per 5 s episode


def test_algo_is_checked_at_construction_and_named():
    assert TrainConfig(algo="sac").algo == "SAC"
    with pytest.raises(ValueError, match=r"algo must be one of \['PPO', 'SAC', 'TD3', 'TQC'\], got 'A2C'"):
        TrainConfig(algo="A2C")
    with pytest.raises(ValueError, match="init_from: fine-tuning from a policy folder is PPO's"):
        TrainConfig(algo="SAC", init_from="agents/policies/ppo_delay0ms_seed0")


def test_each_learner_reads_its_own_yaml_and_run_folder():
    for name, algo in ALGORITHMS.items():
        config = TrainConfig(algo=name)
        assert config.hyperparams_file() == algo.hyperparams_path and algo.hyperparams_path.is_file()
        assert default_run_dir(config).parts[:2] == ("runs", name.lower())
        hp = load_hyperparams(config.hyperparams_file())
        kwargs = model_kwargs(hp, algo, _policy_kwargs(hp, algo.default_activation))
        assert "n_envs" not in kwargs and "noise_type" not in kwargs
    td3 = load_hyperparams(algorithm("TD3").hyperparams_path)
    noise = model_kwargs(td3, algorithm("TD3"), _policy_kwargs(td3, "ReLU"))["action_noise"]
    assert np.allclose(noise._sigma, 0.1)


def test_action_noise_is_refused_where_it_cannot_apply():
    with pytest.raises(ValueError, match="noise_type 'ornstein-uhlenbeck'"):
        model_kwargs({"noise_type": "ornstein-uhlenbeck"}, algorithm("SAC"), {})
    with pytest.raises(ValueError, match="noise_type 'normal'"):
        model_kwargs({"noise_type": "normal"}, algorithm("PPO"), {})
    with pytest.raises(ValueError, match="noise_std must be > 0"):
        model_kwargs({"noise_type": "normal", "noise_std": 0.0}, algorithm("TD3"), {})


def _untrained(name: str, obs_dim_settings: dict):
    """The learner built on the env at its YAML's settings, with random weights and statistics."""
    from ridegym.agents.sb3_adapter import make_sb3_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    algo = algorithm(name)
    hp = load_hyperparams(algo.hyperparams_path) | {"learning_starts": 0, "buffer_size": 64}
    pk = _policy_kwargs(hp, algo.default_activation)
    venv = VecNormalize(make_sb3_vec_env(2, seed=0, **obs_dim_settings), gamma=0.95)
    rng = np.random.default_rng(3)
    venv.obs_rms.mean = rng.normal(0.0, 2.0, venv.observation_space.shape)
    venv.obs_rms.var = rng.uniform(0.5, 4.0, venv.observation_space.shape)
    model = algo.load_class()("MlpPolicy", venv, seed=1, device="cpu", **model_kwargs(hp, algo, pk))
    return model, venv, pk


@pytest.mark.parametrize("name", OFF_POLICY)
def test_folder_graph_computes_the_learners_deterministic_action(name: str, tmp_path: Path):
    from ridegym.agents.ppo import _vecnormalize_stats

    from ridegym.controllers.policy import PolicyController
    from ridegym.controllers.policy_format import ACTIVATIONS, policy_card_fields, write_policy_files
    from ridegym.envs.episodes import EnvSettings

    settings = {"control_hz": 100.0, "damper_delay_s": 0.0, "observation_history": 2}
    model, venv, pk = _untrained(name, settings)
    try:
        weights = {k: v.detach().numpy() for k, v in model.policy.state_dict().items()}
        assert actor_layout(weights) == ("TD3" if name == "TD3" else "SAC") and actor_squash(weights) == "tanh"
        stats = _vecnormalize_stats(venv)
        card = {"algo": name, **policy_card_fields(settings, EnvSettings(**settings).damping_range,
                                                   ACTIVATIONS[pk["activation_fn"]], pk.get("net_arch"), stats)}
        write_policy_files(tmp_path, card, weights, stats)
        policy = PolicyController.load(tmp_path)
        rng = np.random.default_rng(0)
        obs = (stats["obs_mean"] + np.sqrt(stats["obs_var"]) * rng.normal(0.0, 2.0, (64, len(stats["obs_mean"])))
               ).astype(np.float32)
        expected, _ = model.policy.predict(venv.normalize_obs(obs), deterministic=True)
        got = policy.action(obs)
        assert np.abs(got).max() <= 1.0
        assert np.allclose(got, expected, rtol=0.0, atol=2e-6), np.abs(got - expected).max()
        # a tanh actor is not clipped: the graph's output differs from a clip where the pre-activation is > 1
        assert 0.05 < np.abs(got).mean() < 1.0
    finally:
        venv.close()


def _config(out: Path, name: str, total: int, **kw) -> TrainConfig:
    return TrainConfig(**dict(algo=name, out_dir=str(out), total_timesteps=total, n_envs=4, control_hz=CONTROL_HZ,
                              eval_freq_steps=64, n_eval_episodes=2, checkpoint_freq_steps=64, progress_bar=False,
                              tensorboard=False,
                              extra_hyperparams={"learning_starts": 32, "buffer_size": 512, "batch_size": 32}) | kw)


class Stop(Exception):
    pass


def _stop_at(limit: int):
    """An evaluation hook that ends training at the first evaluation at ``limit`` steps or later."""
    def stop(steps: int, grip: float) -> None:
        if steps >= limit:
            raise Stop(steps)

    return stop


@pytest.mark.slow
@pytest.mark.parametrize("name", OFF_POLICY)
def test_interrupted_run_resumes_with_its_replay_buffer(name: str, tmp_path: Path):
    from ridegym.agents.ppo import CHECKPOINT_REPLAY, _read_checkpoint

    from ridegym.controllers.policy import PolicyController

    out = tmp_path / "run"

    with pytest.raises(Stop):
        train(_config(out, name, 384), on_evaluation=_stop_at(256))
    kept = sorted(p.name for p in (out / "checkpoints").iterdir())
    assert kept == ["step_000000128", "step_000000192"]  # an off-policy run keeps its newest two
    identity = json.loads((out / "run.json").read_text())["config"]
    assert identity["algo"] == name
    sha = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()
    manifest, tensors, _ = _read_checkpoint(out / "checkpoints" / "step_000000192", sha)
    assert manifest["replay"] == {"pos": 48, "full": False, "rows": 48}  # 192 steps of 4 envs
    assert tensors["replay"]["observations"].shape[:2] == (48, 4)

    resumed: list = []
    import ridegym.agents.algorithms as algorithms

    real = algorithms.restore_replay

    def spy(model, arrays, position):
        real(model, arrays, position)
        resumed.append((model.replay_buffer.pos, model.replay_buffer.observations[:48].copy()))

    algorithms.restore_replay = spy
    try:
        card = train(_config(out, name, 384))
    finally:
        algorithms.restore_replay = real
    assert resumed and resumed[0][0] == 48 and np.array_equal(resumed[0][1], tensors["replay"]["observations"])
    assert card["algo"] == name and card["resumed_from_timesteps"] == 192 and card["timesteps"] == 384
    assert [e["timesteps"] for e in card["evaluations"]] == [64, 128, 192, 256, 320, 384]
    assert CHECKPOINT_REPLAY not in card["files"]  # the buffer stays in the run's checkpoints
    assert f"--algo {name}" in card["command"]
    PolicyController.load(out)


@pytest.mark.slow
def test_a_replay_buffer_that_does_not_fit_is_skipped(tmp_path: Path):
    out = tmp_path / "run"

    with pytest.raises(Stop):
        train(_config(out, "SAC", 256), on_evaluation=_stop_at(192))
    newest = out / "checkpoints" / "step_000000128"
    manifest = json.loads((newest / "manifest.json").read_text())
    manifest["replay"]["rows"] = 40  # rows the arrays do not hold
    (newest / "manifest.json").write_text(json.dumps(manifest))
    card = train(_config(out, "SAC", 256))
    assert card["resumed_from_timesteps"] == 64
    assert any("step_000000128" in s and "replay rows" in s for s in card["skipped_checkpoints"])


@pytest.mark.slow
def test_a_sac_checkpoint_is_not_a_ppo_run(tmp_path: Path):
    out = tmp_path / "run"

    with pytest.raises(Stop):
        train(_config(out, "SAC", 256), on_evaluation=_stop_at(128))
    with pytest.raises(ValueError, match="another configuration.*algo"):
        train(_config(out, "PPO", 256, extra_hyperparams={"n_steps": 16, "batch_size": 64, "n_epochs": 1}))


@pytest.mark.slow
def test_bench_learners_measures_the_learners_as_train_builds_them():
    from script_module import load_script

    bench = load_script("bench_learners.py")
    args = bench.Args(steps=64, repeats=1, learning_starts=64)
    model, hp = bench._model("TD3", args)
    try:
        assert type(model).__name__ == "TD3" and model.learning_starts == 64 and model.gamma == hp["gamma"]
        assert model.policy.actor.mu[0].in_features == model.observation_space.shape[0] == 70  # the clone's observation
    finally:
        model.env.close()
    assert bench.rate("TD3", args) > 0.0
