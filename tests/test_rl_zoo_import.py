"""RL Zoo -> ridegym: ``ridegym import-sb3`` of an RL Zoo run keeps the run's settings and pairs
each model with the normalisation saved with it (or refuses); the commands that need an extra say
which one; ``ridegym tune`` trains on the env features it is given and writes what it tuned.

The slow test trains a small RL Zoo run (``python -m rl_zoo3.train``, 2048 steps, env kwargs at
3 ms command delay with history and preview) and checks that the imported policy gives SB3's own
deterministic actions and that its card holds the run's env settings.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ridegym.agents.sb3_import import _pair, find_zoo_run, import_main, parse_settings, read_zoo_yaml

from ridegym import ENV_ID
from ridegym.cli import main as cli_main

REPO = Path(__file__).resolve().parent.parent
ENV_DIR = ENV_ID.replace("/", "-")  # RL Zoo's folder name for the env

ARGS_YML = f"""!!python/object/apply:collections.OrderedDict
- - - algo
    - ppo
  - - env
    - {ENV_ID}
  - - env_kwargs
    - damper_delay_s: 0.003
      observation_history: 3
  - - seed
    - 0
"""
CONFIG_YML = """!!python/object/apply:collections.OrderedDict
- - - normalize
    - true
  - - policy_kwargs
    - dict(log_std_init=-1.0, net_arch=dict(pi=[128, 128], vf=[128, 128]))
"""


def _fake_run(tmp_path: Path, *models: str, stats: tuple[str, ...] = ("vecnormalize.pkl",)) -> Path:
    """An RL Zoo run folder's layout (files empty: the pairing never opens them)."""
    run = tmp_path / f"{ENV_DIR}_1"
    params = run / ENV_DIR
    params.mkdir(parents=True)
    (params / "args.yml").write_text(ARGS_YML)
    (params / "config.yml").write_text(CONFIG_YML)
    for name in stats:
        (params if name == "vecnormalize.pkl" else run).joinpath(name).write_bytes(b"")
    for name in models:
        (run / name).write_bytes(b"")
    return run


def test_zoo_records_are_read_and_code_tags_refused(tmp_path: Path):
    """RL Zoo's OrderedDict tag becomes a dict; any other Python tag is refused, not run."""
    run = _fake_run(tmp_path, f"{ENV_DIR}.zip")
    zoo = find_zoo_run(run)
    assert zoo is not None and zoo.args["env"] == ENV_ID
    assert zoo.env_kwargs() == {"damper_delay_s": 0.003, "observation_history": 3}
    assert zoo.normalize() == {}
    evil = tmp_path / "evil.yml"
    evil.write_text("!!python/object/apply:os.system ['touch pwned']\n")
    with pytest.raises(ValueError, match="evil.yml"):
        read_zoo_yaml(evil)
    assert not (Path.cwd() / "pwned").exists()


def test_each_model_pairs_with_its_own_normalisation_or_is_refused(tmp_path: Path):
    # a finished run: the final model with <env>/vecnormalize.pkl; the best model refused (overwritten)
    run = _fake_run(tmp_path / "a", f"{ENV_DIR}.zip", "best_model.zip")
    zoo = find_zoo_run(run)
    model, stats = _pair(run, zoo, None)
    assert model.name == f"{ENV_DIR}.zip" and stats == run / ENV_DIR / "vecnormalize.pkl"
    with pytest.raises(ValueError, match="overwrote the best model's normalisation"):
        _pair(run, zoo, "best")
    # a run stopped before its end: vecnormalize.pkl was last written for the best model
    run = _fake_run(tmp_path / "b", "best_model.zip")
    model, stats = _pair(run, find_zoo_run(run), None)
    assert model.name == "best_model.zip" and stats.name == "vecnormalize.pkl"
    # a checkpoint pairs with its own statistics only
    run = _fake_run(tmp_path / "c", f"{ENV_DIR}.zip", "rl_model_4096_steps.zip", "rl_model_8192_steps.zip",
                    stats=("vecnormalize.pkl", "rl_model_vecnormalize_4096_steps.pkl"))
    zoo = find_zoo_run(run)
    assert _pair(run, zoo, "rl_model_4096_steps.zip")[1].name == "rl_model_vecnormalize_4096_steps.pkl"
    with pytest.raises(ValueError, match="rl_model_vecnormalize_8192_steps.pkl"):
        _pair(run, zoo, "rl_model_8192_steps.zip")
    # a run trained without normalize: no statistics, whatever file lies about
    run = _fake_run(tmp_path / "d", f"{ENV_DIR}.zip")
    (run / ENV_DIR / "config.yml").write_text(CONFIG_YML.replace("- true", "- false"))
    assert _pair(run, find_zoo_run(run), None) == (run / f"{ENV_DIR}.zip", None)


def test_settings_flag_fills_what_the_run_did_not_record_and_refuses_contradictions(tmp_path: Path, capsys):
    assert parse_settings('{"wheelbase_preview": true}') == {"wheelbase_preview": True}
    assert parse_settings("wheelbase_preview=true, delay_model=command") == {"wheelbase_preview": True,
                                                                           "delay_model": "command"}
    with pytest.raises(ValueError, match="key=value"):
        parse_settings("wheelbase_preview")
    run = _fake_run(tmp_path, f"{ENV_DIR}.zip")
    code = import_main([str(run), str(tmp_path / "out"), "--trust-pickle", "--settings", "damper_delay_s=0.002"])
    err = capsys.readouterr().err
    assert code == 2 and "damper_delay_s: recorded 0.003, given 0.002" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv,missing", [
    (["train", "--total-timesteps", "8"], "torch"),
    (["import-sb3", "SRC", "OUT", "--trust-pickle"], "stable_baselines3"),
    (["tune", "--n-trials", "1"], "optuna"),
])
def test_commands_without_their_extra_say_which_to_install(argv, missing, monkeypatch, tmp_path, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, missing, None)  # an import of it now fails as if not installed
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"ridegym {argv[0]}: needs the package {missing} (install the extra: pip install 'ridegym[train]')"
    assert not list(tmp_path.iterdir())  # nothing started


