"""The learners ``ridegym train`` runs, and what each one's run and checkpoint hold.

========  ==================  ===========  ===================  ===================================
name      package             kind         hyperparameters      deterministic action (the graph)
========  ==================  ===========  ===================  ===================================
PPO       stable-baselines3   on-policy    hyperparams/ppo.yml  the Gaussian's mean, clipped to [-1, 1]
SAC       stable-baselines3   off-policy   hyperparams/sac.yml  tanh of the squashed Gaussian's mean
TD3       stable-baselines3   off-policy   hyperparams/td3.yml  the actor's tanh output
TQC       sb3-contrib         off-policy   hyperparams/tqc.yml  tanh of the squashed Gaussian's mean
========  ==================  ===========  ===================  ===================================

Each YAML is in RL Zoo's format under the env id, so ``python -m rl_zoo3.train --algo sac`` reads
the same entry. An off-policy run's checkpoint also holds its replay buffer (plain arrays in a
safetensors file, never a pickle), so a resumed run learns from the transitions it had.

RecurrentPPO (sb3-contrib) is not among them: on this project's 2-core machine it collected and
learned 39-53 environment steps per second on the clone's observation (PPO's settings, an LSTM of
64 units), 0.024-0.031 of PPO's rate in the same run (``scripts/bench_learners.py``, two runs,
docs/LEARNING.md), so one seed of 1M steps would take 5-7 h; and the policy folder's graph is
feed-forward. The
observation's history and preview give a feed-forward policy its memory.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ridegym.controllers.policy_format import ACTIVATIONS, parse_policy_kwargs

__all__ = ["Algorithm", "ALGORITHMS", "HYPERPARAMS_DIR", "ZOO_ONLY_KEYS", "algorithm", "policy_kwargs", "model_kwargs",
           "REPLAY_FIELDS", "has_replay", "replay_arrays", "check_replay", "restore_replay", "state_names"]

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
#: RL Zoo's keys that are not the algorithm's keyword arguments (RL Zoo reads them itself)
ZOO_ONLY_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_wrapper", "callback", "frame_stack",
                 "env_kwargs", "noise_type", "noise_std")
#: the replay buffer's arrays a checkpoint keeps (SB3's ReplayBuffer, without optimize_memory_usage)
REPLAY_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


@dataclass(frozen=True)
class Algorithm:
    """One learner: its class's name and package, whether it learns off-policy, and SB3's default
    activation of its ``MlpPolicy`` (what a card records when the YAML names none)."""

    name: str
    package: str
    off_policy: bool
    default_activation: str

    @property
    def hyperparams_path(self) -> Path:
        """``agents/hyperparams/<name>.yml``, RL Zoo's file name for the algorithm."""
        return HYPERPARAMS_DIR / f"{self.name.lower()}.yml"

    def load_class(self) -> type:
        """The algorithm's class (its package imported now)."""
        return getattr(importlib.import_module(self.package), self.name)


ALGORITHMS: dict[str, Algorithm] = {
    "PPO": Algorithm("PPO", "stable_baselines3", False, "Tanh"),
    "SAC": Algorithm("SAC", "stable_baselines3", True, "ReLU"),
    "TD3": Algorithm("TD3", "stable_baselines3", True, "ReLU"),
    "TQC": Algorithm("TQC", "sb3_contrib", True, "ReLU"),
}


def algorithm(name: str) -> Algorithm:
    """The learner called ``name`` (any case).

    :raises ValueError: naming the field ``algo`` and the learners there are.
    """
    found = ALGORITHMS.get(str(name).upper())
    if found is None:
        raise ValueError(f"algo must be one of {sorted(ALGORITHMS)}, got {name!r}")
    return found


def policy_kwargs(hp: Mapping[str, Any], default_activation: str = "Tanh") -> dict[str, Any]:
    """The YAML's ``policy_kwargs`` as data (string parsed, never evaluated); activation as a name
    (``default_activation`` when the YAML names none: SB3's default for the algorithm's MlpPolicy)."""
    value = hp.get("policy_kwargs", {})
    kwargs = parse_policy_kwargs(value) if isinstance(value, str) else dict(value or {})
    kwargs.setdefault("activation_fn", default_activation)
    if kwargs["activation_fn"] not in ACTIVATIONS:
        raise ValueError(f"policy_kwargs activation_fn must be one of {sorted(ACTIVATIONS)}, got {kwargs['activation_fn']!r}")
    return kwargs


