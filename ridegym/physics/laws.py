"""The classic semi-active laws inside the kernel's control step (numba), at any rate up to the
physics rate, with no Python call per law update.

:mod:`ridegym.controllers.semi_active` holds the laws' definitions, derivations and sign conventions, in
Python; this module computes the same coefficients from the kernel state, so a law runs inside
:func:`ridegym.physics.dynamics.control_step` every ``law_every`` substeps. The signals are those of the
observation, rounded to float32 as the observation rounds them, so a law here gives the very
coefficient its Python form gives from the observation at the same instant (tested bit for bit).

The per-corner law itself is :func:`ridegym.physics.dynamics.law_corner_damping` (beside the kernel that
inlines it: numba's cache follows one source file). A law is one row of ``LAW_SIZE`` floats
(:func:`law_row`):

===== ============ ======================================================== ========
index name         meaning                                                  unit
===== ============ ======================================================== ========
0     code         ``LAW_SKYHOOK``, ``LAW_GROUNDHOOK``, ``LAW_HYBRID``,     -
                   ``LAW_ADD``
1     form         0: two-state (on/off), 1: continuous                     -
2, 3  gain f, r    ``c_on`` (two-state) or the law's coefficient            N s/m
4, 5  off f, r     ``c_off``, and the continuous form's floor               N s/m
6     alpha        hybrid's skyhook weight (1: skyhook, 0: groundhook)      -
7, 8  lo, hi       the law's saturation                                     N s/m
===== ============ ======================================================== ========

How the env's actions drive a law (``EnvSettings.action_mode``, :mod:`ridegym.envs.episodes`):

* ``"law_gains"``: the four actions in [-1, 1] scale the law's front gain, front off value, rear
  gain and rear off value by ``residual_ratio ** a`` (clipped to the damping range) for the
  control step, so zero actions are the law with its own settings; the law runs inside the step;
* ``"law_residual"``: the law keeps its own gains; action ``k`` multiplies damper ``k``'s
  coefficient (front comp, front reb, rear comp, rear reb) by ``residual_ratio ** a_k``, so zero
  actions are the law itself.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ridegym.core.checks import is_number
from ridegym.core.paths import LAB_DIR

__all__ = [
    "LAW_SIZE",
    "LAW_CODES",
    "LAW_SKYHOOK",
    "LAW_GROUNDHOOK",
    "LAW_HYBRID",
    "LAW_ADD",
    "LAW_KEYS",
    "SEMI_ACTIVE_GAINS_PATH",
    "corner_pair",
    "law_row",
    "law_row_of",
    "law_settings",
    "load_gains",
]

LAW_SIZE = 9
L_CODE, L_FORM, L_GAIN_F, L_GAIN_R, L_OFF_F, L_OFF_R, L_ALPHA, L_LO, L_HI = range(LAW_SIZE)
LAW_SKYHOOK, LAW_GROUNDHOOK, LAW_HYBRID, LAW_ADD = 1, 2, 3, 4
#: law name (as in agents/gains/semi_active.json, before the form) -> code
LAW_CODES = {"skyhook": LAW_SKYHOOK, "groundhook": LAW_GROUNDHOOK, "hybrid": LAW_HYBRID, "add": LAW_ADD}
FORM_CODES = {"on_off": 0, "continuous": 1}

#: every law and form by its one name (as the registry, the env's ``inner_law``, the gains file
#: and the Python controllers of :mod:`ridegym.controllers.semi_active` name it): ``key -> (law, form)``
LAW_KEYS: dict[str, tuple[str, str]] = {
    "skyhook_on_off": ("skyhook", "on_off"),
    "skyhook_continuous": ("skyhook", "continuous"),
    "groundhook_on_off": ("groundhook", "on_off"),
    "groundhook_continuous": ("groundhook", "continuous"),
    "hybrid_on_off": ("hybrid", "on_off"),
    "hybrid_continuous": ("hybrid", "continuous"),
    "add_on_off": ("add", "on_off"),
}

SEMI_ACTIVE_GAINS_PATH = LAB_DIR / "gains" / "semi_active.json"
"""The laws' tuned settings (``ridegym optimise --semi-active`` writes them), keyed by :data:`LAW_KEYS`."""


