"""How many environment steps per second each learner collects and learns from, on this machine.

    PYTHONPATH=$PWD .venv/bin/python scripts/bench_learners.py [--steps 8192] [--repeats 2]

Each learner is built as ``ridegym train`` builds it (its YAML in agents/hyperparams/, the native
vector env under VecNormalize, one torch thread) on the clone's observation (sensors, 3 past
samples, the wheelbase preview) at 0 ms, plus RecurrentPPO (sb3-contrib), which ``ridegym train``
does not run: PPO's YAML settings with ``MlpLstmPolicy`` and an LSTM of ``--lstm-hidden`` units.
An off-policy learner first fills ``learning_starts`` steps untimed. The rate is the best of
``--repeats`` timed windows of ``--steps`` steps, each a ``learn`` call on the same model, and the
ratio is against PPO measured in the same run: the machines are shared, so read the ratios.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

os.environ.setdefault("OMP_NUM_THREADS", "1")

from ridegym.core.field_flags import parse_into  # noqa: E402

SETTINGS = {"observation": "sensors", "observation_history": 3, "wheelbase_preview": True}


@dataclass
class Args:
    learners: str = "PPO,SAC,TD3,TQC,RecurrentPPO"
    """comma-separated learners (RecurrentPPO: sb3-contrib's, on PPO's settings)"""
    steps: int = 8192
    """environment steps of each timed window (PPO: 2 rollouts of 8 envs x 512 steps)"""
    repeats: int = 2
    """timed windows per learner; the best is printed"""
    learning_starts: int = 2000
    """an off-policy learner's untimed first steps (its updates start after them)"""
    lstm_hidden: int = 64
    """RecurrentPPO's LSTM units"""


def _model(name: str, args: Args):
    import torch
    from ridegym.agents.algorithms import algorithm, model_kwargs
    from ridegym.agents.ppo import load_hyperparams
    from ridegym.agents.sb3_adapter import make_sb3_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    recurrent = name.lower() == "recurrentppo"
    algo = algorithm("PPO" if recurrent else name)
    hp = load_hyperparams(algo.hyperparams_path)
    if algo.off_policy:
        hp = hp | {"learning_starts": args.learning_starts}
    venv = VecNormalize(make_sb3_vec_env(int(hp.get("n_envs", 8)), seed=0, **SETTINGS), gamma=float(hp["gamma"]))
    kwargs = model_kwargs(hp, algo)  # as ridegym train makes them
    if recurrent:
        from sb3_contrib import RecurrentPPO

        kwargs["policy_kwargs"] = kwargs["policy_kwargs"] | {"lstm_hidden_size": args.lstm_hidden}
        kwargs["policy_kwargs"].pop("log_std_init", None)
        return RecurrentPPO("MlpLstmPolicy", venv, seed=0, device="cpu", **kwargs), hp
    return algo.load_class()("MlpPolicy", venv, seed=0, device="cpu", **kwargs), hp


def rate(name: str, args: Args) -> float:
    """Best environment steps per second over the timed windows."""
    model, hp = _model(name, args)
    if "learning_starts" in hp:
        model.learn(int(hp["learning_starts"]), reset_num_timesteps=False)
    best = 0.0
    for _ in range(args.repeats):
        start, t0 = model.num_timesteps, time.perf_counter()
        model.learn(args.steps, reset_num_timesteps=False)
        best = max(best, (model.num_timesteps - start) / (time.perf_counter() - t0))
    model.env.close()
    return best


def main() -> None:
    args = parse_into(Args, description=__doc__)
    names = [n.strip() for n in args.learners.split(",") if n.strip()]
    rates = {name: rate(name, args) for name in names}
    reference = rates.get("PPO")
    print(f"environment steps per second, best of {args.repeats} windows of {args.steps} steps, one torch thread "
          f"(observation: {', '.join(f'{k}={v}' for k, v in SETTINGS.items())})")
    print("| learner | steps/s | / PPO |\n|---|---|---|")
    for name, r in rates.items():
        print(f"| {name} | {r:,.0f} | {r / reference:.3f} |" if reference else f"| {name} | {r:,.0f} | - |")


if __name__ == "__main__":
    main()
