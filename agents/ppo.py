"""PPO (stable-baselines3) on the native vector env: training, resuming, and the controller.

A trained policy lives in a folder::

    policy.zip         the SB3 model
    vecnormalize.pkl   observation / reward normalisation statistics
    card.json          settings, command, seed, steps, wall time, evaluation scores

:class:`PPOController` loads such a folder and implements the controller interface, so a
policy runs in ``ridegym.simulate`` and the benchmark like any other controller.
Hyperparameters come from ``agents/hyperparams/ppo.yml``, the file RL Zoo reads too.
"""

from __future__ import annotations

import json
import pickle
import re
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from ridegym import ENV_ID
from ridegym.actions import DampingRange, action_to_damping
from ridegym.episodes import EnvSettings
from ridegym.evaluation import evaluate_batch
from ridegym.files import atomic_write_bytes
from ridegym.scenarios import Scenario, TrainingSampler

__all__ = ["TrainConfig", "train", "PPOController", "load_hyperparams", "HYPERPARAMS_PATH", "atomic_write_bytes"]

HYPERPARAMS_PATH = Path(__file__).resolve().parent / "hyperparams" / "ppo.yml"
ZOO_ONLY_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_wrapper", "callback", "frame_stack")


def load_hyperparams(path: Path = HYPERPARAMS_PATH, env_id: str = ENV_ID) -> dict[str, Any]:
    """The RL Zoo YAML entry for ``env_id`` (zoo keys kept; see :data:`ZOO_ONLY_KEYS`)."""
    import yaml

    with open(path) as f:
        data = yaml.safe_load(f)
    if env_id not in data:
        raise ValueError(f"{path} has no entry for {env_id!r}")
    return dict(data[env_id])


def _ppo_kwargs(hp: dict[str, Any]) -> dict[str, Any]:
    """Zoo entry -> PPO keyword arguments (schedules like 'lin_3e-4' resolved)."""
    out = {}
    for key, value in hp.items():
        if key in ZOO_ONLY_KEYS:
            continue
        if isinstance(value, str) and value.startswith("lin_"):
            start = float(value[4:])
            value = (lambda s: (lambda progress: progress * s))(start)
        if key == "policy_kwargs" and isinstance(value, str):
            import torch  # noqa: F401  (the zoo writes e.g. "dict(activation_fn=nn.Tanh, ...)")
            from torch import nn

            value = eval(value, {"dict": dict, "nn": nn})  # the zoo's own convention for this field
        out[key] = value
    return out


@dataclass
class TrainConfig:
    """Everything a training run depends on (saved in the policy card)."""

    out_dir: str = "runs/ppo"
    seed: int = 0
    total_timesteps: int | None = None  # default: the YAML's n_timesteps
    n_envs: int | None = None  # default: the YAML's n_envs
    damper_delay_s: float = 0.0
    control_hz: float = 100
    physics_hz: float = 10_000
    objective: str = "average"
    scenario: str = "training"
    delay_model: str = "command"
    eval_freq_steps: int = 50_000
    n_eval_episodes: int = 16
    checkpoint_freq_steps: int = 50_000
    progress_bar: bool = True
    tensorboard: bool = True
    hyperparams_path: str = str(HYPERPARAMS_PATH)
    extra_hyperparams: dict[str, Any] = field(default_factory=dict)

    def env_settings(self) -> dict[str, Any]:
        settings = dict(scenario=self.scenario, damper_delay_s=self.damper_delay_s, control_hz=self.control_hz,
                        physics_hz=self.physics_hz, objective=self.objective, delay_model=self.delay_model)
        if self.delay_model == "command" and "delay_model" not in EnvSettings.__dataclass_fields__:
            del settings["delay_model"]  # an env without delay models has the command delay only
        return settings


EVAL_SEED = 20_131_001  # held-out evaluation scenarios are drawn with this seed


def held_out_scenarios(n: int, seed: int = EVAL_SEED) -> list[Scenario]:
    """``n`` fixed scenarios from the held-out split of the training sampler."""
    rng = np.random.default_rng(seed)
    sampler = TrainingSampler(split="held_out")
    return [sampler.sample(rng).replace(name=f"held_out_{i}") for i in range(n)]


