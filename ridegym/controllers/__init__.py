"""ridegym's damping controllers: the thesis's passive settings and lookup tables, ridegym's own
optima and tables, the classic semi-active laws and the trained policies.

:mod:`ridegym.controllers.registry` names them all (one name per controller, read by the benchmark too);
:func:`baseline_controllers` gives the baselines' factories, :func:`baseline_grip_table` runs them over the
named scenarios and reports the average grip index relative to the thesis base setting
(base passive = 1.00), at 0 and 3 ms damper delay. Nothing here imports torch (the PPO agent
lives in :mod:`ridegym.agents.ppo`, behind the training extra).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING

from ridegym.controllers.base import DampingController, DampingRange, action_to_damping, damping_to_action
from ridegym.controllers.semi_active import (
    AccelerationDrivenDamper,
    Groundhook,
    HybridSkyhookGroundhook,
    Skyhook,
)

__all__ = [
    "DampingController",
    "DampingRange",
    "action_to_damping",
    "damping_to_action",
    "PassiveController",
    "ThesisLookupTable",
    "RegeneratedLookupTable",
    "load_lookup_csv",
    "Skyhook",
    "Groundhook",
    "HybridSkyhookGroundhook",
    "AccelerationDrivenDamper",
    "baseline_controllers",
]

BASE = "passive_base"

if TYPE_CHECKING:
    from ridegym.controllers.lookup import RegeneratedLookupTable, ThesisLookupTable, load_lookup_csv
    from ridegym.controllers.passive import PassiveController
    from ridegym.controllers.registry import RegisteredController

# the tables and passive settings read their CSV files with pandas: imported when first named, so
# that the laws (an env's inner law, a kernel law) come without pandas
_LAZY = {"RegeneratedLookupTable": ".lookup", "ThesisLookupTable": ".lookup", "load_lookup_csv": ".lookup",
         "PassiveController": ".passive"}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def baseline_controllers(delay_ms: int = 0,
                         control_hz: float = 1_000) -> dict[str, Callable[[], RegisteredController]]:
    """Factories of the baselines (:mod:`ridegym.controllers.registry`, group ``"baselines"``) for a run at
    ``delay_ms`` damper delay and ``control_hz``.

    Tables and optima are taken for the run's delay where the thesis or ridegym has one (the
    thesis's Appendix B / D, ridegym's ``ridegym_no_delay`` / ``ridegym_delay_3ms`` tables and
    passive optima), so each baseline is compared like for like.
    """
    from ridegym.controllers.registry import RunSettings, controller_names, make_controller

    run = RunSettings(damper_delay_ms=delay_ms, control_hz=control_hz)
    return {name: (lambda n: lambda: make_controller(n, run))(name) for name in controller_names("baselines")}
