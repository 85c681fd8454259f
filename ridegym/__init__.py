"""ridegym: the 5-DOF motorcycle ride model of a 2013 thesis on damping for tyre grip, as a
Gymnasium environment for active damping control."""

from .actions import DampingRange, action_to_damping, damping_to_action
from .params import VehicleParams
from .scenarios import SCENARIO_NAMES, STUDY_NAMES, Scenario, TrainingSampler, make_scenario, study
from .simulate import Controller, SimulationResult, simulate, simulate_batch

__all__ = [
    "VehicleParams",
    "DampingRange",
    "action_to_damping",
    "damping_to_action",
    "Scenario",
    "TrainingSampler",
    "make_scenario",
    "study",
    "SCENARIO_NAMES",
    "STUDY_NAMES",
    "Controller",
    "SimulationResult",
    "simulate",
    "simulate_batch",
]
__version__ = "0.1.0"
"""The version (single source: pyproject.toml reads it)."""

ENV_ID = "ridegym/Motorcycle5DOF-v0"


def _register() -> None:
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        # no max_episode_steps: the env truncates at its scenario's end itself (with the episode
        # metrics); under a user's max_episode_steps, ridegym.wrappers.EpisodeMetricsOnTruncation
        # adds them (not registered here: gymnasium refuses additional wrappers with the native
        # vector env's vector_entry_point)
        gymnasium.register(
            id=ENV_ID,
            entry_point="ridegym.env:Motorcycle5DOFEnv",
            vector_entry_point="ridegym.vector_env:Motorcycle5DOFVectorEnv",
        )


_register()
__all__ += ["ENV_ID"]
