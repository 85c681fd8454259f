"""Vehicle parameters of the 5-DOF motorcycle ride model.

One frozen object, SI units throughout. Defaults are the thesis's Kawasaki ZX-10R superstock
bike (thesis section 4.1). Quantities that follow from others (wheelbase, static loads, sag,
pitch inertia, brake gain...) are properties, never stored, so they cannot drift.

Options documented in ``docs/MODEL.md``:

* ``pitch_inertia_model``: ``"thesis"`` (Iyy = 193, the thesis's sum of the masses, section 4.1),
  ``"point_masses"`` (Iyy = m a b, what the thesis's two point masses imply) or
  ``"radius_of_gyration"`` (Iyy = m k^2 with ``pitch_radius_of_gyration_m``).
* ``bank_model``: ``"thesis"`` (spring terms scaled by cos(bank), Eq 4-46 to 4-51) or
  ``"load_factor"`` (steady turn: in-plane load factor 1/cos(bank), road projected by cos(bank)).
* ``caster_projection``: fork rates projected onto the wheel by cos^2(caster) when True.
* brake disc and pad-face counts (Eq 4-52 as printed counts both faces of one disc).
* ``spring_model``: ``"seated"`` (a coil spring rests on its seat: it pushes or carries nothing,
  never pulls) or ``"thesis"`` (the linear law ``K (sag + travel)`` of Eq 4-46 to 4-51, which pulls
  once the wheel extends past the spring's free length).
* ``front_spring_preload_m`` / ``rear_spring_preload_m``: the spring's compression at full
  extension. ``None`` keeps the thesis's geometry (top-out ``*_rebound_limit_m`` above the static
  ride height, the free length ``sag`` above it); a number places the top-out ``sag - preload``
  above the static ride height, and the top-out stop carries the spring's remaining force there.
* ``brake_pro_dive``: the brake force's component along the inclined fork, ``F_bf tan(caster)``
  in wheel-travel terms, compresses the fork (absent from the thesis).
* ``tyre_contact``: ``"point"`` (the thesis) or ``"enveloping"`` (the road seen through a
  contact patch of ``tyre_contact_length_m``, :func:`ridegym.physics.roads.envelope_road`).
* ``tyre_relaxation_length_m``, ``tyre_friction_load_sensitivity``: the tyre's relaxation length
  and the load sensitivity of its friction, read by the ``"capacity"`` grip measure alone
  (:mod:`ridegym.physics.metrics`); the motion does not depend on them.

:meth:`VehicleParams.preset` gives named parameter sets: ``"thesis"`` (the defaults) and
``"knock_hill_2013"`` (calibrated to the thesis's logged brake dive, docs/MODEL.md section 11).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from ridegym.core.checks import is_integer, is_number, is_real, python_number

__all__ = ["VehicleParams", "PITCH_INERTIA_MODELS", "BANK_MODELS", "SPRING_MODELS", "TYRE_CONTACTS", "PRESETS"]

PITCH_INERTIA_MODELS = ("thesis", "point_masses", "radius_of_gyration")
BANK_MODELS = ("thesis", "load_factor")
SPRING_MODELS = ("seated", "thesis")
TYRE_CONTACTS = ("point", "enveloping")

# Knock Hill 2013 logged-dive calibration (docs/MODEL.md section 11; fitted by
# ``python -m ridegym.agents.calibration``): the fork rate along its axis that puts the braking scenario's
# 12 bar hold at the logged 105-110 mm of fork travel, with the fork's inclination (caster
# projection) and the brake force's pro-dive component along the fork switched on.
KNOCK_HILL_FORK_SCALE = 0.1826  # fitted: 0.18261 (fork rates 7.06 + 7.43 kN/m along the fork)


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of the ride model (SI units; defaults: thesis section 4.1, ZX-10R).

    Construct with keyword overrides, e.g. ``VehicleParams(rear_spring_n_per_m=90_000.0)``;
    invalid values raise :class:`ValueError` naming the field.
    """

    # --- masses and geometry (thesis 4.1) ---
    sprung_mass_kg: float = 160.0  # mt [kg]
    front_unsprung_mass_kg: float = 18.0  # mfu [kg]
    rear_unsprung_mass_kg: float = 15.0  # mru [kg]
    cog_to_front_axle_m: float = 0.6  # a [m]
    cog_to_rear_axle_m: float = 0.8  # b [m]
    cog_height_m: float = 0.8  # h [m]
    caster_angle_deg: float = 24.0  # eps [deg], used only with caster_projection
    pitch_inertia_model: str = "thesis"
    thesis_pitch_inertia_kg_m2: float = 193.0  # "ms + mfu + mru" as the thesis set it [kg m^2]
    pitch_radius_of_gyration_m: float = 0.55  # k [m] for pitch_inertia_model="radius_of_gyration"
    gravity_m_per_s2: float = 9.81  # g [m/s^2]

    # --- suspension (thesis 4.1) ---
    fork_spring_left_n_per_m: float = 38_640.0  # Kfs1 [N/m]
    fork_spring_right_n_per_m: float = 40_674.0  # Kfs2 [N/m]
    rear_spring_n_per_m: float = 100_000.0  # Krs [N/m]
    caster_projection: bool = False
    # travel limits measured from the static ride height at zero bank [m]
    front_compression_limit_m: float = 0.100  # Zfclimit
    front_rebound_limit_m: float = 0.028  # Zfrlimit
    # rear limits are not in the thesis: ZX-10R published rear wheel travel 125 mm, split
    # 97 mm compression / 28 mm rebound (the front's rebound allowance)
    rear_compression_limit_m: float = 0.097
    rear_rebound_limit_m: float = 0.028
    # bump stop and top-out: soft spring, large damping, never pulls (thesis section 5)
    bump_stop_stiffness_n_per_m: float = 100_000.0
    bump_stop_damping_n_s_per_m: float = 8_000.0
    spring_model: str = "seated"
    front_spring_preload_m: float | None = None  # compression at full extension [m]; None: thesis geometry
    rear_spring_preload_m: float | None = None

    # --- tyres (thesis 4.1): linear spring and damper, no tension ---
    front_tyre_stiffness_n_per_m: float = 400_000.0  # Kfu
    front_tyre_damping_n_s_per_m: float = 300.0  # Cfu
    rear_tyre_stiffness_n_per_m: float = 300_000.0  # Kru
    rear_tyre_damping_n_s_per_m: float = 350.0  # Cru
    front_tyre_width_mm: float = 120.0  # 120/70 R17
    front_tyre_aspect_pct: float = 70.0
    front_rim_diameter_in: float = 17.0
    road_friction_coefficient: float = 0.97  # muground: recorded, not applied (MODEL.md)
    tyre_contact: str = "point"
    # contact patch length along the road [m] for tyre_contact="enveloping": a sport tyre at its
    # static load carries a patch of roughly 0.08-0.12 m (docs/MODEL.md section 12)
    tyre_contact_length_m: float = 0.1
    # --- tyre grip (docs/MODEL.md section 3): read by the "capacity" grip measure alone, never by
    # the motion. Relaxation length sigma of the force the tyre builds after a load change [m]: a
    # typical figure for a sport motorcycle tyre (0.1-0.3 m in the textbooks), not a measurement of
    # this tyre; 0: the capacity follows the load at once (the point contact)
    tyre_relaxation_length_m: float = 0.2
    # load sensitivity k_mu of the friction, mu = mu0 (1 + k_mu (Fz - Fz0) / Fz0) with Fz0 the
    # wheel's static load (Pacejka's pDy2 / pDy1 form; typical -0.05 to -0.2); 0: constant friction
    tyre_friction_load_sensitivity: float = -0.1

    # --- brakes (thesis Eq 4-52) ---
    brake_piston_diameters_m: tuple[float, ...] = (0.027, 0.027)  # dp1, dp2 [m]
    brake_disc_outer_diameter_m: float = 0.32  # ddisc [m]
    brake_pad_radial_depth_m: float = 0.06  # hpad [m]
    brake_pad_offset_m: float = 0.0  # gpad [m]
    brake_pad_friction: float = 0.35  # mupad [-]
    front_brake_discs: int = 2  # ZX-10R: two front discs (Eq 4-52 as printed counts one)
    pad_faces_per_disc: int = 2  # a caliper clamps both faces (Eq 4-52's 2 pi term)
    brake_pro_dive: bool = False  # fork-axis component of the brake force (not in the thesis)

    # --- bank model ---
    bank_model: str = "thesis"

    def __post_init__(self) -> None:
        positive = (
            "sprung_mass_kg", "front_unsprung_mass_kg", "rear_unsprung_mass_kg",
            "cog_to_front_axle_m", "cog_to_rear_axle_m", "cog_height_m",
            "thesis_pitch_inertia_kg_m2", "pitch_radius_of_gyration_m", "gravity_m_per_s2",
            "fork_spring_left_n_per_m", "fork_spring_right_n_per_m", "rear_spring_n_per_m",
            "front_compression_limit_m", "front_rebound_limit_m", "rear_compression_limit_m",
            "rear_rebound_limit_m", "front_tyre_stiffness_n_per_m", "rear_tyre_stiffness_n_per_m",
            "front_tyre_width_mm", "front_tyre_aspect_pct", "front_rim_diameter_in",
            "brake_disc_outer_diameter_m", "brake_pad_radial_depth_m", "brake_pad_friction",
            "tyre_contact_length_m",
        )
        non_negative = (
            "bump_stop_stiffness_n_per_m", "bump_stop_damping_n_s_per_m",
            "front_tyre_damping_n_s_per_m", "rear_tyre_damping_n_s_per_m",
            "brake_pad_offset_m", "road_friction_coefficient", "tyre_relaxation_length_m",
        )
        for f in fields(self):
            value = getattr(self, f.name)
            if (f.name in positive or f.name in non_negative
                    or f.name in ("caster_angle_deg", "tyre_friction_load_sensitivity")):
                if not is_real(value):
                    raise ValueError(f"{f.name} must be a number, got {value!r}")
                if not is_number(value):
                    raise ValueError(f"{f.name} must be finite, got {value!r}")
                if f.name in positive and value <= 0:
                    raise ValueError(f"{f.name} must be > 0, got {value!r}")
                if f.name in non_negative and value < 0:
                    raise ValueError(f"{f.name} must be >= 0, got {value!r}")
        if not 0.0 <= self.caster_angle_deg < 60.0:
            raise ValueError(f"caster_angle_deg must be in [0, 60), got {self.caster_angle_deg!r}")
        if self.tyre_relaxation_length_m > 2.0:
            raise ValueError(f"tyre_relaxation_length_m must be in [0, 2] m, got {self.tyre_relaxation_length_m!r}")
        if not -0.5 <= self.tyre_friction_load_sensitivity <= 0.0:
            raise ValueError("tyre_friction_load_sensitivity must be in [-0.5, 0] (friction falls with load), "
                             f"got {self.tyre_friction_load_sensitivity!r}")
        if self.pitch_inertia_model not in PITCH_INERTIA_MODELS:
            raise ValueError(
                f"pitch_inertia_model must be one of {PITCH_INERTIA_MODELS}, "
                f"got {self.pitch_inertia_model!r}"
            )
        if self.bank_model not in BANK_MODELS:
            raise ValueError(f"bank_model must be one of {BANK_MODELS}, got {self.bank_model!r}")
        if self.spring_model not in SPRING_MODELS:
            raise ValueError(f"spring_model must be one of {SPRING_MODELS}, got {self.spring_model!r}")
        if self.tyre_contact not in TYRE_CONTACTS:
            raise ValueError(f"tyre_contact must be one of {TYRE_CONTACTS}, got {self.tyre_contact!r}")
        for name in ("caster_projection", "brake_pro_dive"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        defaults = {f.name: f.default for f in fields(self)}
        for corner in ("front", "rear"):
            preload = getattr(self, f"{corner}_spring_preload_m")
            if preload is None:
                continue
            if not is_number(preload):
                raise ValueError(f"{corner}_spring_preload_m must be a finite number or None, got {preload!r}")
            limit = f"{corner}_rebound_limit_m"
            if getattr(self, limit) != defaults[limit]:
                raise ValueError(f"give {corner}_spring_preload_m or {limit}, not both: a preload places the top-out")
            sag = getattr(self, f"{corner}_sag_m")
            if not 0.0 <= preload < sag:
                raise ValueError(
                    f"{corner}_spring_preload_m must be in [0, sag = {sag:.4f} m) so that the bike sits off its "
                    f"top-out, got {preload!r}"
                )
        if self.brake_pad_radial_depth_m >= self.brake_disc_outer_diameter_m / 2:
            raise ValueError(
                "brake_pad_radial_depth_m must be smaller than the disc radius "
                f"({self.brake_disc_outer_diameter_m / 2} m), got {self.brake_pad_radial_depth_m!r}"
            )
        if self.brake_effective_radius_m <= 0:
            raise ValueError("brake_pad_offset_m leaves no effective brake radius")
        if not isinstance(self.brake_piston_diameters_m, (tuple, list)) or not self.brake_piston_diameters_m or any(
            not is_number(d) or d <= 0 for d in self.brake_piston_diameters_m
        ):
            raise ValueError(
                f"brake_piston_diameters_m must be positive numbers, got {self.brake_piston_diameters_m!r}"
            )
        for name in ("front_brake_discs", "pad_faces_per_disc"):
            value = getattr(self, name)
            if not is_integer(value) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if self.brake_pad_friction > 1.5:
            raise ValueError(f"brake_pad_friction must be <= 1.5, got {self.brake_pad_friction!r}")
        if self.sprung_mass_kg < self.front_unsprung_mass_kg + self.rear_unsprung_mass_kg:
            raise ValueError("sprung_mass_kg must exceed the sum of the unsprung masses")
        # numpy scalars kept as Python numbers: a bike given in float32 then computes (sag, loads, the
        # kernel's parameters) in float64 like the same bike given in Python floats
        for f in fields(self):
            if is_real(getattr(self, f.name)):
                object.__setattr__(self, f.name, python_number(getattr(self, f.name)))
        pistons = self.brake_piston_diameters_m
        object.__setattr__(self, "brake_piston_diameters_m", type(pistons)(python_number(d) for d in pistons))

    def replace(self, **changes: Any) -> VehicleParams:
        """Return a copy with ``changes`` applied (validated)."""
        return replace(self, **changes)

    # ---------------------------------------------------------------- derived geometry
    @property
    def wheelbase_m(self) -> float:
        """L = a + b [m]."""
        return self.cog_to_front_axle_m + self.cog_to_rear_axle_m

    @property
    def total_mass_kg(self) -> float:
        """mt + mfu + mru [kg] (the mass the brake force decelerates)."""
        return self.sprung_mass_kg + self.front_unsprung_mass_kg + self.rear_unsprung_mass_kg

    @property
    def pitch_inertia_kg_m2(self) -> float:
        """Iyy [kg m^2] by ``pitch_inertia_model`` (docs/MODEL.md section 2)."""
        if self.pitch_inertia_model == "thesis":
            return self.thesis_pitch_inertia_kg_m2
        if self.pitch_inertia_model == "point_masses":
            return self.sprung_mass_kg * self.cog_to_front_axle_m * self.cog_to_rear_axle_m
        return self.sprung_mass_kg * self.pitch_radius_of_gyration_m**2

    # ---------------------------------------------------------------- wheel rates
    @property
    def caster_factor(self) -> float:
        """cos^2(caster) when fork rates are projected onto the wheel, else 1."""
        if not self.caster_projection:
            return 1.0
        return math.cos(math.radians(self.caster_angle_deg)) ** 2

    @property
    def front_spring_n_per_m(self) -> float:
        """Kfseff = Kfs1 + Kfs2 [N/m] as a wheel rate."""
        return (self.fork_spring_left_n_per_m + self.fork_spring_right_n_per_m) * self.caster_factor

    @property
    def front_topout_m(self) -> float:
        """Rebound travel from the static ride height to full extension [m]: ``front_rebound_limit_m``,
        or ``sag - preload`` when a preload is given."""
        if self.front_spring_preload_m is None:
            return self.front_rebound_limit_m
        return self.front_sag_m - self.front_spring_preload_m

    @property
    def rear_topout_m(self) -> float:
        """Rebound travel from the static ride height to full extension [m] (as the front)."""
        if self.rear_spring_preload_m is None:
            return self.rear_rebound_limit_m
        return self.rear_sag_m - self.rear_spring_preload_m

    @property
    def front_preload_at_topout_m(self) -> float:
        """The front spring's compression at full extension [m] (negative: it leaves its seat that
        far before the top-out, as in the thesis's geometry)."""
        return self.front_sag_m - self.front_topout_m

    @property
    def rear_preload_at_topout_m(self) -> float:
        return self.rear_sag_m - self.rear_topout_m

    @property
    def pro_dive_factor(self) -> float:
        """Fork compression force per newton of front brake force, in wheel-travel terms:
        ``tan(caster)`` with ``brake_pro_dive`` (virtual work of the rearward contact force on an
        axle that moves up and back along the fork), else 0."""
        return math.tan(math.radians(self.caster_angle_deg)) if self.brake_pro_dive else 0.0

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> VehicleParams:
        """A named parameter set (:data:`PRESETS`) with keyword overrides."""
        if name not in PRESETS:
            raise ValueError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
        return cls(**(PRESETS[name] | overrides))

    # ---------------------------------------------------------------- static state
    @property
    def front_static_spring_force_n(self) -> float:
        """Sprung weight on the front spring at rest: mt g b / L [N]."""
        return self.sprung_mass_kg * self.gravity_m_per_s2 * self.cog_to_rear_axle_m / self.wheelbase_m

    @property
    def rear_static_spring_force_n(self) -> float:
        """Sprung weight on the rear spring at rest: mt g a / L [N]."""
        return self.sprung_mass_kg * self.gravity_m_per_s2 * self.cog_to_front_axle_m / self.wheelbase_m

    @property
    def front_static_tyre_load_n(self) -> float:
        """Front contact force at rest [N]."""
        return self.front_static_spring_force_n + self.front_unsprung_mass_kg * self.gravity_m_per_s2

    @property
    def rear_static_tyre_load_n(self) -> float:
        """Rear contact force at rest [N]."""
        return self.rear_static_spring_force_n + self.rear_unsprung_mass_kg * self.gravity_m_per_s2

    @property
    def front_sag_m(self) -> float:
        """Static compression of the front spring from its free length [m]."""
        return self.front_static_spring_force_n / self.front_spring_n_per_m

    @property
    def rear_sag_m(self) -> float:
        """Static compression of the rear spring from its free length [m]."""
        return self.rear_static_spring_force_n / self.rear_spring_n_per_m

    @property
    def front_tyre_static_deflection_m(self) -> float:
        return self.front_static_tyre_load_n / self.front_tyre_stiffness_n_per_m

    @property
    def rear_tyre_static_deflection_m(self) -> float:
        return self.rear_static_tyre_load_n / self.rear_tyre_stiffness_n_per_m

    # ---------------------------------------------------------------- brakes
    @property
    def front_tyre_rolling_radius_m(self) -> float:
        """R = (width * aspect/100 * 2 + rim * 25.4) / 2000 [m] (Eq 4-52 denominator, 25.4 mm/in)."""
        return (
            self.front_tyre_width_mm * self.front_tyre_aspect_pct / 100.0 * 2.0
            + self.front_rim_diameter_in * 25.4
        ) / 2000.0

    @property
    def brake_effective_radius_m(self) -> float:
        """(ddisc - hpad) / 2 - gpad [m] (Eq 4-52)."""
        return (self.brake_disc_outer_diameter_m - self.brake_pad_radial_depth_m) / 2.0 - self.brake_pad_offset_m

    @property
    def brake_piston_area_m2(self) -> float:
        """Area of the pistons pressing one pad face: sum of pi d^2 / 4 [m^2]."""
        return sum(math.pi * d * d / 4.0 for d in self.brake_piston_diameters_m)

    @property
    def brake_force_per_bar_n(self) -> float:
        """Front brake force at the contact patch per bar of line pressure [N/bar] (Eq 4-52).

        ``1e5 * A * mupad * r_eff * discs * faces / R``. The printed equation's piston term
        ``2 pi (dp1^2/4 + dp2^2/4)`` is twice the piston area, i.e. it counts the two faces of one
        disc; the ZX-10R has two front discs, so the default (2 discs x 2 faces) is twice the
        printed force. ``front_brake_discs=1`` reproduces the printed value.
        """
        faces = self.front_brake_discs * self.pad_faces_per_disc
        return 1e5 * self.brake_piston_area_m2 * self.brake_pad_friction * self.brake_effective_radius_m * faces / (
            self.front_tyre_rolling_radius_m
        )

    @property
    def brake_load_transfer_per_bar_n(self) -> float:
        """Load moved from rear to front per bar: F_bf h / (a + b) [N/bar] (Eq 4-48, 4-49)."""
        return self.brake_force_per_bar_n * self.cog_height_m / self.wheelbase_m


PRESETS: dict[str, dict[str, Any]] = {
    "thesis": {},
    # thesis parameters except: the fork rates read as rates along the fork axis (projected onto
    # the wheel by cos^2 of the 24 deg caster), the brake force's pro-dive component on, and the two
    # fork springs scaled by one fitted factor (the one number the logged dive pins down)
    "knock_hill_2013": dict(
        caster_projection=True,
        brake_pro_dive=True,
        fork_spring_left_n_per_m=38_640.0 * KNOCK_HILL_FORK_SCALE,
        fork_spring_right_n_per_m=40_674.0 * KNOCK_HILL_FORK_SCALE,
    ),
}
