"""ridegym: the 5-DOF motorcycle ride model of a 2013 thesis on damping for tyre grip, as a
Gymnasium environment for active damping control.

Layers, each importing only those below it (``tests/test_layers.py``):

- :mod:`ridegym.core`: checks, whole-file writes, bounded readers, threads;
- :mod:`ridegym.physics`: parameters, the numba kernel and its laws, roads, scenarios, metrics, the engine;
- :mod:`ridegym.envs`: the env, the vector env, episodes, features, evaluation, ``simulate()``, suites;
- :mod:`ridegym.controllers`: passive settings, lookup tables, semi-active laws, policy folders, the registry;
- :mod:`ridegym.agents` (the repository's ``agents/``): the lab: the benchmark, training,
  distillation, MPC, tuning and the studies (validation, reproduction, ablation);
- this package's API below, the command line (:mod:`ridegym.cli`) and the warm-up on top.

:mod:`ridegym.lookup_tables` (the repository's ``lookup_tables/``) holds the thesis's tables.
"""


import importlib.abc
import importlib.machinery
import sys
from pathlib import Path

from ridegym.envs.evaluation import Controller
from ridegym.envs.simulate import SimulationResult, simulate, simulate_batch
from ridegym.physics.actions import DampingRange, action_to_damping, damping_to_action
from ridegym.physics.params import VehicleParams
from ridegym.physics.scenarios import SCENARIO_NAMES, STUDY_NAMES, Scenario, TrainingSampler, make_scenario, study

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
        # metrics); under a user's max_episode_steps, ridegym.envs.wrappers.EpisodeMetricsOnTruncation
        # adds them (not registered here: gymnasium refuses additional wrappers with the native
        # vector env's vector_entry_point)
        gymnasium.register(
            id=ENV_ID,
            entry_point="ridegym.envs.env:Motorcycle5DOFEnv",
            vector_entry_point="ridegym.envs.vector_env:Motorcycle5DOFVectorEnv",
        )


_register()
__all__ += ["ENV_ID"]




def _map_checkout_folders() -> None:
    """In a source checkout, import ``ridegym.agents`` and ``ridegym.lookup_tables`` from the
    top-level ``agents/`` and ``lookup_tables/`` beside this package (an installed wheel has
    them inside it, and this does nothing)."""
    here = Path(__file__).resolve().parent
    root = here.parent
    if (here / "agents").is_dir() or not (root / "agents" / "__init__.py").is_file():
        return

    class CheckoutFolders(importlib.abc.MetaPathFinder):
        names = ("ridegym.agents", "ridegym.lookup_tables")

        def find_spec(self, fullname, path=None, target=None):  # noqa: ANN001, ANN201
            if fullname in self.names:
                return importlib.machinery.PathFinder.find_spec(fullname, [str(root)])
            return None

    if not any(type(f).__name__ == "CheckoutFolders" for f in sys.meta_path):
        sys.meta_path.insert(0, CheckoutFolders())


_map_checkout_folders()