class GripEvalCallback(BaseCallback):
    """Every ``eval_freq_steps``, run the deterministic policy on fixed held-out scenarios.

    Logs the mean average grip index (``eval/average_grip_index``) and return; keeps a
    history; records the wall time at which each baseline's score is first passed.
    """

    def __init__(self, scenarios: list[Scenario], settings: EnvSettings, eval_freq_steps: int, path: Path,
                 baselines: dict[str, float], on_evaluation: Callable[[int, float], None] | None = None) -> None:
        super().__init__(verbose=0)
        self.on_evaluation = on_evaluation
        self.scenarios = scenarios
        self.settings = settings
        self.eval_freq_steps = int(eval_freq_steps)
        self.path = Path(path)
        self.baselines = dict(baselines)
        self.history: list[dict[str, float]] = []
        self.passed: dict[str, float] = {}
        self._next = 0
        self._t0 = time.perf_counter()
        if self.path.exists():  # resumed run: keep what was measured before
            saved = json.loads(self.path.read_text())
            self.history, self.passed = saved["history"], saved["passed"]

    def _on_training_start(self) -> None:
        self._next = self.num_timesteps + self.eval_freq_steps
        self._wall_offset = self.history[-1]["wall_time_s"] if self.history else 0.0
        self._t0 = time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.eval_freq_steps
            self.evaluate()
        return True

    def _on_training_end(self) -> None:
        if not self.history or self.history[-1]["timesteps"] != self.num_timesteps:
            self.evaluate()

    def evaluate(self) -> dict[str, float]:
        venv = self.model.get_env()
        policy = self.model.policy

        def act(obs: np.ndarray) -> np.ndarray:
            actions, _ = policy.predict(venv.normalize_obs(obs), deterministic=True)
            return actions

        results = evaluate_batch(act, self.scenarios, self.settings)
        grip = float(np.mean([r["average_grip_index"] for r in results]))
        wall = self._wall_offset + time.perf_counter() - self._t0
        entry = {"timesteps": int(self.num_timesteps), "wall_time_s": round(wall, 1), "average_grip_index": grip,
                 "mean_return": float(np.mean([r["return"] for r in results])),
                 "failures": int(sum(bool(r["failure"]) for r in results))}
        self.history.append(entry)
        for name, score in self.baselines.items():
            if name not in self.passed and grip > score:
                self.passed[name] = entry["wall_time_s"]
        self.logger.record("eval/average_grip_index", grip)
        self.logger.record("eval/mean_return", entry["mean_return"])
        atomic_write_bytes(self.path, json.dumps({"history": self.history, "passed": self.passed}).encode())
        if self.on_evaluation is not None:  # may raise (e.g. optuna.TrialPruned) to stop training
            self.on_evaluation(entry["timesteps"], grip)
        return entry


def _latest_checkpoint(ckpt_dir: Path) -> tuple[Path, Path] | None:
    best = None
    for zip_path in ckpt_dir.glob("ppo_*_steps.zip"):
        m = re.match(r"ppo_(\d+)_steps\.zip", zip_path.name)
        stats = ckpt_dir / f"ppo_vecnormalize_{m.group(1)}_steps.pkl"
        if m and stats.exists() and (best is None or int(m.group(1)) > best[0]):
            best = (int(m.group(1)), zip_path, stats)
    return None if best is None else (best[1], best[2])


def train(config: TrainConfig, baselines: dict[str, float] | None = None,
          on_evaluation: Callable[[int, float], None] | None = None) -> dict[str, Any]:
    """Train (or resume) PPO; write the policy folder to ``config.out_dir``; return the card.

    ``baselines`` maps a name to a baseline's mean average grip index on the held-out
    evaluation scenarios; the card records the wall time at which PPO first passed each.
    ``on_evaluation(timesteps, average_grip_index)`` is called after each held-out evaluation;
    an exception it raises (e.g. ``optuna.TrialPruned``) stops training and propagates.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from .sb3_adapter import make_sb3_vec_env

    torch.set_num_threads(1)
    hp = load_hyperparams(Path(config.hyperparams_path)) | config.extra_hyperparams
    total = int(config.total_timesteps or float(hp["n_timesteps"]))
    n_envs = int(config.n_envs or hp.get("n_envs", 8))
    out = Path(config.out_dir)
    ckpt_dir = out / "checkpoints"
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    settings = config.env_settings()

    venv = make_sb3_vec_env(n_envs, seed=config.seed, **settings)
    resume = _latest_checkpoint(ckpt_dir)
    if resume is not None:
        zip_path, stats_path = resume
        venv = VecNormalize.load(str(stats_path), venv)
        model = PPO.load(str(zip_path), env=venv, device="cpu")
    else:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=float(hp.get("gamma", 0.99)))
        model = PPO(
            hp.get("policy", "MlpPolicy"), venv, seed=config.seed, device="cpu", verbose=0,
            tensorboard_log=str(out / "tb") if config.tensorboard else None, **_ppo_kwargs(hp),
        )
    per_env = max(1, config.checkpoint_freq_steps // n_envs)
    checkpoint = CheckpointCallback(per_env, str(ckpt_dir), name_prefix="ppo", save_vecnormalize=True)
    evaluation = GripEvalCallback(
        held_out_scenarios(config.n_eval_episodes), EnvSettings(**settings), config.eval_freq_steps,
        out / "eval.json", baselines=baselines or {}, on_evaluation=on_evaluation,
    )
    remaining = max(0, total - model.num_timesteps)
    if remaining > 0:
        model.learn(remaining, callback=CallbackList([checkpoint, evaluation]), progress_bar=config.progress_bar,
                    reset_num_timesteps=resume is None, tb_log_name="ppo")
    wall = evaluation.history[-1]["wall_time_s"] if evaluation.history else 0.0

    # final artefacts, each written whole
    with tempfile.TemporaryDirectory(dir=out) as tmp:
        model.save(Path(tmp) / "policy.zip")
        atomic_write_bytes(out / "policy.zip", (Path(tmp) / "policy.zip").read_bytes())
    atomic_write_bytes(out / "vecnormalize.pkl", pickle.dumps(_stats(venv)))
    evals = evaluation.history
    card = {
        "algo": "PPO",
        "git_commit": _git_commit(),
        "env_id": ENV_ID,
        "settings": settings,
        "damping_range": asdict(DampingRange()),
        "seed": config.seed,
        "timesteps": int(model.num_timesteps),
        "n_envs": n_envs,
        "wall_time_s": round(wall, 1),
        "hyperparams": {k: v for k, v in hp.items()},
        "evaluations": evals,
        "passed_baselines_at_wall_s": evaluation.passed,
        "command": f"python scripts/train.py --out-dir {config.out_dir} --seed {config.seed} "
                   f"--damper-delay-s {config.damper_delay_s} --control-hz {config.control_hz} "
                   f"--total-timesteps {total}",
    }
    atomic_write_bytes(out / "card.json", json.dumps(card, indent=2, default=str).encode())
    venv.close()
    return card


def _git_commit() -> str:
    """The checkout's commit, or "" outside a git checkout (provenance only)."""
    import subprocess

    try:
        done = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent, capture_output=True,
                              text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return ""
    return done.stdout.strip() if done.returncode == 0 else ""


