"""Semi-active damping laws: skyhook, groundhook, hybrid skyhook-groundhook, and the ADD.

Each law runs per corner (front from the front signals, rear from the rear ones) and sets one
coefficient ``c`` per corner; the corner's compression and rebound coefficients are both set to
it, so whichever the damper uses for the current travel-rate sign is the law's value. ``c`` is
saturated to ``[c_min, c_max]`` of the :class:`~ridegym.physics.actions.DampingRange` (default
200-30 000 N s/m, the thesis optimiser's 0.2-30 N s/mm).

Sign conventions (ridegym.physics.observation; all velocities up-positive, in m/s):

* travel rate ``r = v_w - v_b`` (``OBS_RATE_F/R``), compression positive: ``r > 0`` when the
  wheel moves towards the body;
* wheel velocity ``v_w`` (``OBS_WHEEL_VEL_F/R``);
* body velocity at the axle point ``v_b = v_w - r`` (front: heave + a * pitch rate; rear:
  heave - b * pitch rate);
* body acceleration at the axle point ``a_b`` (``OBS_ACCEL_F/R``, m/s^2, dynamic part: 0 at rest);
* the damper force ``F_d = c r`` pushes the body up and the wheel down when ``r > 0``; a
  semi-active damper can only choose ``c >= 0``, so it can only make a force of the sign of ``r``.

Derivations (each law asks for an ideal force and takes it when ``F_d`` can have its sign):

* skyhook (Karnopp): ideal force on the body ``-c_sky v_b``. ``c r = -c_sky v_b`` needs
  ``v_b r < 0``, i.e. **on when** ``v_b (v_b - v_w) > 0``; continuous form
  ``c = c_sky v_b / (v_b - v_w)``.
* groundhook (Valasek): ideal force on the wheel ``-c_gnd v_w``; the damper puts ``-c r`` on the
  wheel, so ``c r = c_gnd v_w`` needs ``v_w r > 0``, i.e. **on when** ``v_w (v_w - v_b) > 0``;
  continuous form ``c = c_gnd v_w / (v_w - v_b)``.
* hybrid (Ahmadian): desired damper force ``F = G (alpha s_sky (-v_b) + (1 - alpha) s_gnd v_w)``
  with ``s_sky``, ``s_gnd`` the two on-conditions (each term has the sign of ``r``); continuous
  ``c = F / r``; the two-state form mixes the two on/off laws,
  ``c = alpha c_sky_state + (1 - alpha) c_gnd_state`` with each state ``c_on`` or ``c_off``.
* ADD, acceleration-driven damper (Savaresi et al. 2005): **on when** ``a_b (v_b - v_w) > 0``
  (the damper force then opposes the body's acceleration), ``c = c_on`` else ``c_off``.

Two forms: ``"on_off"`` (two-state: ``c_on`` when on, ``c_off`` when off) and ``"continuous"``
(the law's ratio when on, floored at ``c_off``; ``c_off`` when off). ``gain_n_s_per_m`` is
``c_on`` in the two-state form and ``c_sky`` / ``c_gnd`` / ``G`` in the continuous one; gains and
floors are per corner, ``(front, rear)``.

Default gains come from ``agents/gains/semi_active.json`` (tuned by
``ridegym optimise --semi-active`` with :func:`ridegym.agents.optimise.tune_gains` on the
``random_road`` scenario for the average grip index at 1 kHz control; the file records how).
Control rate matters (docs/RESULTS.md runs them at 100 Hz and 1 kHz): these laws chase the ~25 Hz wheel-hop mode and
need updates of 250-1000 Hz; at 100 Hz they lose most of their edge.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from pathlib import Path
from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

from ridegym.controllers.base import DampingController, DampingRange
from ridegym.physics.dynamics import law_corner_damping, law_corner_damping_rows
from ridegym.physics.laws import FORM_CODES, LAW_CODES, LAW_KEYS, SEMI_ACTIVE_GAINS_PATH, law_row, law_settings, load_gains
from ridegym.physics.observation import OBS_ACCEL_F, OBS_ACCEL_R, OBS_RATE_F, OBS_RATE_R, OBS_WHEEL_VEL_F, OBS_WHEEL_VEL_R

__all__ = [
    "SemiActiveController",
    "Skyhook",
    "Groundhook",
    "HybridSkyhookGroundhook",
    "AccelerationDrivenDamper",
    "SEMI_ACTIVE_GAINS_PATH",
    "SEMI_ACTIVE_LAWS",
    "FORMS",
    "load_gains",
    "corner_signals",
    "tuning_bounds",
    "settings_from_vector",
    "passive_like_vector",
    "make_law",
]

FORMS = ("on_off", "continuous")
_FRONT = (OBS_RATE_F, OBS_WHEEL_VEL_F, OBS_ACCEL_F)
_REAR = (OBS_RATE_R, OBS_WHEEL_VEL_R, OBS_ACCEL_R)

#: a corner signal: one float (one observation, :meth:`SemiActiveController.act`) or an array
#: (many observations, :meth:`SemiActiveController.act_batch`)
Signal: TypeAlias = float | NDArray[np.float64]
#: a law's on-condition: a bool for float signals, a bool array for array signals
Condition: TypeAlias = bool | NDArray[np.bool_]


def corner_signals(observation: np.ndarray, corner: int) -> tuple[float, float, float, float]:
    """``(r, v_w, v_b, a_b)`` of corner 0 (front) or 1 (rear): travel rate (compression +),
    wheel velocity, body velocity at the axle point (``v_w - r``) [m/s], body acceleration at the
    axle point [m/s^2]."""
    i_rate, i_wheel, i_accel = _FRONT if corner == 0 else _REAR
    r = float(observation[i_rate])
    v_w = float(observation[i_wheel])
    return r, v_w, v_w - r, float(observation[i_accel])


def _all_signals(observation: np.ndarray) -> tuple[tuple[float, float, float, float], ...]:
    """:func:`corner_signals` of both corners, read in one pass (the hot path of ``act``)."""
    o = np.asarray(observation).tolist()
    r_f, w_f, r_r, w_r = o[OBS_RATE_F], o[OBS_WHEEL_VEL_F], o[OBS_RATE_R], o[OBS_WHEEL_VEL_R]
    return (r_f, w_f, w_f - r_f, o[OBS_ACCEL_F]), (r_r, w_r, w_r - r_r, o[OBS_ACCEL_R])


def _where(condition: Condition, if_true: Signal, if_false: Signal) -> Signal:
    """``if_true if condition else if_false`` for floats, elementwise for arrays."""
    if isinstance(condition, np.ndarray):
        return np.where(condition, if_true, if_false)
    return if_true if condition else if_false


def _floored_ratio(numerator: Signal, r: Signal, floor: float, ceiling: float) -> Signal:
    """``max(floor, numerator / r)``, with ``ceiling`` where ``r == 0`` (floats or arrays)."""
    if isinstance(r, np.ndarray):
        out = np.full_like(r, ceiling)
        np.divide(numerator, r, out=out, where=r != 0.0)
        return np.maximum(floor, out)
    return ceiling if r == 0.0 else max(floor, numerator / r)


class SemiActiveController(DampingController):
    """Base of the per-corner laws: ``act`` = ``[c_f, c_f, c_r, c_r]`` saturated to the range.

    The law (:meth:`is_on`, :meth:`corner_damping`) is written once and works on floats (one
    observation, :meth:`act`) and on arrays (many observations, :meth:`act_batch`).

    :param gain_n_s_per_m: ``c_on`` (on/off) or the law's coefficient (continuous), scalar or
        (front, rear); ``None`` loads the tuned defaults (:func:`load_gains`).
    :param off_n_s_per_m: ``c_off``, the value when the law is off (and the continuous form's
        floor); ``None`` with ``gain_n_s_per_m=None`` loads the default, else ``c_min``.
    :param form: ``"on_off"`` or ``"continuous"``.
    """

    law = "semi_active"
    forms: tuple[str, ...] = FORMS

    def __init__(self, gain_n_s_per_m: object = None, off_n_s_per_m: object = None, form: str = "on_off",
                 damping_range: DampingRange | None = None, gains_path: str | Path = SEMI_ACTIVE_GAINS_PATH,
                 alpha: float | None = None) -> None:
        super().__init__(damping_range)
        if form not in self.forms:
            raise ValueError(f"{type(self).__name__} form must be one of {self.forms}, got {form!r}")
        self.form = form
        self._lo = self.damping_range.min_n_s_per_m
        self._hi = self.damping_range.max_n_s_per_m
        # the defaults follow the kernel rows' rule (one rule, ridegym.physics.laws.law_settings)
        self.gain_n_s_per_m, self.off_n_s_per_m, alpha = law_settings(
            self.key, gain_n_s_per_m, off_n_s_per_m, alpha, self._lo, gains_path)
        if self.law == "hybrid":
            self.alpha = alpha
        # a law of this module runs the kernel's compiled form (ridegym.physics.dynamics.law_corner_damping)
        self._codes = (LAW_CODES[self.law], FORM_CODES[self.form]) if type(self) in _KERNEL_CLASSES else None

    @property
    def _law_alpha(self) -> float:
        """The hybrid's weight as the compiled law takes it (1.0 for the laws without one)."""
        return float(getattr(self, "alpha", 1.0))

    @property
    def key(self) -> str:
        """Name of this law and form in ``semi_active.json``, e.g. ``"skyhook_continuous"``."""
        return f"{self.law}_{self.form}"

    @property
    def name(self) -> str:  # type: ignore[override]  # a property over the base's class attribute
        return self.key

    @abstractmethod
    def is_on(self, r: Signal, v_w: Signal, v_b: Signal, a_b: Signal) -> Condition:
        """The law's on-condition (bool, or a bool array for array signals)."""

    def corner_damping(self, r: Signal, v_w: Signal, v_b: Signal, a_b: Signal, corner: int) -> Signal:
        """The law's coefficient [N s/m] for one corner (before saturation): two-state
        ``c_on`` / ``c_off``; continuous ``max(c_off, gain * ideal_force_per_gain / r)`` when on."""
        on = self.is_on(r, v_w, v_b, a_b)
        off = self.off_n_s_per_m[corner]
        if self.form == "on_off":
            return _where(on, self.gain_n_s_per_m[corner], off)
        ratio = _floored_ratio(self.gain_n_s_per_m[corner] * self.ideal_force_per_gain(r, v_w, v_b, a_b),
                               r, off, self._hi)
        return _where(on, ratio, off)

    def ideal_force_per_gain(self, r: Signal, v_w: Signal, v_b: Signal, a_b: Signal) -> Signal:
        """Continuous form: the ideal damper force divided by the gain (sign of ``r`` when on)."""
        raise ValueError(f"{type(self).__name__} has no continuous form")

    def act(self, observation: np.ndarray) -> np.ndarray:
        """``[c_f, c_f, c_r, c_r]`` [N s/m] from one observation: a law of this module through the
        kernel's compiled law (the very function the kernel runs; equal to :meth:`corner_damping`
        bit for bit, tested), a subclass of another law through its own :meth:`corner_damping`."""
        front, rear = _all_signals(observation)
        if self._codes is not None:
            code, form = self._codes
            alpha = self._law_alpha
            (g_f, g_r), (o_f, o_r), lo, hi = self.gain_n_s_per_m, self.off_n_s_per_m, self._lo, self._hi
            c_f = law_corner_damping(code, form, g_f, o_f, alpha, lo, hi, front[0], front[1], front[3])
            c_r = law_corner_damping(code, form, g_r, o_r, alpha, lo, hi, rear[0], rear[1], rear[3])
        else:
            c_f = min(max(self.corner_damping(*front, 0), self._lo), self._hi)
            c_r = min(max(self.corner_damping(*rear, 1), self._lo), self._hi)
        return np.array([c_f, c_f, c_r, c_r])

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """:meth:`act` for many observations at once: (N, n_obs) -> (N, 4) damping [N s/m] (a law of
        this module through the kernel's compiled law, as :meth:`act`)."""
        o = np.asarray(observations, dtype=np.float64)
        columns = []
        for corner, (i_rate, i_wheel, i_accel) in enumerate((_FRONT, _REAR)):
            r, v_w, a_b = (np.ascontiguousarray(o[:, i]) for i in (i_rate, i_wheel, i_accel))
            if self._codes is not None:  # the kernel's compiled law, row by row (as act)
                c = np.empty(len(o))
                law_corner_damping_rows(*self._codes, self.gain_n_s_per_m[corner], self.off_n_s_per_m[corner],
                                        self._law_alpha, self._lo, self._hi, r, v_w, a_b, c)
                columns.append(c)
                continue
            c = np.broadcast_to(self.corner_damping(r, v_w, v_w - r, a_b, corner), r.shape)
            columns.append(np.clip(c, self._lo, self._hi))
        return np.column_stack([columns[0], columns[0], columns[1], columns[1]])

    def kernel_law(self) -> np.ndarray | None:
        """This law as the kernel runs it (:func:`ridegym.physics.laws.law_row`): the same coefficients
        as :meth:`act` from the same observation, bit for bit (tested). None for a subclass that
        is not one of the laws here (its own Python rules then run)."""
        if type(self) not in _KERNEL_CLASSES:
            return None
        return law_row(self.law, self.form, self.gain_n_s_per_m, self.off_n_s_per_m,
                       self._law_alpha, self._lo, self._hi)

    def describe(self) -> dict:
        return {"name": self.key, "gain_n_s_per_m": list(self.gain_n_s_per_m),
                "off_n_s_per_m": list(self.off_n_s_per_m)}