def load_gains(key: str, path: str | Path = SEMI_ACTIVE_GAINS_PATH) -> dict:
    """The tuned settings stored under ``key`` (e.g. ``"skyhook_on_off"``) in ``path``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path} does not exist: run scripts/optimise_passive.py --semi-active, "
                         "or pass gains explicitly")
    controllers = json.loads(path.read_text()).get("controllers", {})
    if key not in controllers:
        raise ValueError(f"{path} has no gains for {key!r}; known: {sorted(controllers)}")
    return controllers[key]


def corner_pair(value: object, name: str) -> tuple[float, float]:
    """A (front, rear) pair of finite positive numbers [N s/m] from a scalar or a pair."""
    values = np.broadcast_to(np.asarray(value, dtype=np.float64), (2,))
    if not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise ValueError(f"{name} must be finite and > 0 N s/m (scalar or (front, rear)), got {value!r}")
    return float(values[0]), float(values[1])


def law_settings(key: str, gain_n_s_per_m: object = None, off_n_s_per_m: object = None, alpha: object = None,
                 lo_n_s_per_m: float = 200.0, gains_path: str | Path = SEMI_ACTIVE_GAINS_PATH,
                 ) -> tuple[tuple[float, float], tuple[float, float], float]:
    """``(gain, off, alpha)`` law ``key`` runs with: the one default rule of the kernel's rows and
    the Python controllers of :mod:`ridegym.controllers.semi_active`.

    ``gain_n_s_per_m`` None: the tuned gain of ``key`` (:func:`load_gains` of ``gains_path``) and,
    with ``off_n_s_per_m`` None too, its tuned off value; ``off_n_s_per_m`` None otherwise:
    ``lo_n_s_per_m``. ``alpha`` is the hybrids' (None: the tuned one) and 1.0 for the other laws.
    Gains and off values are a scalar or ``(front, rear)`` [N s/m]; ValueError naming a bad one.
    """
    tuned: dict = {}

    def default(name: str) -> object:
        if not tuned:
            tuned.update(load_gains(key, gains_path))
        return tuned[name]

    if gain_n_s_per_m is None:
        gain_n_s_per_m = default("gain_n_s_per_m")
        if off_n_s_per_m is None:
            off_n_s_per_m = default("off_n_s_per_m")
    if off_n_s_per_m is None:
        off_n_s_per_m = lo_n_s_per_m
    gain = corner_pair(gain_n_s_per_m, "gain_n_s_per_m")
    off = corner_pair(off_n_s_per_m, "off_n_s_per_m")
    if LAW_KEYS.get(key, ("",))[0] != "hybrid":
        return gain, off, 1.0
    if alpha is None:
        alpha = default("alpha")
    if not (is_number(alpha) and 0.0 <= alpha <= 1.0):
        raise ValueError(f"alpha must be in [0, 1], got {alpha!r}")
    return gain, off, float(alpha)


def law_row_of(key: str, settings: dict | None, lo_n_s_per_m: float, hi_n_s_per_m: float) -> np.ndarray:
    """The kernel row of law ``key`` (:data:`LAW_KEYS`) with ``settings`` (``gain_n_s_per_m``,
    ``off_n_s_per_m``, hybrids ``alpha``; None: the tuned ones), saturated to ``[lo, hi]``: the
    row its controller in :mod:`ridegym.controllers.semi_active` runs (defaults by :func:`law_settings`)."""
    if key not in LAW_KEYS:
        raise ValueError(f"unknown law {key!r}; known: {sorted(LAW_KEYS)}")
    law, form = LAW_KEYS[key]
    given = settings or {}
    gain, off, alpha = law_settings(key, given.get("gain_n_s_per_m"), given.get("off_n_s_per_m"), given.get("alpha"),
                                    lo_n_s_per_m)
    return law_row(law, form, gain, off, alpha, lo_n_s_per_m, hi_n_s_per_m)


def law_row(law: str, form: str, gain_n_s_per_m: tuple[float, float], off_n_s_per_m: tuple[float, float],
            alpha: float, lo_n_s_per_m: float, hi_n_s_per_m: float) -> np.ndarray:
    """The ``LAW_SIZE`` row of a law (module table); ValueError naming a bad field."""
    if law not in LAW_CODES:
        raise ValueError(f"law must be one of {tuple(LAW_CODES)}, got {law!r}")
    if form not in FORM_CODES or (law == "add" and form != "on_off"):
        raise ValueError(f"form of law {law!r} must be one of {('on_off',) if law == 'add' else tuple(FORM_CODES)}, "
                         f"got {form!r}")
    values = [*gain_n_s_per_m, *off_n_s_per_m, lo_n_s_per_m, hi_n_s_per_m]
    if len(values) != 6 or not all(is_number(v) and v > 0 for v in values):
        raise ValueError("gain_n_s_per_m, off_n_s_per_m (front, rear) and the range must be finite numbers > 0 N s/m")
    if not (is_number(alpha) and 0.0 <= alpha <= 1.0):
        raise ValueError(f"alpha must be in [0, 1], got {alpha!r}")
    row = np.zeros(LAW_SIZE)
    row[L_CODE], row[L_FORM] = LAW_CODES[law], FORM_CODES[form]
    row[L_GAIN_F], row[L_GAIN_R] = gain_n_s_per_m
    row[L_OFF_F], row[L_OFF_R] = off_n_s_per_m
    row[L_ALPHA], row[L_LO], row[L_HI] = alpha, lo_n_s_per_m, hi_n_s_per_m
    return row
