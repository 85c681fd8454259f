"""ridegym tune: workers sharing one journal, resuming a study, dead workers' trials, the YAML.

Two ``python -m ridegym.agents.tune`` processes run at once on one journal file with tiny trials
(512 timesteps, 2 envs, 2 held-out scenarios); then a third run resumes the study to a higher
trial count. The best trial's file must read back through ``ridegym.agents.ppo.load_hyperparams``
with the keys of the shipped ``ppo.yml``.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

optuna = pytest.importorskip("optuna")

from ridegym.agents.ppo import HYPERPARAMS_PATH, load_hyperparams  # noqa: E402
from ridegym.agents.tune import hyperparams_yaml, mark_dead_trials, open_storage, sample_ppo_params  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TINY = ["--total-timesteps", "512", "--n-envs", "2", "--n-eval-episodes", "2", "--eval-freq-steps", "256"]


def _tune(journal: Path, out: Path, n_trials: int) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
               OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "ridegym.agents.tune", "--study-name", "shared", "--storage", str(journal),
           "--out-dir", str(out), "--n-trials", str(n_trials), *TINY]
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _study(journal: Path):
    return optuna.load_study(study_name="shared", storage=open_storage(str(journal), "shared"))


@pytest.fixture(scope="module")
def shared(tmp_path_factory):
    """Two workers at once on one fresh journal, 4 trials between them."""
    tmp = tmp_path_factory.mktemp("tune")
    journal, out = tmp / "shared.journal", tmp / "out"
    workers = [_tune(journal, out, 4) for _ in range(2)]
    logs = [w.communicate(timeout=300)[0] for w in workers]
    return journal, out, [w.returncode for w in workers], logs


@pytest.mark.heavy  # tuning workers training on one journal: pytest -m heavy
def test_two_workers_on_one_journal_complete_their_trials(shared):
    journal, out, codes, logs = shared
    assert codes == [0, 0], logs
    trials = _study(journal).trials
    states = {t.state for t in trials}
    assert states <= {optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED}, logs
    assert 4 <= len(trials) <= 5  # each worker checks the count before it starts a trial
    assert sorted(t.number for t in trials) == list(range(len(trials)))
    assert all(t.user_attrs["worker"].startswith(socket.gethostname() + ":") for t in trials)


@pytest.mark.heavy  # tuning workers training on one journal: pytest -m heavy
def test_a_resumed_study_continues_its_trial_count(shared):
    journal, out, _, _ = shared
    worker = _tune(journal, out, 6)
    log = worker.communicate(timeout=300)[0]
    assert worker.returncode == 0, log
    trials = _study(journal).trials
    assert len(trials) == 6 and sorted(t.number for t in trials) == list(range(6))
    best = load_hyperparams(out / "best_hyperparams.yml")
    assert set(best) == set(load_hyperparams(HYPERPARAMS_PATH)) | {"env_kwargs"}  # the settings the trials trained at
    assert best["n_envs"] == 2 and best["batch_size"] <= best["n_steps"] * 2
    summary = (out / "summary.md").read_text()
    assert summary.count("| complete |") + summary.count("| pruned |") == 6
    for name in ("optimisation_history.png", "param_importances.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"


def test_a_dead_workers_running_trial_is_failed(tmp_path):
    study = optuna.create_study(study_name="shared", storage=open_storage(str(tmp_path / "j.journal"), "shared"))
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    dead, alive, elsewhere = study.ask(), study.ask(), study.ask()
    dead.set_user_attr("worker", f"{socket.gethostname()}:{gone.pid}")
    alive.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
    elsewhere.set_user_attr("worker", "another-host:1")
    assert mark_dead_trials(study) == [dead.number]
    assert mark_dead_trials(study, stale_after_s=0.0) == [alive.number, elsewhere.number]
    assert {t.state for t in study.trials} == {optuna.trial.TrialState.FAIL}


def test_sampled_settings_fit_the_rollout_and_round_trip_through_yaml():
    study = optuna.create_study()
    base = load_hyperparams(HYPERPARAMS_PATH)
    for _ in range(20):
        hp = sample_ppo_params(study.ask(), n_envs=1)
        assert 1 < hp["batch_size"] <= hp["n_steps"] and hp["n_steps"] % hp["batch_size"] == 0
        text = hyperparams_yaml(base, hp, ["a header"])
        assert yaml.safe_load(text)["ridegym/Motorcycle5DOF-v0"] == base | hp


@pytest.mark.parametrize(("storage", "shown"), [
    ("nosuchdb://user:secret@host/db", "nosuchdb://user:***@host/db"),  # unknown database, password masked
    ("://", "://"),  # not a URL
    ("sqlite:////no/such/folder/study.db", "sqlite:////no/such/folder/study.db"),  # cannot be opened
])
@pytest.mark.filterwarnings("ignore:Argument ``heartbeat_interval`` is an experimental feature")
def test_a_bad_storage_url_is_one_line_naming_it(storage, shown):
    with pytest.raises(ValueError, match=f"^--storage {re.escape(shown)}: cannot open it") as info:
        open_storage(storage, "s")
    assert "\n" not in str(info.value) and "secret" not in str(info.value)


def test_a_journal_storage_that_is_a_folder_or_under_a_file(tmp_path):
    with pytest.raises(ValueError, match="is a folder, not a journal file"):
        open_storage(str(tmp_path), "s")
    (tmp_path / "a_file").write_text("")
    with pytest.raises(ValueError, match="a_file/s.journal: cannot open the journal file"):
        open_storage(str(tmp_path / "a_file" / "s.journal"), "s")