class Skyhook(SemiActiveController):
    """Skyhook: on when ``v_b (v_b - v_w) > 0``; continuous ``c = c_sky v_b / (v_b - v_w)``."""

    law = "skyhook"

    def is_on(self, r: Signal, v_w: Signal, v_b: Signal, a_b: Signal) -> Condition:
        return v_b * (v_b - v_w) > 0.0

    def ideal_force_per_gain(self, r: Signal, v_w: Signal, v_b: Signal, a_b: Signal) -> Signal:
        return -v_b  # c_sky v_b / (v_b - v_w) = c_sky (-v_b) / r


class Groundhook(SemiActiveController):
    """Groundhook: on when ``v_w (v_w - v_b) > 0``; continuous ``c = c_gnd v_w / (v_w - v_b)``."""

    law = "groundhook"

    def is_on(self, r: Signal, v_w: Signal, v_b: Signal, a_b: Signal) -> Condition:
        return v_w * (v_w - v_b) > 0.0

    def ideal_force_per_gain(self, r: Signal, v_w: Signal, v_b: Signal, a_b: Signal) -> Signal:
        return v_w  # c_gnd v_w / (v_w - v_b) = c_gnd v_w / r


class HybridSkyhookGroundhook(SemiActiveController):
    """Hybrid skyhook-groundhook with weight ``alpha`` (1: pure skyhook, 0: pure groundhook).

    Continuous: ``c = G (alpha s_sky (-v_b) + (1 - alpha) s_gnd v_w) / r``, floored at ``c_off``;
    two-state: ``c = alpha c_sky_state + (1 - alpha) c_gnd_state`` (each ``c_on`` or ``c_off``).
    """

    law = "hybrid"

    def __init__(self, gain_n_s_per_m: object = None, off_n_s_per_m: object = None, form: str = "on_off",
                 alpha: float | None = None, damping_range: DampingRange | None = None,
                 gains_path: str | Path = SEMI_ACTIVE_GAINS_PATH) -> None:
        super().__init__(gain_n_s_per_m, off_n_s_per_m, form, damping_range, gains_path, alpha)

    @staticmethod
    def sky_on(v_w: Signal, v_b: Signal) -> Condition:
        return v_b * (v_b - v_w) > 0.0

    @staticmethod
    def ground_on(v_w: Signal, v_b: Signal) -> Condition:
        return v_w * (v_w - v_b) > 0.0

    def is_on(self, r: Signal, v_w: Signal, v_b: Signal, a_b: Signal) -> Condition:
        """On when a half with non-zero weight is on."""
        sky = self.sky_on(v_w, v_b) & (self.alpha > 0.0)
        ground = self.ground_on(v_w, v_b) & (self.alpha < 1.0)
        return sky | ground

    def ideal_force_per_gain(self, r: Signal, v_w: Signal, v_b: Signal, a_b: Signal) -> Signal:
        a = self.alpha
        return (a * _where(self.sky_on(v_w, v_b), -v_b, 0.0)
                + (1.0 - a) * _where(self.ground_on(v_w, v_b), v_w, 0.0))

    def corner_damping(self, r: Signal, v_w: Signal, v_b: Signal, a_b: Signal, corner: int) -> Signal:
        if self.form == "continuous":
            return super().corner_damping(r, v_w, v_b, a_b, corner)
        on, off = self.gain_n_s_per_m[corner], self.off_n_s_per_m[corner]
        a = self.alpha
        return (a * _where(self.sky_on(v_w, v_b), on, off)
                + (1.0 - a) * _where(self.ground_on(v_w, v_b), on, off))

    def describe(self) -> dict:
        return super().describe() | {"alpha": self.alpha}