@pytest.mark.filterwarnings("ignore:The number of trials is too small:UserWarning")
def test_tune_trains_on_every_env_flag_and_writes_what_it_tuned(tmp_path: Path, monkeypatch):
    optuna = pytest.importorskip("optuna")
    import ridegym.agents.ppo
    import yaml
    from ridegym.agents import tune

    seen = {}

    def fake_train(config, on_evaluation=None):
        seen["config"] = config
        return {"wall_time_s": 1.0, "evaluations": [{"average_grip_index": 0.5}]}

    monkeypatch.setattr(ridegym.agents.ppo, "train", fake_train)
    args = tune.build_parser().parse_args(["--total-timesteps", "12345", "--observation-history", "3",
                                           "--wheelbase-preview", "--damper-delay-s", "0.003",
                                           "--action-mode", "law_residual", "--residual-ratio", "2.5"])
    args.eval_freq_steps = 1000
    study = optuna.create_study(direction="maximize")
    study.optimize(tune._objective(args, tmp_path), n_trials=1)
    config = seen["config"]
    assert (config.observation_history, config.wheelbase_preview, config.damper_delay_s) == (3, True, 0.003)
    assert (config.action_mode, config.residual_ratio) == ("law_residual", 2.5)
    tune.write_report(study, tmp_path)
    entry = yaml.safe_load((tmp_path / "best_hyperparams.yml").read_text())[ENV_ID]
    assert entry["n_timesteps"] == 12345
    assert entry["env_kwargs"] == config.env_settings()
    sampled = study.best_trial.params["log_std_init"]
    assert f"log_std_init={sampled!r}," in entry["policy_kwargs"]  # the exact value, not rounded


def test_train_refuses_a_hyperparameter_file_tuned_on_another_env(tmp_path: Path):
    pytest.importorskip("stable_baselines3")
    from ridegym.agents.ppo import HYPERPARAMS_PATH, TrainConfig, load_hyperparams, train
    from ridegym.agents.tune import hyperparams_yaml

    path = tmp_path / "best.yml"
    path.write_text(hyperparams_yaml(load_hyperparams(HYPERPARAMS_PATH),
                                     {"env_kwargs": {"observation_history": 3, "damper_delay_s": 0.0}}, ["tuned"]))
    with pytest.raises(ValueError, match="observation_history: file 3, run 0"):
        train(TrainConfig(out_dir=str(tmp_path / "run"), hyperparams_path=str(path), total_timesteps=64))
    assert not (tmp_path / "run").exists()


# ----------------------------------------------------------------------------- a real RL Zoo run

@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory) -> Path:
    pytest.importorskip("rl_zoo3")
    logs = tmp_path_factory.mktemp("zoo")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", ENV_ID, "--gym-packages", "ridegym",
           "--conf-file", str(REPO / "agents" / "hyperparams" / "ppo.yml"), "-n", "2048", "--log-folder", str(logs),
           "--eval-freq", "1024", "--eval-episodes", "1", "--n-eval-envs", "1", "--seed", "0",
           "--hyperparams", "n_steps:64", "batch_size:64", "n_epochs:1", "n_envs:4",
           "--env-kwargs", "damper_delay_s:0.003", "delay_model:'command'", "observation_history:3",
           "wheelbase_preview:True"]
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO))
    done = subprocess.run(cmd, env=env, cwd=logs, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    return logs / "ppo" / f"{ENV_DIR}_1"


@pytest.mark.slow
def test_rl_zoo_run_imports_with_its_settings_and_sb3s_actions(zoo_run: Path, tmp_path: Path, capsys):
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO

    from ridegym.controllers.policy import PolicyController

    torch.set_num_threads(1)
    out = tmp_path / "imported"
    assert cli_main(["import-sb3", str(zoo_run), str(out), "--trust-pickle"]) == 0
    ctrl = PolicyController.load(out)
    s = ctrl.settings
    assert (s["damper_delay_s"], s["delay_model"], s["observation_history"], s["wheelbase_preview"]) == (
        0.003, "command", 3, True)
    assert ctrl.obs_dim == 16 * 4 + 6
    assert ctrl.card["imported_from"]["zip"] == f"{ENV_DIR}.zip"

    model = PPO.load(str(zoo_run / f"{ENV_DIR}.zip"), device="cpu")
    with open(zoo_run / ENV_DIR / "vecnormalize.pkl", "rb") as f:
        vecnorm = pickle.load(f)
    rng = np.random.default_rng(0)
    obs = (vecnorm.obs_rms.mean + np.sqrt(vecnorm.obs_rms.var) * rng.normal(size=(64, ctrl.obs_dim))).astype(np.float32)
    expected, _ = model.predict(vecnorm.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(ctrl.action(obs), expected, rtol=0, atol=1e-5)

    # the best model was saved with statistics the run's end overwrote: refused in one line
    capsys.readouterr()
    assert cli_main(["import-sb3", str(zoo_run), str(tmp_path / "best"), "--trust-pickle", "--model", "best"]) == 2
    err = capsys.readouterr().err.strip()
    assert "overwrote the best model's normalisation" in err and "\n" not in err
    assert not (tmp_path / "best").exists()
    card = json.loads((out / "card.json").read_text())
    assert card["hyperparams"]["n_steps"] == 64 and card["env_id"] == ENV_ID
