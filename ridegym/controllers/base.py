"""The controller interface of ridegym's baselines, and the action <-> damping mapping.

A :class:`DampingController` reads one observation (the layout of
:mod:`ridegym.physics.observation`) and returns four damping coefficients [N s/m] in
:data:`DAMPING_ORDER` (front compression, front rebound, rear compression, rear rebound). That
is the :class:`ridegym.envs.evaluation.Controller` protocol, so any controller here runs in
:func:`ridegym.simulate`; :meth:`DampingController.action` gives the same command as the env's
normalised action (:func:`ridegym.physics.actions.damping_to_action`), so it also drives the Gymnasium
env.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ridegym.physics.actions import DAMPING_ORDER, DampingRange, action_to_damping, check_damping, damping_to_action

__all__ = [
    "DampingController",
    "DampingRange",
    "DAMPING_ORDER",
    "action_to_damping",
    "damping_to_action",
    "as_damping",
]


def as_damping(values: object, name: str = "damping_n_s_per_m") -> np.ndarray:
    """``values`` as a float64 array of 4 finite, non-negative coefficients [N s/m].

    :raises ValueError: naming ``name`` for a wrong shape, NaN/inf or a negative value.
    """
    return check_damping(values, (4,), name)


class DampingController(ABC):
    """A damping controller: ``reset()`` at the start of an episode, then ``act()`` every step.

    :param damping_range: bounds [N s/m] and mapping of the env's action space; used by
        :meth:`action`, and by subclasses that saturate their command.
    """

    #: short machine name used in tables and JSON files
    name: str = "controller"
    #: the name in :mod:`ridegym.controllers.registry` of an instance it made (None otherwise); errors about
    #: the controller's output name it
    registry_name: str | None = None

    def __init__(self, damping_range: DampingRange | None = None) -> None:
        self.damping_range = damping_range if damping_range is not None else DampingRange()

    def reset(self) -> None:  # noqa: B027 - stateless controllers need no reset
        """Forget any state from the previous episode (stateless controllers: nothing to do)."""

    @abstractmethod
    def act(self, observation: np.ndarray) -> np.ndarray:
        """Damping [N s/m], exactly shape (4,), in :data:`DAMPING_ORDER`, finite and >= 0, for
        ``observation``. (An ``act_batch(observations)`` method, if a subclass has one, returns
        exactly (N, 4).) The evaluation loop checks every output and stops the run with a
        ValueError naming the controller otherwise (:func:`ridegym.envs.evaluation.check_damping_output`)."""

    def action(self, observation: np.ndarray) -> np.ndarray:
        """The env's normalised action (float32 in [-1, 1]) for the damping :meth:`act` returns."""
        return damping_to_action(self.act(observation), self.damping_range)

    def saturate(self, damping_n_s_per_m: np.ndarray) -> np.ndarray:
        """Clip to ``[damping_range.min_n_s_per_m, damping_range.max_n_s_per_m]``."""
        return np.clip(damping_n_s_per_m, self.damping_range.min_n_s_per_m, self.damping_range.max_n_s_per_m)

    def describe(self) -> dict:
        """Name and settings, for result tables and provenance."""
        return {"name": self.name}

    def __repr__(self) -> str:
        settings = ", ".join(f"{k}={v!r}" for k, v in self.describe().items() if k != "name")
        return f"{type(self).__name__}({settings})"