class AccelerationDrivenDamper(SemiActiveController):
    """ADD (Savaresi et al. 2005): ``c_on`` when ``a_b (v_b - v_w) > 0``, else ``c_off``.

    Two-state only. It acts on the measured body acceleration at the axle point, which includes
    the damper force just applied, so it chatters at the control rate by design.
    """

    law = "add"
    forms = ("on_off",)

    def is_on(self, r: Signal, v_w: Signal, v_b: Signal, a_b: Signal) -> Condition:
        return a_b * (v_b - v_w) > 0.0


_LAW_CLASSES: dict[str, type[SemiActiveController]] = {
    "skyhook": Skyhook, "groundhook": Groundhook, "hybrid": HybridSkyhookGroundhook, "add": AccelerationDrivenDamper}

#: (class, form) of every law and form, by the one name of :data:`ridegym.physics.laws.LAW_KEYS`
SEMI_ACTIVE_LAWS: dict[str, tuple[type[SemiActiveController], str]] = {
    key: (_LAW_CLASSES[law], form) for key, (law, form) in LAW_KEYS.items()}
_KERNEL_CLASSES = tuple(_LAW_CLASSES.values())


# ---------------------------------------------------------------------------- tuning space
def tuning_bounds(key: str, damping_range: DampingRange | None = None) -> list[tuple[float, float]]:
    """Box of the parameter vector :func:`settings_from_vector` reads, for law ``key``.

    Two-state forms: ``[ln c_on_f, ln c_on_r, ln(c_off_f / c_on_f), ln(c_off_r / c_on_r)]`` with
    ``c_off <= c_on`` (so "on" always means firmer); continuous forms: ``[ln gain_f, ln gain_r,
    ln c_off_f, ln c_off_r]``; hybrids append ``alpha`` in [0, 1]. Damping in N s/m.
    """
    if key not in SEMI_ACTIVE_LAWS:
        raise ValueError(f"unknown law {key!r}; known: {sorted(SEMI_ACTIVE_LAWS)}")
    rng = damping_range if damping_range is not None else DampingRange()
    lo, hi = math.log(rng.min_n_s_per_m), math.log(rng.max_n_s_per_m)
    bounds = [(lo, hi), (lo, hi)]
    bounds += [(lo - hi, 0.0)] * 2 if key.endswith("on_off") else [(lo, hi)] * 2
    if key.startswith("hybrid"):
        bounds.append((0.0, 1.0))
    return bounds