def _stats(venv) -> dict[str, Any]:
    """The normalisation statistics a controller needs (plain arrays, no SB3 objects)."""
    return {
        "obs_mean": np.asarray(venv.obs_rms.mean, dtype=np.float64),
        "obs_var": np.asarray(venv.obs_rms.var, dtype=np.float64),
        "clip_obs": float(venv.clip_obs),
        "epsilon": float(venv.epsilon),
    }


class PPOController:
    """A trained policy as a damping controller (``reset`` / ``act`` -> N s/m).

    Use :meth:`load` on a policy folder. The observation is normalised with the saved
    statistics, the deterministic action is mapped to damping with the card's range.
    """

    def __init__(self, policy, stats: dict[str, Any], card: dict[str, Any]) -> None:
        self.policy = policy
        self.card = card
        self.obs_mean = stats["obs_mean"]
        self.obs_std = np.sqrt(stats["obs_var"] + stats["epsilon"])
        self.clip_obs = stats["clip_obs"]
        self.damping_range = DampingRange(**card["damping_range"])
        self.settings = card["settings"]

    @classmethod
    def load(cls, path: str | Path) -> PPOController:
        """Load a policy folder; a missing or corrupt file raises ValueError naming it."""
        import torch
        from stable_baselines3 import PPO

        torch.set_num_threads(1)
        folder = Path(path)
        files = {name: folder / name for name in ("policy.zip", "vecnormalize.pkl", "card.json")}
        for name, f in files.items():
            if not f.is_file():
                raise ValueError(f"policy folder {folder} has no {name}")
        try:
            card = json.loads(files["card.json"].read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{files['card.json']} is not valid JSON: {exc}") from exc
        try:
            with open(files["vecnormalize.pkl"], "rb") as f:
                stats = pickle.load(f)
            if not {"obs_mean", "obs_var", "clip_obs", "epsilon"} <= set(stats):
                raise ValueError("missing keys")
        except Exception as exc:
            raise ValueError(f"{files['vecnormalize.pkl']} is corrupt: {exc}") from exc
        if not (isinstance(card, dict) and isinstance(card.get("settings"), dict)
                and isinstance(card.get("damping_range"), dict)):
            raise ValueError(f"{files['card.json']} must be an object with 'settings' and 'damping_range' entries")
        try:
            damping_range = DampingRange(**card["damping_range"])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{files['card.json']} has an invalid damping_range: {exc}") from exc
        try:
            model = PPO.load(str(files["policy.zip"]), device="cpu")
        except Exception as exc:
            raise ValueError(f"{files['policy.zip']} is corrupt: {exc}") from exc
        shape = model.policy.observation_space.shape
        for key in ("obs_mean", "obs_var"):
            if np.shape(stats[key]) != shape:
                raise ValueError(f"{files['vecnormalize.pkl']}: {key} has shape {np.shape(stats[key])}, "
                                 f"the policy observes {shape}")
        del damping_range
        return cls(model.policy, stats, card)

    def reset(self) -> None:
        """Stateless policy: nothing to reset."""

    def normalise(self, observation: np.ndarray) -> np.ndarray:
        z = (np.asarray(observation, dtype=np.float64) - self.obs_mean) / self.obs_std
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def action(self, observation: np.ndarray) -> np.ndarray:
        """The env action in [-1, 1] for ``observation``."""
        act, _ = self.policy.predict(self.normalise(observation), deterministic=True)
        return np.clip(np.asarray(act, dtype=np.float64), -1.0, 1.0)

    def act(self, observation: np.ndarray) -> np.ndarray:
        return action_to_damping(self.action(observation), self.damping_range)

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """Damping (N, 4) [N s/m] for observations (N, d), one policy call."""
        act, _ = self.policy.predict(self.normalise(observations), deterministic=True)
        return action_to_damping(np.clip(np.asarray(act, dtype=np.float64), -1.0, 1.0), self.damping_range)
