"""RideSettings: the simulation settings every entry point accepts, validated once.

The engine, the env and the vector env (through :class:`ridegym.envs.episodes.EnvSettings`, which
extends this class with the episode's own settings), :func:`ridegym.simulate`, the optimiser and
the benchmark all take one of these, or keyword overrides of its fields. Each setting has one
valid range, stated here and nowhere else.

============== ================================================================= ==============
setting        meaning                                                           range
============== ================================================================= ==============
params         :class:`~ridegym.physics.params.VehicleParams`                             -
physics_hz     integration rate [Hz] (thesis 4.9: 10 kHz)                        [1000, 200000]
control_hz     rate at which the damping command may change [Hz]                 [1, physics_hz],
                                                                                 dividing it
damper_delay_s damper delay [s] (thesis 4.9: 0.003), whole physics steps          [0, 0.05]
delay_model    ``"command"`` (default), ``"thesis"`` or ``"hydraulic"``          MODEL.md 10
valve_lag_s    first-order time constant of the damping valve [s] (0: none)      [0, 0.1]
damping_range  :class:`~ridegym.physics.actions.DampingRange` of the command              -
observation    ``"sensors"`` or ``"full"`` (:mod:`ridegym.physics.observation`)          -
grip_measure   ``"thesis"`` (default: the index of 4.6.1) or ``"capacity"``      MODEL.md 8
============== ================================================================= ==============

Delay models (docs/MODEL.md section 10): ``"thesis"`` feeds the damper the travel rate of
``damper_delay_s`` ago (the thesis's form, which injects energy above a critical damping and is
kept to reproduce the thesis); ``"command"`` applies a commanded coefficient ``damper_delay_s``
late while the force uses the present travel rate (a real semi-active valve: a constant damping
is unchanged by any delay); ``"hydraulic"`` puts the valve's coefficient ``C`` in series with a
fixed stiffness ``k_s`` (the oil's and the mounts' compliance, a Maxwell element, passive for any
command): its time constant ``C / k_s`` is ``damper_delay_s`` at
:data:`HYDRAULIC_REFERENCE_DAMPING_N_S_PER_M` (:attr:`RideSettings.hydraulic_series_stiffness_n_per_m`),
longer for harder damping. The default is ``"command"``: it is the physical form, and a control
design on the thesis's form learns to exploit its energy injection.

Grip measures (docs/MODEL.md section 8): ``"thesis"`` is the grip index of thesis 4.6.1 (the RMS of
the point-contact load about its mean); ``"capacity"`` the force capacity the tyres keep (their load
relaxed in travelled distance, through the load-sensitive friction) relative to their static
capacity, averaged over the ride, with its worst 1 % beside it. The measure sets the episode
metrics, the env's reward terms, the score and what the optimiser maximises; every output names it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, ClassVar, Self

from ridegym.core.checks import is_number
from ridegym.physics.actions import DampingRange
from ridegym.physics.dynamics import DELAY_MODELS, GRIP_MEASURES
from ridegym.physics.metrics import check_grip_measure
from ridegym.physics.params import VehicleParams

__all__ = ["delay_label", "parse_delay_label", "RideSettings", "DELAY_MODELS", "DEFAULT_DELAY_MODEL", "is_number",
           "HYDRAULIC_REFERENCE_DAMPING_N_S_PER_M", "GRIP_MEASURES", "DEFAULT_GRIP_MEASURE"]

DEFAULT_DELAY_MODEL = "command"
# the damping at which the hydraulic model's time constant C / k_s is the configured delay: the mean
# of the thesis's base compression and rebound coefficients (2500 / 3000 N s/m, thesis 4.1)
HYDRAULIC_REFERENCE_DAMPING_N_S_PER_M = 2750.0
DEFAULT_GRIP_MEASURE = "thesis"
OBSERVATIONS = ("sensors", "full")


@dataclass(frozen=True)
class RideSettings:
    """Simulation settings (module table); invalid values raise ValueError naming the field."""

    #: the allowed values of the fields that have a fixed set (command-line choices, :mod:`ridegym.core.field_flags`)
    FIELD_CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {"delay_model": DELAY_MODELS, "observation": OBSERVATIONS,
                                                           "grip_measure": GRIP_MEASURES}
    params: VehicleParams = field(default_factory=VehicleParams)
    physics_hz: float = 10_000
    control_hz: float = 100
    damper_delay_s: float = 0.0
    delay_model: str = DEFAULT_DELAY_MODEL
    valve_lag_s: float = 0.0
    damping_range: DampingRange = field(default_factory=DampingRange)
    observation: str = "sensors"
    grip_measure: str = DEFAULT_GRIP_MEASURE

    def __post_init__(self) -> None:
        if not isinstance(self.params, VehicleParams):
            raise ValueError(f"params must be a VehicleParams, got {type(self.params).__name__}")
        if not isinstance(self.damping_range, DampingRange):
            raise ValueError(f"damping_range must be a DampingRange, got {type(self.damping_range).__name__}")
        physics_hz, control_hz = self.physics_hz, self.control_hz
        if not is_number(physics_hz) or not 1_000 <= physics_hz <= 200_000:
            raise ValueError(f"physics_hz must be in [1000, 200000] Hz, got {physics_hz!r}")
        if not is_number(control_hz) or not 1 <= control_hz <= physics_hz:
            raise ValueError(f"control_hz must be in [1, physics_hz = {physics_hz}] Hz, got {control_hz!r}")
        ratio = physics_hz / control_hz
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(
                f"control_hz ({control_hz}) must divide physics_hz ({physics_hz}) into a whole number of substeps"
            )
        delay = self.damper_delay_s
        if not is_number(delay) or not 0.0 <= delay <= 0.05:
            raise ValueError(f"damper_delay_s must be in [0, 0.05] s, got {delay!r}")
        delay_steps = delay * physics_hz
        if delay > 0 and delay_steps < 1.0 - 1e-9:
            raise ValueError(f"damper_delay_s ({delay}) is shorter than the physics step ({1 / physics_hz} s)")
        if abs(delay_steps - round(delay_steps)) > 1e-6:
            raise ValueError(f"damper_delay_s ({delay}) must be a whole number of physics steps (1/{physics_hz} s)")
        if self.delay_model not in DELAY_MODELS:
            raise ValueError(f"delay_model must be one of {DELAY_MODELS}, got {self.delay_model!r}")
        if not is_number(self.valve_lag_s) or not 0.0 <= self.valve_lag_s <= 0.1:
            raise ValueError(f"valve_lag_s must be in [0, 0.1] s, got {self.valve_lag_s!r}")
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {self.observation!r}")
        check_grip_measure(self.grip_measure)

    # ------------------------------------------------------------------ derived
    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.physics_hz / self.control_hz))

    @property
    def dt_s(self) -> float:
        """Physics step [s]."""
        return 1.0 / self.physics_hz

    @property
    def delay_steps(self) -> int:
        """The delay in physics steps."""
        return int(round(self.damper_delay_s * self.physics_hz))

    @property
    def valve_alpha(self) -> float:
        """Per-substep factor of the first-order valve lag (1: none)."""
        return 1.0 if self.valve_lag_s == 0 else 1.0 - math.exp(-self.dt_s / self.valve_lag_s)

    @property
    def hydraulic_series_stiffness_n_per_m(self) -> float:
        """The hydraulic model's fixed series stiffness ``k_s`` [N/m] (a wheel rate, both corners):
        :data:`HYDRAULIC_REFERENCE_DAMPING_N_S_PER_M` over ``damper_delay_s``, so the time constant
        ``C / k_s`` is the delay at the reference damping (917 kN/m at 3 ms); ``inf`` (no series
        compliance) for no delay or another delay model."""
        if self.delay_model != "hydraulic" or self.damper_delay_s == 0:
            return math.inf
        return HYDRAULIC_REFERENCE_DAMPING_N_S_PER_M / self.damper_delay_s

    @property
    def delay_label(self) -> str:
        """e.g. ``"3 ms command"`` or ``"0 ms"``: how figures name the delay they used."""
        ms = f"{self.damper_delay_s * 1e3:g} ms"
        return ms if self.damper_delay_s == 0 else f"{ms} {self.delay_model}"

    def ride_settings(self) -> RideSettings:
        """The simulation part alone (a subclass drops its own fields)."""
        return RideSettings(**{f.name: getattr(self, f.name) for f in fields(RideSettings)})

    def replace(self, **changes: Any) -> Self:
        """A copy with ``changes`` (validated)."""
        return replace(self, **changes)

    @classmethod
    def resolve(cls, settings: RideSettings | None = None, **overrides: Any) -> RideSettings:
        """``settings`` (default: the defaults) with keyword overrides; None values are ignored."""
        known = {f.name for f in fields(RideSettings)}
        unknown = set(overrides) - known
        if unknown:
            raise ValueError(f"unknown setting(s) {sorted(unknown)}; known: {sorted(known)}")
        given = {k: v for k, v in overrides.items() if v is not None}
        if settings is None:
            return RideSettings(**given)
        if not isinstance(settings, RideSettings):
            raise ValueError(f"settings must be a RideSettings, got {type(settings).__name__}")
        return replace(settings, **given) if given else settings


def delay_label(delay_ms: float, delay_model: str) -> str:
    """How tables and plots name a delay configuration: ``"0 ms"``, ``"3 ms thesis"``, ``"3 ms command"``."""
    return f"{delay_ms:g} ms" if delay_ms == 0 else f"{delay_ms:g} ms {delay_model}"


def parse_delay_label(label: str) -> tuple[int, str]:
    """The inverse of :func:`delay_label`: ``(delay_ms, delay_model)``."""
    parts = label.split()
    return int(float(parts[0])), (parts[2] if len(parts) > 2 else DEFAULT_DELAY_MODEL)
