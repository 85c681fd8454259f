"""The controller registry: one name per controller, one factory per name.

A factory takes the run's settings (:class:`RunSettings`: damper delay, control rate and, for a
trained policy, its folder) and returns a controller (``reset`` / ``act`` -> damping [N s/m],
optionally ``act_batch``). The benchmark (:func:`ridegym.agents.benchmark_runs.controller_specs`), the
baseline table (:func:`ridegym.agents.baselines.baseline_grip_table`) and the policy report all read this table.

A new controller is one file (its class, e.g. ``agents/my_law.py``) and one line here::

    register("my_law", lambda run: load("mypackage.my_law:MyLaw")(), feedback=True)

Entries:

* ``feedback``: the controller reads the observation, so the benchmark runs it at each control
  rate (passive settings and tables run at one rate);
* ``groups``: ``"benchmark"`` (in the benchmark's default set) and/or ``"baselines"`` (in
  :func:`ridegym.agents.baselines.baseline_grip_table`), or ``"bounds"`` (upper bounds and model-predictive
  baselines, :mod:`ridegym.agents.mpc`: slow, run only when asked by name);
* ``policies``: a glob of policy folders (trained policies): the benchmark runs one job per folder
  it finds, and the factory gets the folder in ``run.policy``;
* ``stateless``: one instance may serve every slot of a batch (through its ``act_batch``).

Tables that exist for several damper delays come in two forms: the table for the run's delay
(``thesis_lookup``, ``regenerated_lookup``: like for like), and one entry per table delay
(``thesis_lookup_0ms``, ``thesis_lookup_3ms``, ...: that table at any run delay), made by
:func:`at_delay` from the same factory.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Protocol

from ridegym.controllers.lookup import REGENERATED_GRID_FILES, THESIS_GRID_FILES, RegeneratedLookupTable, ThesisLookupTable
from ridegym.controllers.passive import PassiveController
from ridegym.controllers.semi_active import AccelerationDrivenDamper, Groundhook, HybridSkyhookGroundhook, Skyhook
from ridegym.envs.evaluation import Controller

__all__ = [
    "RunSettings",
    "RegisteredController",
    "ControllerEntry",
    "CONTROLLERS",
    "register",
    "make_controller",
    "controller_names",
    "at_delay",
    "load",
]


@dataclass(frozen=True)
class RunSettings:
    """What a factory may read of the run: damper delay [ms], control rate [Hz], policy folder,
    delay model (docs/MODEL.md section 10)."""

    damper_delay_ms: float = 0.0
    control_hz: float = 100.0
    policy: str | None = None
    delay_model: str = "command"

    @property
    def table_delay_ms(self) -> int:
        """The delay of the thesis's table for this run: 3 ms tables for a 3 ms run, else 0 ms."""
        return 3 if self.damper_delay_ms == 3 else 0

    @property
    def regenerated_table_delay_ms(self) -> int:
        """The delay of the table regenerated for this run: the 3 ms table under the thesis's delay
        model; otherwise the no-delay table (a constant damping is unchanged by the command delay,
        so its optimum is the no-delay one)."""
        return 3 if (self.damper_delay_ms == 3 and self.delay_model == "thesis") else 0

    @property
    def table_names(self) -> tuple[str, str]:
        """The registry names of the thesis's table and of the regenerated table that serve this run."""
        return f"thesis_lookup_{self.table_delay_ms}ms", f"regenerated_lookup_{self.regenerated_table_delay_ms}ms"


class RegisteredController(Controller, Protocol):
    """What a factory makes: a controller (``reset`` / ``act``) that can carry its registry name."""

    registry_name: str | None


Factory = Callable[[RunSettings], RegisteredController]


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller (see the module docstring for the fields)."""

    name: str
    make: Factory
    feedback: bool = False
    groups: tuple[str, ...] = ("benchmark", "baselines")
    policies: str | None = None
    stateless: bool = True


#: name -> entry, in the order the benchmark lists them
CONTROLLERS: dict[str, ControllerEntry] = {}
DEFAULT_GROUPS = ("benchmark", "baselines")
GROUPS = (*DEFAULT_GROUPS, "bounds")


def register(name: str, make: Factory, *, feedback: bool = False, groups: tuple[str, ...] = DEFAULT_GROUPS,
             policies: str | None = None, stateless: bool = True) -> ControllerEntry:
    """Add a controller; ValueError for a name already taken or an unknown group."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"controller name must be an identifier, got {name!r}")
    if name in CONTROLLERS:
        raise ValueError(f"controller {name!r} is already registered")
    unknown = set(groups) - set(GROUPS)
    if unknown:
        raise ValueError(f"controller {name!r}: unknown group(s) {sorted(unknown)}; known: {GROUPS}")
    entry = ControllerEntry(name, make, feedback, tuple(groups), policies, stateless)
    CONTROLLERS[name] = entry
    return entry


