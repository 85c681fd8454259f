"""PPO fine-tuning from a policy folder: it starts from the folder's exact actions, the critic
learns alone first, the result is an ordinary policy folder that reproduces its card."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from ridegym.agents.benchmark_runs import POLICY_DIR, policy_name  # noqa: E402
from ridegym.agents.finetune import ACTOR_PREFIXES  # noqa: E402
from ridegym.agents.ppo import finetune_config, held_out_scenarios, train  # noqa: E402

from ridegym.controllers.policy import PolicyController  # noqa: E402
from ridegym.controllers.policy_format import read_policy_folder  # noqa: E402
from ridegym.envs.episodes import EnvSettings  # noqa: E402
from ridegym.envs.evaluation import evaluate_controllers  # noqa: E402
from ridegym.physics.metrics import mean_score  # noqa: E402

CLONE = POLICY_DIR / "mpc_distilled_delay0ms_seed0"
N_EVAL = 2
# one rollout of 2 envs x 32 steps per update: the mechanics, not the learning
SMALL = dict(n_steps=32, batch_size=64, n_epochs=2, learning_rate=1e-3, target_kl=None)


def _config(out: Path, total: int, warmup: int):
    return finetune_config(CLONE, critic_warmup_steps=warmup, out_dir=str(out), total_timesteps=total, n_envs=2,
                           n_eval_episodes=N_EVAL, eval_freq_steps=10**9, checkpoint_freq_steps=10**9,
                           progress_bar=False, tensorboard=False, extra_hyperparams=SMALL)


@pytest.fixture(scope="module")
def warmed(tmp_path_factory) -> Path:
    """Two updates, both inside the critic's warm-up."""
    out = tmp_path_factory.mktemp("finetune_warm")
    train(_config(out, 128, warmup=10**6))
    return out


@pytest.mark.slow  # trains (about 10-20 s with the first torch import)
def test_first_evaluation_is_the_folders_policy(warmed: Path):
    card = json.loads((warmed / "card.json").read_text())
    first = card["evaluations"][0]
    assert first["timesteps"] == 0  # evaluated before any update
    clone = PolicyController.load(CLONE)
    settings = EnvSettings(**clone.card["settings"])
    reference = mean_score(evaluate_controllers(lambda: clone, held_out_scenarios(N_EVAL), settings)).mean
    assert first["average_grip_index"] == pytest.approx(reference, rel=2e-3)


@pytest.mark.slow  # trains (about 10-20 s with the first torch import)
def test_the_critic_learns_alone_during_the_warm_up(warmed: Path):
    clone = read_policy_folder(CLONE).weights
    tuned = read_policy_folder(warmed).weights
    assert clone is not None and tuned is not None
    for name, value in clone.items():
        if name.startswith(ACTOR_PREFIXES):
            np.testing.assert_array_equal(tuned[name], value, err_msg=name)  # not one bit moved
    np.testing.assert_array_equal(tuned["log_std"], np.full(4, -2.0, dtype=np.float32))
    # SB3 initialises every bias to 0: a critic bias away from 0 is the critic's own updates
    assert np.abs(tuned["value_net.bias"]).max() > 1e-4 and np.abs(tuned["mlp_extractor.value_net.0.bias"]).max() > 1e-4
    card = json.loads((warmed / "card.json").read_text())
    assert card["initialisation"]["policy"] == str(CLONE) and card["critic_warmup_steps"] == 10**6
    stored = json.loads((warmed / "normalisation.json").read_text())
    for key in ("obs_mean", "obs_var"):  # the folder's normalisation, frozen through the run
        np.testing.assert_array_equal(np.asarray(stored[key]), np.asarray(read_policy_folder(CLONE).normalisation[key]))


@pytest.mark.slow  # trains (about 10-20 s with the first torch import)
def test_after_the_warm_up_the_actor_moves_and_the_folder_reproduces(tmp_path: Path):
    out = tmp_path / "tuned"
    train(_config(out, 128, warmup=64))
    clone = read_policy_folder(CLONE).weights
    tuned = read_policy_folder(out).weights
    assert clone is not None and tuned is not None
    assert any(not np.array_equal(tuned[k], v) for k, v in clone.items() if k.startswith(ACTOR_PREFIXES))
    card = json.loads((out / "card.json").read_text())
    assert policy_name(card) == "ppo_finetuned_0ms"
    policy = PolicyController.load(out)  # an ordinary, verified policy folder
    settings = EnvSettings(**policy.card["settings"])
    again = mean_score(evaluate_controllers(lambda: policy, held_out_scenarios(N_EVAL), settings)).mean
    assert again == pytest.approx(card["evaluations"][-1]["average_grip_index"], rel=2e-3)


def test_an_actor_of_other_shapes_is_refused_before_anything_is_copied():
    """The shape check alone (no torch, no env): a PPO policy whose actor is 64 wide."""
    from types import SimpleNamespace

    from ridegym.agents.finetune import initialise_from_folder

    clone = read_policy_folder(CLONE).weights
    assert clone is not None
    narrow = {k: np.zeros(tuple(64 if d == 256 else d for d in v.shape)) for k, v in clone.items()}
    model = SimpleNamespace(policy=SimpleNamespace(state_dict=lambda: narrow))
    with pytest.raises(ValueError, match="mpc_distilled_delay0ms_seed0.*does not fit"):
        initialise_from_folder(model, SimpleNamespace(), CLONE)
    same = {k: np.zeros(v.shape) for k, v in clone.items()}
    venv = SimpleNamespace(observation_space=SimpleNamespace(shape=(16,)), clip_obs=10.0, epsilon=1e-8)
    model = SimpleNamespace(policy=SimpleNamespace(state_dict=lambda: same))
    with pytest.raises(ValueError, match=r"observation width \(70,\) against the env's \(16,\)"):
        initialise_from_folder(model, venv, CLONE)  # the env's observation must be the folder's


@pytest.mark.slow  # builds the env and the PPO model (about 5-15 s with the first torch import)
def test_an_actor_that_does_not_fit_is_refused(tmp_path: Path):
    config = _config(tmp_path / "x", 64, warmup=0)
    config.extra_hyperparams["policy_kwargs"] = dict(config.extra_hyperparams["policy_kwargs"],
                                                     net_arch={"pi": [64, 64], "vf": [64]})
    with pytest.raises(ValueError, match="mpc_distilled_delay0ms_seed0.*does not fit"):
        train(config)


def test_a_deployment_copy_without_weights_is_refused(tmp_path: Path):
    import shutil

    folder = tmp_path / "clone"
    shutil.copytree(CLONE, folder)
    (folder / "weights.safetensors").unlink()
    with pytest.raises(ValueError, match=r"clone.*weights\.safetensors"):  # listed, missing: nothing to copy
        finetune_config(folder)
