"""PPO that starts from a policy folder: the actor copied from it, the critic trained first.

:func:`ridegym.agents.ppo.finetune_config` makes the run's configuration from the folder.
A policy made by imitation (``mpc_distilled_*``, :mod:`ridegym.agents.distill`) has an actor and
no critic. Fine-tuning it with PPO (:func:`ridegym.agents.ppo.train` with ``init_from``) goes in
two phases, so that the first updates cannot undo what imitation learned:

1. the actor's tensors and the folder's observation normalisation are copied into the new PPO
   policy (:func:`initialise_from_folder`); the normalisation stays frozen for the whole run, so
   the actor keeps seeing its inputs scaled as it was trained on them;
2. for the first ``critic_warmup_steps`` only the critic learns (:class:`ActorFreeze` turns off
   the actor's gradients and the exploration noise's): the value estimates are fitted to the
   returns of the imitated policy before its first policy-gradient step;
3. then PPO updates both, with the learning rate, clip range and KL limit the run gives.

With the actor copied, the first evaluation (at step 0) is the folder's own policy: its
deterministic action is the actor's mean, which is what the folder's graph computes.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from ridegym.controllers.policy_format import PolicyFolder, read_policy_folder

__all__ = ["ACTOR_PREFIXES", "FINETUNE_HYPERPARAMS_PATH", "DEFAULT_CRITIC_WARMUP_STEPS", "FrozenStats",
           "actor_settings", "warmup_steps", "initialise_from_folder", "ActorFreeze"]

#: the tensors of an SB3 actor-critic policy that make the actor (the rest: the critic)
ACTOR_PREFIXES = ("mlp_extractor.policy_net.", "action_net.")

FINETUNE_HYPERPARAMS_PATH = Path(__file__).resolve().parent / "hyperparams" / "finetune.yml"

#: env steps of critic-only training before the actor moves (12 rollouts of 8 envs x 512 steps)
DEFAULT_CRITIC_WARMUP_STEPS = 49_152


def _with_weights(folder: str | Path) -> tuple[PolicyFolder, dict[str, np.ndarray]]:
    """The verified folder and its weights, refused when it has none to copy (a deployment copy)."""
    policy = read_policy_folder(folder)
    if policy.weights is None:
        raise ValueError(f"policy folder {folder} has no weights to start from (a deployment copy)")
    return policy, policy.weights


def actor_settings(folder: str | Path) -> dict[str, Any]:
    """What a PPO run needs to match the folder's actor: its env settings (observation, features,
    delay, rates), its hidden layers and its activation (ValueError naming the folder when it has
    no weights to copy)."""
    policy, _ = _with_weights(folder)
    hidden = list(policy.card["architecture"]["net_arch"]["pi"])
    return {"settings": dict(policy.card["settings"]), "hidden": hidden, "activation": policy.activation}


def warmup_steps(critic_warmup_steps: int | None) -> int:
    """The critic's warm-up of a fine-tuning run (None: :data:`DEFAULT_CRITIC_WARMUP_STEPS`)."""
    return DEFAULT_CRITIC_WARMUP_STEPS if critic_warmup_steps is None else int(critic_warmup_steps)


@cache
def _frozen_stats_class() -> type:
    """:class:`FrozenStats`'s class, made on first use (SB3 imported then, not with this module)."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    class FrozenRunningMeanStd(RunningMeanStd):
        """A VecNormalize observation statistic that never updates (the folder's mean and variance)."""

        def update(self, arr: np.ndarray) -> None:  # noqa: ARG002 - VecNormalize's interface; nothing moves
            return None

        def combine(self, other: Any) -> None:  # noqa: ARG002 - as update
            return None

    return FrozenRunningMeanStd


def FrozenStats(mean: np.ndarray, var: np.ndarray, count: float) -> Any:  # noqa: N802 - a class, made on use
    """A VecNormalize observation statistic (SB3's ``RunningMeanStd``) that never updates."""
    stats = _frozen_stats_class()(shape=np.shape(mean))
    stats.mean = np.asarray(mean, dtype=np.float64).copy()
    stats.var = np.asarray(var, dtype=np.float64).copy()
    stats.count = float(count)
    return stats


def initialise_from_folder(model: Any, venv: Any, folder: str | Path) -> dict[str, Any]:
    """Copy the folder's actor into ``model.policy`` and freeze ``venv``'s observation
    normalisation at the folder's; returns what was copied (for the card).

    :raises ValueError: naming the folder when its actor's shapes or its observation width differ
        from the model's, or its normalisation is not the VecNormalize kind.
    """
    policy, weights = _with_weights(folder)
    state = model.policy.state_dict()
    actor = {k: v for k, v in weights.items() if k.startswith(ACTOR_PREFIXES)}
    missing = sorted(k for k in state if k.startswith(ACTOR_PREFIXES) and k not in actor)
    wrong = sorted(k for k, v in actor.items() if k not in state or tuple(state[k].shape) != tuple(v.shape))
    if missing or wrong:
        raise ValueError(f"policy folder {folder}: its actor does not fit the PPO policy "
                         f"(missing {missing[:3]}, other shape or unknown {wrong[:3]})")
    norm = policy.normalisation
    if not norm.get("norm_obs", False):
        raise ValueError(f"policy folder {folder}: its observations are not normalised; ridegym starts only "
                         "from a VecNormalize-normalised actor")
    mean = np.asarray(norm["obs_mean"], dtype=np.float64)
    var = np.asarray(norm["obs_var"], dtype=np.float64)
    if mean.shape != venv.observation_space.shape:
        raise ValueError(f"policy folder {folder}: observation width {mean.shape} against the env's "
                         f"{venv.observation_space.shape}")
    for key in ("clip_obs", "epsilon"):
        if key in norm and float(norm[key]) != float(getattr(venv, key)):
            raise ValueError(f"policy folder {folder}: normalisation {key} {norm[key]} against the run's "
                             f"{getattr(venv, key)}")
    # every check passed: only now is anything changed
    import torch

    with torch.no_grad():
        for name, value in actor.items():
            state[name].copy_(torch.as_tensor(np.asarray(value, dtype=np.float32)))
    venv.obs_rms = FrozenStats(mean, var, float(norm.get("obs_count", 1.0)))
    return {"policy": str(Path(folder)), "card_algo": policy.card.get("algo", ""),
            "tensors": sorted(actor), "normalisation": "the folder's, frozen"}


def _actor_parameters(model: Any) -> list[Any]:
    params = [p for name, p in model.policy.named_parameters() if name.startswith(ACTOR_PREFIXES)]
    if getattr(model.policy, "log_std", None) is not None:
        params.append(model.policy.log_std)
    return params


class ActorFreeze:
    """Turns the actor's (and the exploration noise's) gradients off until ``until_steps``.

    Call :meth:`apply` before each rollout; returns whether the actor is frozen for it.
    """

    def __init__(self, until_steps: int) -> None:
        if until_steps < 0:
            raise ValueError(f"critic_warmup_steps must be >= 0, got {until_steps}")
        self.until_steps = int(until_steps)

    def apply(self, model: Any) -> bool:
        frozen = model.num_timesteps < self.until_steps
        for p in _actor_parameters(model):
            p.requires_grad_(not frozen)
            if frozen:
                p.grad = None
        return frozen
