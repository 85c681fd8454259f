"""Evaluate a controller on many scenarios at once: one env slot per scenario, one kernel call
per control step. Used by the training callback and the benchmark.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from .actions import damping_to_action
from .episodes import EnvSettings, EpisodeBatch
from .scenarios import Scenario

__all__ = ["evaluate_batch", "evaluate_controllers"]


def evaluate_batch(
    act: Callable[[np.ndarray], np.ndarray],
    scenarios: Sequence[Scenario],
    settings: EnvSettings | None = None,
) -> list[dict]:
    """Run one episode per scenario; ``act`` maps observations (N, d) to actions (N, 4) in [-1, 1].

    :returns: each episode's metrics (thesis indexes, ride metrics, ``failure``, ``return``).
    """
    settings = settings if settings is not None else EnvSettings()
    n = len(scenarios)
    if n == 0:
        return []
    batch = EpisodeBatch(n, settings)
    for i, scenario in enumerate(scenarios):
        batch.reset_slot(i, options={"scenario": scenario})
    returns = np.zeros(n)
    running = np.ones(n, dtype=bool)
    results: list[dict | None] = [None] * n
    obs = batch.engine.observe()  # after the resets; each step then writes engine.obs itself
    while running.any():
        actions = np.asarray(act(obs.copy()), dtype=np.float64).reshape(n, 4)
        reward, terminated, truncated, _ = batch.step(actions, active=running)
        returns[running] += reward[running]
        for i in np.flatnonzero(running & (terminated | truncated)):
            metrics = batch.episode_info(int(i))
            metrics["return"] = float(returns[i])
            results[i] = metrics
            running[i] = False
    return results  # type: ignore[return-value]


def evaluate_controllers(
    make_controller: Callable[[], object],
    scenarios: Sequence[Scenario],
    settings: EnvSettings | None = None,
) -> list[dict]:
    """:func:`evaluate_batch` for a per-observation controller (``reset`` / ``act`` -> N s/m).

    Each slot gets its own controller instance from ``make_controller``, so stateful controllers
    never share state across episodes; a factory that returns one stateless controller with an
    ``act_batch(observations) -> (N, 4) damping`` method is called once per step for all slots.
    """
    settings = settings if settings is not None else EnvSettings()
    controllers = [make_controller() for _ in scenarios]
    for c in controllers:
        c.reset()
    damping_range = settings.damping_range
    batched = getattr(controllers[0], "act_batch", None) if controllers else None
    if batched is not None and all(c is controllers[0] for c in controllers):
        # one stateless controller for every slot: a single batched call per step

        def act(obs: np.ndarray) -> np.ndarray:
            return damping_to_action(batched(obs), damping_range)

        return evaluate_batch(act, scenarios, settings)

    def act(obs: np.ndarray) -> np.ndarray:
        return np.stack([damping_to_action(c.act(o), damping_range) for c, o in zip(controllers, obs)])

    return evaluate_batch(act, scenarios, settings)