def model_kwargs(hp: Mapping[str, Any], algo: Algorithm, parsed_policy_kwargs: dict[str, Any] | None = None
                 ) -> dict[str, Any]:
    """An RL Zoo entry as the algorithm's keyword arguments: linear schedules (``lin_3e-4``) as
    functions, ``train_freq`` lists as tuples, ``noise_type: normal`` with ``noise_std`` as SB3's
    Gaussian action noise, ``policy_kwargs`` as :func:`policy_kwargs` parses them (or as given,
    ``parsed_policy_kwargs``), the activation a torch class here."""
    from torch import nn

    out: dict[str, Any] = {}
    for key, value in hp.items():
        if key in ZOO_ONLY_KEYS:
            continue
        if isinstance(value, str) and value.startswith("lin_"):
            start = float(value[4:])
            value = (lambda s: (lambda progress: progress * s))(start)
        if key == "train_freq" and isinstance(value, list):
            value = (int(value[0]), str(value[1]))
        out[key] = value
    if "policy_kwargs" in hp:
        parsed = policy_kwargs(hp, algo.default_activation) if parsed_policy_kwargs is None else parsed_policy_kwargs
        kwargs = dict(parsed)
        kwargs["activation_fn"] = getattr(nn, kwargs["activation_fn"])  # a name of the fixed table
        out["policy_kwargs"] = kwargs
    noise = hp.get("noise_type")
    if noise is not None:
        if not algo.off_policy or noise != "normal":
            raise ValueError(f"noise_type {noise!r}: only 'normal' action noise, for the off-policy learners")
        from stable_baselines3.common.noise import NormalActionNoise

        sigma = float(hp.get("noise_std", 0.1))
        if not sigma > 0:
            raise ValueError(f"noise_std must be > 0, got {sigma!r}")
        out["action_noise"] = NormalActionNoise(mean=np.zeros(4), sigma=sigma * np.ones(4))
    return out


def state_names(model) -> tuple[list[str], list[str]]:
    """(state dicts, tensors) a checkpoint saves: SB3's own list for the algorithm (the policy,
    each optimiser, and for SAC / TQC the entropy coefficient)."""
    return model._get_torch_save_params()


def has_replay(model) -> bool:
    """Whether ``model`` learns from a replay buffer (an off-policy learner)."""
    return getattr(model, "replay_buffer", None) is not None


def replay_arrays(model) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The replay buffer's filled rows as arrays, and its position (``pos``, ``full``)."""
    buffer = model.replay_buffer
    rows = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {name: np.ascontiguousarray(getattr(buffer, name)[:rows]) for name in REPLAY_FIELDS}
    return arrays, {"pos": int(buffer.pos), "full": bool(buffer.full), "rows": int(rows)}


def check_replay(model, arrays: Mapping[str, np.ndarray], position: Mapping[str, Any]) -> None:
    """Refuse replay rows that do not fit ``model``'s buffer (another size, layout or position).

    :raises ValueError: naming the first array or figure that does not fit.
    """
    buffer = model.replay_buffer
    rows, pos, full = int(position["rows"]), int(position["pos"]), bool(position["full"])
    if rows != (buffer.buffer_size if full else pos) or not 0 <= pos < buffer.buffer_size:
        raise ValueError(f"the replay rows ({rows}, position {pos}) do not fit a buffer of {buffer.buffer_size}")
    for name in REPLAY_FIELDS:
        target = getattr(buffer, name)
        if name not in arrays:
            raise ValueError(f"the replay buffer has no {name}")
        data = arrays[name]
        if tuple(data.shape) != (rows, *target.shape[1:]) or data.dtype != target.dtype:
            raise ValueError(f"replay {name} is {data.dtype}{list(data.shape)}, the buffer takes "
                             f"{target.dtype}{[rows, *target.shape[1:]]}")


def restore_replay(model, arrays: Mapping[str, np.ndarray], position: Mapping[str, Any]) -> None:
    """Put a checkpoint's replay rows back into ``model``'s buffer (:func:`check_replay` first)."""
    check_replay(model, arrays, position)
    buffer = model.replay_buffer
    rows = int(position["rows"])
    for name in REPLAY_FIELDS:
        getattr(buffer, name)[:rows] = arrays[name]
    buffer.pos, buffer.full = int(position["pos"]), bool(position["full"])