def settings_from_vector(key: str, x: np.ndarray, damping_range: DampingRange | None = None) -> dict:
    """Constructor settings (``gain_n_s_per_m``, ``off_n_s_per_m``, hybrids ``alpha``) of a
    parameter vector in the layout of :func:`tuning_bounds`; ``c_off`` floored at ``c_min``."""
    rng = damping_range if damping_range is not None else DampingRange()
    x = np.asarray(x, dtype=np.float64)
    gain = np.exp(x[0:2])
    off = gain * np.exp(x[2:4]) if key.endswith("on_off") else np.exp(x[2:4])
    off = np.maximum(off, rng.min_n_s_per_m)
    settings: dict[str, list[float] | float] = {"gain_n_s_per_m": [float(v) for v in gain],
                                                "off_n_s_per_m": [float(v) for v in off]}
    if key.startswith("hybrid"):
        settings["alpha"] = float(np.clip(x[4], 0.0, 1.0))
    return settings


def passive_like_vector(key: str, front_n_s_per_m: float, rear_n_s_per_m: float,
                        damping_range: DampingRange | None = None) -> np.ndarray:
    """A parameter vector whose controller is (nearly) the passive setting (front, rear): two-state
    forms with ``c_on = c_off``, continuous forms with the minimum gain over that floor."""
    rng = damping_range if damping_range is not None else DampingRange()
    c = [math.log(front_n_s_per_m), math.log(rear_n_s_per_m)]
    if key.endswith("on_off"):
        x = c + [0.0, 0.0]
    else:
        x = [math.log(rng.min_n_s_per_m)] * 2 + c
    if key.startswith("hybrid"):
        x.append(0.5)
    return np.array(x)


def make_law(key: str, settings: dict, damping_range: DampingRange | None = None) -> SemiActiveController:
    """The controller of law ``key`` (e.g. ``"hybrid_continuous"``) with explicit ``settings``."""
    if key not in SEMI_ACTIVE_LAWS:
        raise ValueError(f"unknown law {key!r}; known: {sorted(SEMI_ACTIVE_LAWS)}")
    cls, form = SEMI_ACTIVE_LAWS[key]
    return cls(form=form, damping_range=damping_range, **settings)
