"""Passive (fixed) damping: the thesis's settings and ridegym's own optima.

Presets:

* :meth:`PassiveController.thesis_base`: the base setting of thesis section 4.1, 2.5 N s/mm
  compression and 3.0 N s/mm rebound, front and rear (``ridegym.physics.engine.BASE_DAMPING_N_S_PER_M``).
* :meth:`PassiveController.thesis_road2_optimum`: the thesis's random-road-2 optimum. Default
  source: Table 4-7, row "Road 2 Optimised Damping" (6.4665 / 6.8240 / 4.9250 / 5.3329 N s/mm),
  because that is the run optimised on road 2 with no other input (section 4.8.4) and the set
  every later road-2 study starts from. Table 4-18's 0 deg row (6.834 / 6.397 / 5.334 / 4.926)
  is the banking study's upright case; it has the same grip (1.612) and nearly the same numbers
  with compression and rebound swapped, as Table 4-9 also prints them (see
  lookup_tables/README.md: which table has the labels right is not known). Table 4-7's order
  keeps rebound above compression at both ends, as in the base setting; ``source="table_4_18"``
  gives the other reading.
* :meth:`PassiveController.ridegym_optimum`: the optimum of ridegym's own model for a named
  scenario, from ``agents/gains/passive.json`` (written by ``scripts/optimise_passive.py``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ridegym.controllers.base import DampingController, DampingRange, as_damping
from ridegym.core.paths import LAB_DIR
from ridegym.lookup_tables import TABLE_DIR
from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M

__all__ = [
    "PassiveController",
    "load_passive_optimum",
    "PASSIVE_GAINS_PATH",
    "THESIS_DAMPING_COLUMNS",
    "N_S_PER_M_PER_N_S_PER_MM",
]

N_S_PER_M_PER_N_S_PER_MM = 1000.0  # the thesis prints N s/mm; the model works in N s/m
THESIS_DAMPING_COLUMNS = (
    "front_compression_nsmm", "front_rebound_nsmm", "rear_compression_nsmm", "rear_rebound_nsmm",
)
PASSIVE_GAINS_PATH = LAB_DIR / "gains" / "passive.json"

# (file, row selector) of each source of the thesis's road-2 optimum
_ROAD2_SOURCES: dict[str, tuple[str, dict[str, object]]] = {
    "table_4_7": ("thesis_table_4_7.csv", {"road": "road_2", "damping_set": "road_2_optimised"}),
    "table_4_18": ("thesis_table_4_18.csv", {"road": "road_2", "bank_angle_deg": 0}),
}


def _thesis_row_damping(file_name: str, selector: dict) -> np.ndarray:
    """The four damping values [N s/m] of the one row of ``file_name`` matching ``selector``."""
    frame = pd.read_csv(TABLE_DIR / file_name)
    mask = np.ones(len(frame), dtype=bool)
    for column, value in selector.items():
        mask &= (frame[column] == value).to_numpy()
    if mask.sum() != 1:
        raise ValueError(f"{TABLE_DIR / file_name}: {selector} matches {int(mask.sum())} rows, expected 1")
    return frame.loc[mask, list(THESIS_DAMPING_COLUMNS)].to_numpy(dtype=np.float64)[0] * N_S_PER_M_PER_N_S_PER_MM


class PassiveController(DampingController):
    """Constant damping ``damping_n_s_per_m`` [N s/m] (front comp, front reb, rear comp, rear reb).

    The command is returned as given (not saturated): a passive setting outside the env's range
    is still a valid :func:`ridegym.simulate` input; :meth:`action` maps it to the bound.
    """

    name = "passive"

    def __init__(self, damping_n_s_per_m: object, damping_range: DampingRange | None = None,
                 label: str = "passive") -> None:
        super().__init__(damping_range)
        self.damping_n_s_per_m = as_damping(damping_n_s_per_m)
        self.damping_n_s_per_m.setflags(write=False)
        self.label = label

    def act(self, observation: np.ndarray) -> np.ndarray:
        return self.damping_n_s_per_m.copy()

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """:meth:`act` for (N, n_obs) observations: (N, 4) damping [N s/m]."""
        return np.tile(self.damping_n_s_per_m, (np.shape(observations)[0], 1))

    def describe(self) -> dict:
        return {"name": self.name, "label": self.label,
                "damping_n_s_per_m": [float(v) for v in self.damping_n_s_per_m]}

    # ------------------------------------------------------------------ presets
    @classmethod
    def thesis_base(cls, damping_range: DampingRange | None = None) -> PassiveController:
        """Thesis section 4.1 base setting: 2.5 / 3.0 N s/mm (compression / rebound), front and rear."""
        return cls(BASE_DAMPING_N_S_PER_M, damping_range, label="thesis_base")

    @classmethod
    def thesis_road2_optimum(cls, source: str = "table_4_7",
                             damping_range: DampingRange | None = None) -> PassiveController:
        """The thesis's random-road-2 optimum: Table 4-7 "Road 2 Optimised Damping" (default) or
        the 0 deg row of Table 4-18 (``source="table_4_18"``); see the module docstring."""
        if source not in _ROAD2_SOURCES:
            raise ValueError(f"source must be one of {sorted(_ROAD2_SOURCES)}, got {source!r}")
        file_name, selector = _ROAD2_SOURCES[source]
        return cls(_thesis_row_damping(file_name, selector), damping_range, label=f"thesis_road2_{source}")

    @classmethod
    def ridegym_optimum(cls, scenario: str = "random_road", objective: str = "average", damper_delay_ms: float = 0.0,
                        path: str | Path = PASSIVE_GAINS_PATH,
                        damping_range: DampingRange | None = None) -> PassiveController:
        """ridegym's own passive optimum for ``scenario`` (from ``scripts/optimise_passive.py``)."""
        entry = load_passive_optimum(scenario, objective, damper_delay_ms, path)
        return cls(entry["damping_n_s_per_m"], damping_range,
                   label=f"ridegym_optimum_{scenario}_{objective}_{damper_delay_ms:g}ms")


def load_passive_optimum(scenario: str, objective: str = "average", damper_delay_ms: float = 0.0,
                         path: str | Path = PASSIVE_GAINS_PATH) -> dict:
    """The entry of ``path`` for (scenario, objective, delay); ValueError naming what is missing."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path} does not exist: run scripts/optimise_passive.py --write")
    data = json.loads(path.read_text())
    for entry in data.get("optima", []):
        if (entry["scenario"] == scenario and entry["objective"] == objective
                and abs(float(entry["damper_delay_ms"]) - damper_delay_ms) < 1e-9):
            return entry
    known = sorted({(e["scenario"], e["objective"], e["damper_delay_ms"]) for e in data.get("optima", [])})
    raise ValueError(f"{path} has no optimum for scenario={scenario!r}, objective={objective!r}, "
                     f"damper_delay_ms={damper_delay_ms:g}; known: {known}")