def controller_names(group: str | None = None) -> list[str]:
    """Registered names (of ``group`` only, when given), in registry order."""
    if group is not None and group not in GROUPS:
        raise ValueError(f"unknown group {group!r}; known: {GROUPS}")
    return [n for n, e in CONTROLLERS.items() if group is None or group in e.groups]


def make_controller(name: str, run: RunSettings | None = None) -> RegisteredController:
    """The controller ``name`` for ``run``, carrying its name as ``registry_name`` (errors about
    its output name it). ValueError for an unknown name, listing the known ones."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    entry = CONTROLLERS[name]
    run = run if run is not None else RunSettings()
    if entry.policies is not None and run.policy is None:
        raise ValueError(f"controller {name!r} is a trained policy: give its folder (RunSettings.policy)")
    controller = entry.make(run)
    controller.registry_name = name
    return controller


def at_delay(make: Factory, delay_ms: int) -> Factory:
    """``make`` with the run's damper delay replaced by ``delay_ms`` (a table made for that
    delay, run at whatever delay the run has)."""
    # the tables made for a delay were made under the thesis's delay model (a constant damping's
    # optimum under the command model is the no-delay one)
    return lambda run: make(replace(run, damper_delay_ms=delay_ms, delay_model="thesis"))


def load(target: str) -> Any:
    """The object ``"package.module:attribute"`` names, imported when first needed (of any type)."""
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)


def _ppo(run: RunSettings) -> RegisteredController:
    from ridegym.controllers.policy import PolicyController  # onnxruntime, only when a policy is run

    assert run.policy is not None  # make_controller asks a policy entry for its folder
    return PolicyController.load(run.policy)


def _thesis_lookup(run: RunSettings) -> RegisteredController:
    return ThesisLookupTable(run.table_delay_ms)


def _regenerated_lookup(run: RunSettings) -> RegisteredController:
    return RegeneratedLookupTable(run.regenerated_table_delay_ms)


# ---------------------------------------------------------------------------- the controllers
BENCHMARK_ONLY = ("benchmark",)
BASELINES_ONLY = ("baselines",)
BOUNDS = ("bounds",)

register("passive_base", lambda run: PassiveController.thesis_base())
register("passive_thesis_road2", lambda run: PassiveController.thesis_road2_optimum())
register("passive_ridegym_random_road", lambda run: PassiveController.ridegym_optimum(
    "random_road", "average", float(run.regenerated_table_delay_ms)), groups=BASELINES_ONLY)
register("thesis_lookup", _thesis_lookup, groups=BASELINES_ONLY)
for _delay in sorted(THESIS_GRID_FILES):
    register(f"thesis_lookup_{_delay}ms", at_delay(_thesis_lookup, _delay), groups=BENCHMARK_ONLY)
register("thesis_lookup_bank_plus_brake", lambda run: ThesisLookupTable(run.table_delay_ms, "bank_plus_brake"),
         groups=BASELINES_ONLY)
register("regenerated_lookup", _regenerated_lookup, groups=BASELINES_ONLY)
for _delay in sorted(REGENERATED_GRID_FILES):
    register(f"regenerated_lookup_{_delay}ms", at_delay(_regenerated_lookup, _delay), groups=BENCHMARK_ONLY)
register("skyhook", lambda run: Skyhook(), feedback=True)
register("skyhook_continuous", lambda run: Skyhook(form="continuous"), feedback=True, groups=BASELINES_ONLY)
register("groundhook", lambda run: Groundhook(), feedback=True)
register("groundhook_continuous", lambda run: Groundhook(form="continuous"), feedback=True, groups=BASELINES_ONLY)
register("hybrid", lambda run: HybridSkyhookGroundhook(), feedback=True)
register("hybrid_continuous", lambda run: HybridSkyhookGroundhook(form="continuous"), feedback=True)
register("add", lambda run: AccelerationDrivenDamper(), feedback=True)
# trained policies, one entry per delay configuration trained at: PPO on the damping, PPO setting
# factors on skyhook run at 1 kHz inside the kernel, and mpc_state distilled into a sensor policy
# (agents/distill.py); agents/ablation.py measures them against each other
for _kind in ("ppo", "ppo_residual", "mpc_distilled"):
    for _label, _folder in (("0ms", "delay0ms"), ("3ms_thesis", "delay3ms_thesis"), ("3ms_command", "delay3ms_command")):
        register(f"{_kind}_{_label}", _ppo, feedback=True, groups=BENCHMARK_ONLY, policies=f"{_kind}_{_folder}_seed*")
register("mpc_state", lambda run: load("ridegym.agents.mpc:make_mpc")("state", run.control_hz), feedback=True,
         stateless=False, groups=BOUNDS)
register("mpc_preview", lambda run: load("ridegym.agents.mpc:make_mpc")("preview", run.control_hz), feedback=True,
         stateless=False, groups=BOUNDS)  # clairvoyant: an upper bound, not a bike's controller
del _delay, _kind, _label, _folder
