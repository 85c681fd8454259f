"""Training refuses to corrupt its own records.

Each case reproduces a fault found in the earlier code: a resume from another configuration
relabelled the card; a rerun of a finished run overwrote its policy; a truncated newest
checkpoint blocked resume with a bare UnpicklingError; a stray ``ppo_old_512_steps.zip`` crashed
the checkpoint scan; ``policy_kwargs`` went through ``eval``. (A resume keeping the abandoned
branch's evaluations: ``tests/test_ppo.py::test_resume_continues_to_the_same_step_count``.)
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import shutil
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from ridegym.agents.ppo import RUNS_DIR, TrainConfig, default_run_dir, train  # noqa: E402

#: the runs' time line [env steps]: one unit is a rollout (4 envs x 16 steps) and the interval of
#: the held-out evaluations and of the checkpoints; a run goes to 4 units. These tests are about
#: the run's records, not its learning, so the unit is short and the control rate low (a held-out
#: evaluation costs one policy call per control step: 25 per 5 s episode at 5 Hz)
UNIT = 64
SMALL = dict(n_steps=UNIT // 4, batch_size=UNIT, n_epochs=1)
CONTROL_HZ = 5.0


def ckpt(k: int) -> str:
    """The name of the checkpoint folder written after ``k`` units."""
    return f"step_{k * UNIT:09d}"


class Stop(Exception):
    pass


def _config(out: Path, total: int = 4 * UNIT, **kw) -> TrainConfig:
    return TrainConfig(**dict(out_dir=str(out), total_timesteps=total, n_envs=4, control_hz=CONTROL_HZ,
                              eval_freq_steps=UNIT, n_eval_episodes=2, checkpoint_freq_steps=UNIT, progress_bar=False,
                              tensorboard=False, extra_hyperparams=SMALL) | kw)


def _stop_at(limit: int):
    def stop(steps: int, grip: float) -> None:
        if steps >= limit:
            raise Stop(steps)

    return stop


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory) -> Path:
    """A run stopped (by its evaluation hook) at 3 units: checkpoints at 1 and 2, evaluations to 3."""
    out = tmp_path_factory.mktemp("interrupted") / "run"
    seen: list[tuple[int, float]] = []

    def hook(steps: int, grip: float) -> None:
        seen.append((steps, grip))
        _stop_at(3 * UNIT)(steps, grip)

    with pytest.raises(Stop):
        train(_config(out), on_evaluation=hook)
    assert [s for s, _ in seen] == [UNIT, 2 * UNIT, 3 * UNIT] and all(g > 0 for _, g in seen)
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [ckpt(1), ckpt(2)]
    assert not (out / "card.json").exists()
    return out


def _copy(src: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(src, dst)
    return dst


def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_default_run_folder_is_per_configuration():
    a = default_run_dir(TrainConfig(damper_delay_s=0.003, seed=0))
    assert a.parent == RUNS_DIR and a.name.startswith("delay3ms_") and a.name.endswith("_100hz_seed0")
    names = {default_run_dir(TrainConfig(**kw)).name for kw in (
        {}, {"seed": 1}, {"damper_delay_s": 0.003}, {"control_hz": 200}, {"objective": "front"},
        {"delay_model": "other"})}
    assert len(names) == 6
    assert TrainConfig().run_dir() == default_run_dir(TrainConfig())


@pytest.mark.parametrize(("change", "message"), [
    ({"seed": 1}, "seed: 0 -> 1"),
    ({"damper_delay_s": 0.003}, "settings.damper_delay_s: 0.0 -> 0.003"),
    ({"n_envs": 2}, "n_envs: 4 -> 2"),
])
def test_resume_with_another_configuration_refuses(tmp_path: Path, interrupted: Path, change, message):
    run = _copy(interrupted, tmp_path)
    before = _digest(run)
    with pytest.raises(ValueError, match="another configuration") as info:
        train(_config(run, **change))
    assert message in str(info.value)
    assert str(info.value).split("(saved -> asked): ")[1].split(". Choose")[0] == message  # that one alone
    assert _digest(run) == before  # nothing relabelled


def test_finished_run_is_never_overwritten(tmp_path: Path, interrupted: Path):
    run = _copy(interrupted, tmp_path)
    card = train(_config(run))
    assert card["timesteps"] == 4 * UNIT and card["resumed_from_timesteps"] == 2 * UNIT
    assert card["skipped_checkpoints"] == []
    assert [e["timesteps"] for e in card["evaluations"]] == [UNIT, 2 * UNIT, 3 * UNIT, 4 * UNIT]
    before = _digest(run)
    for total in (4 * UNIT, 8 * UNIT):
        with pytest.raises(ValueError, match="finished run"):
            train(_config(run, total))
    assert _digest(run) == before


def test_truncated_newest_checkpoint_falls_back_naming_it(tmp_path: Path, interrupted: Path, capfd):
    run = _copy(interrupted, tmp_path)
    model = run / "checkpoints" / ckpt(2) / "model.pt"
    model.write_bytes(model.read_bytes()[:1000])
    card = train(_config(run))
    assert card["resumed_from_timesteps"] == UNIT and card["timesteps"] == 4 * UNIT
    assert len(card["skipped_checkpoints"]) == 1 and f"{ckpt(2)}/model.pt" in card["skipped_checkpoints"][0]
    assert f"skipped checkpoint {ckpt(2)}" in capfd.readouterr().err
    # the evaluations after unit 1 run again
    assert [e["timesteps"] for e in card["evaluations"]] == [UNIT, 2 * UNIT, 3 * UNIT, 4 * UNIT]


def test_stray_and_unknown_files_are_ignored_incomplete_ones_skipped(tmp_path: Path, interrupted: Path):
    run = _copy(interrupted, tmp_path)
    folder = run / "checkpoints"
    (folder / "ppo_old_512_steps.zip").write_bytes(b"PK\x03\x04 junk")
    (folder / "ppo_vecnormalize_999_steps.pkl").write_bytes(b"\x80junk")
    (folder / "notes.txt").write_text("hello")
    (folder / "step_12").mkdir()
    (folder / f".{ckpt(3)}.abc.tmp").mkdir()  # a writer killed before its rename
    (folder / ckpt(3)).mkdir()  # a folder with no manifest (not written by train)
    card = train(_config(run))
    assert card["resumed_from_timesteps"] == 2 * UNIT
    assert len(card["skipped_checkpoints"]) == 1 and ckpt(3) in card["skipped_checkpoints"][0]


class _Payload:
    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (os.makedirs, (self.path,))


def test_planted_pickle_in_a_checkpoint_is_not_run(tmp_path: Path, interrupted: Path):
    """A checkpoint whose model.pt is a pickle payload (hash updated to match) is read weights-only: refused."""
    import torch

    run = _copy(interrupted, tmp_path)
    marker = tmp_path / "pwned_ckpt"
    buf = io.BytesIO()
    torch.save({"policy": _Payload(marker)}, buf, _use_new_zipfile_serialization=True, pickle_module=pickle)
    folder = run / "checkpoints" / ckpt(2)
    (folder / "model.pt").write_bytes(buf.getvalue())
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["files"]["model.pt"] = hashlib.sha256(buf.getvalue()).hexdigest()
    (folder / "manifest.json").write_text(json.dumps(manifest))
    card = train(_config(run))
    assert not marker.exists()
    assert card["resumed_from_timesteps"] == UNIT and "cannot read the checkpoint" in card["skipped_checkpoints"][0]


def test_policy_kwargs_from_yaml_is_never_evaluated(tmp_path: Path):
    marker = tmp_path / "pwned_yaml"
    hp = tmp_path / "ppo.yml"
    hp.write_text("ridegym/Motorcycle5DOF-v0:\n  n_timesteps: 512\n  policy: MlpPolicy\n"
                  f"  policy_kwargs: \"dict(net_arch=__import__('os').makedirs('{marker}'))\"\n")
    out = tmp_path / "run"
    with pytest.raises(ValueError, match="is not data"):
        train(TrainConfig(out_dir=str(out), hyperparams_path=str(hp), progress_bar=False, tensorboard=False))
    assert not marker.exists() and not out.exists()


def test_train_command_reports_a_refusal(tmp_path: Path, capsys):
    from ridegym.agents.train_cli import main

    hp = tmp_path / "ppo.yml"
    hp.write_text("ridegym/Motorcycle5DOF-v0:\n  n_timesteps: 512\n  policy_kwargs: \"dict(a=open('x'))\"\n")
    assert main(["--out-dir", str(tmp_path / "run"), "--hyperparams-path", str(hp), "--no-progress-bar",
                 "--no-tensorboard"]) == 2
    assert "is not data" in capsys.readouterr().err


def test_checkpoint_of_another_shape_falls_back(tmp_path: Path, interrupted: Path, capfd):
    """Hashes that match on tensors of another shape (a checkpoint of another network, relisted):
    skipped like any bad checkpoint, before any tensor is loaded."""
    import torch

    run = _copy(interrupted, tmp_path)
    folder = run / "checkpoints" / ckpt(2)
    tensors = torch.load(folder / "model.pt", weights_only=True)
    name = next(k for k, v in tensors["policy"].items() if v.ndim == 2)
    tensors["policy"][name] = torch.zeros(tensors["policy"][name].shape[0] + 1, tensors["policy"][name].shape[1])
    buf = io.BytesIO()
    torch.save(tensors, buf)
    (folder / "model.pt").write_bytes(buf.getvalue())
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["files"]["model.pt"] = hashlib.sha256(buf.getvalue()).hexdigest()
    (folder / "manifest.json").write_text(json.dumps(manifest))
    card = train(_config(run))
    assert card["resumed_from_timesteps"] == UNIT and card["timesteps"] == 4 * UNIT
    assert len(card["skipped_checkpoints"]) == 1 and f"{name} is [" in card["skipped_checkpoints"][0]
    assert "does not fit this run" in capfd.readouterr().err


def test_a_bad_checkpoint_is_replaced_when_training_passes_its_step(tmp_path: Path, interrupted: Path):
    """A corrupt checkpoint folder of ridegym's own names (as an earlier version wrote them, with no
    list of its files) is replaced by the new checkpoint at that step; anything else there is refused."""
    run = _copy(interrupted, tmp_path)
    bad = run / "checkpoints" / ckpt(3)
    bad.mkdir()
    (bad / "model.pt").write_bytes(b"truncated")
    card = train(_config(run))
    assert card["resumed_from_timesteps"] == 2 * UNIT and ckpt(3) in card["skipped_checkpoints"][0]
    assert json.loads((bad / "manifest.json").read_text())["timesteps"] == 3 * UNIT
    run2 = _copy(interrupted, tmp_path / "second")
    (run2 / "checkpoints" / ckpt(3)).mkdir()
    (run2 / "checkpoints" / ckpt(3) / "notes.txt").write_text("keep")
    with pytest.raises(ValueError, match=rf"{ckpt(3)} holds notes\.txt"):
        train(_config(run2))
    assert (run2 / "checkpoints" / ckpt(3) / "notes.txt").read_text() == "keep"


def test_a_deeply_nested_checkpoint_manifest_falls_back(tmp_path: Path, interrupted: Path):
    """A manifest nested 100,000 deep raised a RecursionError out of the resume."""
    run = _copy(interrupted, tmp_path)
    (run / "checkpoints" / ckpt(2) / "manifest.json").write_text("[" * 100_000 + "]" * 100_000)
    card = train(_config(run))
    assert card["resumed_from_timesteps"] == UNIT and "nested deeper than" in card["skipped_checkpoints"][0]
