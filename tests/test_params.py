"""VehicleParams: thesis defaults (section 4.1), derived quantities, validation.

Expected numbers are written out by hand from the thesis's parameter list
(docs/MODEL.md section 11) rather than recomputed through the properties under test.
"""

import math

import pytest

from ridegym.physics.params import VehicleParams

P = VehicleParams()


# ----------------------------------------------------------------------------- defaults
@pytest.mark.parametrize(
    ("field", "thesis_value"),
    [
        ("sprung_mass_kg", 160.0),  # mt
        ("front_unsprung_mass_kg", 18.0),  # mfu
        ("rear_unsprung_mass_kg", 15.0),  # mru
        ("cog_to_front_axle_m", 0.6),  # a
        ("cog_to_rear_axle_m", 0.8),  # b
        ("cog_height_m", 0.8),  # h
        ("caster_angle_deg", 24.0),  # eps
        ("thesis_pitch_inertia_kg_m2", 193.0),  # "ms + mfu + mru"
        ("fork_spring_left_n_per_m", 38_640.0),  # Kfs1
        ("fork_spring_right_n_per_m", 40_674.0),  # Kfs2
        ("rear_spring_n_per_m", 100_000.0),  # Krs
        ("front_compression_limit_m", 0.100),  # Zfclimit
        ("front_rebound_limit_m", 0.028),  # Zfrlimit
        ("front_tyre_stiffness_n_per_m", 400_000.0),  # Kfu
        ("front_tyre_damping_n_s_per_m", 300.0),  # Cfu
        ("rear_tyre_stiffness_n_per_m", 300_000.0),  # Kru
        ("rear_tyre_damping_n_s_per_m", 350.0),  # Cru
        ("front_tyre_width_mm", 120.0),  # 120/70 R17
        ("front_tyre_aspect_pct", 70.0),
        ("front_rim_diameter_in", 17.0),
        ("road_friction_coefficient", 0.97),  # muground
        ("brake_piston_diameters_m", (0.027, 0.027)),  # dp1, dp2
        ("brake_disc_outer_diameter_m", 0.32),  # ddisc
        ("brake_pad_radial_depth_m", 0.06),  # hpad
        ("brake_pad_offset_m", 0.0),  # gpad
        ("brake_pad_friction", 0.35),  # mupad
        ("front_brake_discs", 2),
        ("pad_faces_per_disc", 2),
        ("pitch_inertia_model", "thesis"),
        ("bank_model", "thesis"),
        ("caster_projection", False),
    ],
)
def test_default_is_thesis_value(field, thesis_value):
    assert getattr(P, field) == thesis_value


def test_effective_fork_rate_is_sum_of_legs():
    assert P.front_spring_n_per_m == pytest.approx(79_314.0, rel=1e-12)  # Kfseff


# ----------------------------------------------------------------------------- derived values
def test_wheelbase_and_total_mass():
    assert P.wheelbase_m == pytest.approx(1.4, rel=1e-12)
    assert P.total_mass_kg == pytest.approx(193.0, rel=1e-12)


def test_static_loads():
    g = 9.81
    # sprung weight split by the lever rule, plus each wheel's own weight
    front_spring = 160.0 * g * 0.8 / 1.4  # 896.914 N
    rear_spring = 160.0 * g * 0.6 / 1.4  # 672.686 N
    assert P.front_static_spring_force_n == pytest.approx(front_spring, rel=1e-12)
    assert P.rear_static_spring_force_n == pytest.approx(rear_spring, rel=1e-12)
    assert P.front_static_tyre_load_n == pytest.approx(front_spring + 18.0 * g, rel=1e-12)  # 1073.49 N
    assert P.rear_static_tyre_load_n == pytest.approx(rear_spring + 15.0 * g, rel=1e-12)  # 819.84 N
    assert P.front_static_tyre_load_n + P.rear_static_tyre_load_n == pytest.approx(193.0 * g, rel=1e-12)


def test_sags_and_tyre_deflections():
    assert P.front_sag_m == pytest.approx(896.9142857142857 / 79_314.0, rel=1e-9)  # 11.31 mm
    assert P.rear_sag_m == pytest.approx(672.6857142857143 / 100_000.0, rel=1e-9)  # 6.73 mm
    assert P.front_tyre_static_deflection_m == pytest.approx(1073.4942857142857 / 400_000.0, rel=1e-9)
    assert P.rear_tyre_static_deflection_m == pytest.approx(819.8357142857143 / 300_000.0, rel=1e-9)


def test_rolling_radius_uses_25_4_mm_per_inch():
    # (120 * 0.70 * 2 + 17 * 25.4) / 2000 = (168 + 431.8) / 2000
    assert P.front_tyre_rolling_radius_m == pytest.approx(0.2999, rel=1e-12)


def test_brake_force_per_bar_eq_4_52_by_hand():
    # Eq 4-52 as printed, per bar: 1e5 * 2 pi (dp1^2/4 + dp2^2/4) * mupad * ((ddisc - hpad)/2 - gpad) / R.
    # 2 pi (d^2/4 + d^2/4) is twice the area of the two pistons on one side of the caliper: both pad
    # faces of one disc. The ZX-10R has two front discs: twice the printed force, over R = 0.2999 m.
    piston_term = 2.0 * math.pi * (0.027**2 / 4.0 + 0.027**2 / 4.0)  # 2.29022e-3 m^2
    one_disc_torque = 1e5 * piston_term * 0.35 * ((0.32 - 0.06) / 2.0 - 0.0)  # 10.4205 N m per bar
    expected = 2 * one_disc_torque / 0.2999  # 69.49 N/bar
    assert P.brake_effective_radius_m == pytest.approx(0.13, rel=1e-12)
    assert P.brake_force_per_bar_n == pytest.approx(expected, rel=1e-12)
    assert P.brake_force_per_bar_n == pytest.approx(69.49, abs=0.01)
    assert P.brake_load_transfer_per_bar_n == pytest.approx(expected * 0.8 / 1.4, rel=1e-12)  # 39.71 N/bar


def test_brake_force_counts_scale_linearly():
    one_disc = VehicleParams(front_brake_discs=1)
    one_face = VehicleParams(front_brake_discs=1, pad_faces_per_disc=1)
    assert P.brake_force_per_bar_n == pytest.approx(2 * one_disc.brake_force_per_bar_n, rel=1e-12)
    assert one_disc.brake_force_per_bar_n == pytest.approx(2 * one_face.brake_force_per_bar_n, rel=1e-12)


def test_one_disc_reproduces_the_printed_430_n():
    # the thesis's own number: one disc and its 24.5 mm/in typo give "about 430 N at 12 bar"
    # (docs/MODEL.md section 7); with the typo corrected (R 0.29225 -> 0.2999 m) the force drops by 2.6 %
    one_disc = VehicleParams(front_brake_discs=1)
    printed_radius = (120 * 0.7 * 2 + 17 * 24.5) / 2000.0  # 0.29225 m
    assert 12 * one_disc.brake_force_per_bar_n * 0.2999 / printed_radius == pytest.approx(427.9, abs=0.5)
    assert 12 * one_disc.brake_force_per_bar_n == pytest.approx(417.0, abs=0.5)


@pytest.mark.parametrize(
    ("model", "expected"),
    [("thesis", 193.0), ("point_masses", 160.0 * 0.6 * 0.8), ("radius_of_gyration", 160.0 * 0.55**2)],
)
def test_pitch_inertia_options(model, expected):
    assert VehicleParams(pitch_inertia_model=model).pitch_inertia_kg_m2 == pytest.approx(expected, rel=1e-12)


def test_radius_of_gyration_is_used():
    p = VehicleParams(pitch_inertia_model="radius_of_gyration", pitch_radius_of_gyration_m=0.4)
    assert p.pitch_inertia_kg_m2 == pytest.approx(160.0 * 0.16, rel=1e-12)


def test_caster_projection_cos2_24deg():
    cos2 = 0.8345653031794291  # cos(24 deg)^2 = 0.9135454576426009^2
    p = VehicleParams(caster_projection=True)
    assert p.caster_factor == pytest.approx(cos2, rel=1e-12)
    assert p.front_spring_n_per_m == pytest.approx(79_314.0 * cos2, rel=1e-12)  # 66 192.7 N/m
    assert p.rear_spring_n_per_m == 100_000.0  # the rear shock is not on the steering axis
    assert p.front_sag_m == pytest.approx(896.9142857142857 / (79_314.0 * cos2), rel=1e-9)
    assert P.caster_factor == 1.0


def test_replace_returns_validated_copy():
    p = P.replace(rear_spring_n_per_m=90_000.0)
    assert p.rear_spring_n_per_m == 90_000.0 and P.rear_spring_n_per_m == 100_000.0
    with pytest.raises(ValueError, match="rear_spring_n_per_m"):
        P.replace(rear_spring_n_per_m=-1.0)


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("sprung_mass_kg", 0.0),
        ("sprung_mass_kg", -160.0),
        ("sprung_mass_kg", float("nan")),
        ("sprung_mass_kg", 20.0),  # lighter than the two wheels
        ("front_unsprung_mass_kg", 0.0),
        ("rear_unsprung_mass_kg", -1.0),
        ("cog_to_front_axle_m", 0.0),
        ("cog_height_m", float("inf")),
        ("rear_spring_n_per_m", float("nan")),
        ("fork_spring_left_n_per_m", -5.0),
        ("front_tyre_damping_n_s_per_m", -1.0),
        ("rear_tyre_damping_n_s_per_m", -0.1),
        ("bump_stop_damping_n_s_per_m", -8000.0),
        ("bump_stop_stiffness_n_per_m", float("nan")),
        ("front_tyre_stiffness_n_per_m", 0.0),
        ("front_compression_limit_m", 0.0),
        ("gravity_m_per_s2", float("nan")),
        ("bank_model", "banked"),
        ("bank_model", ""),
        ("pitch_inertia_model", "193"),
        ("brake_pad_radial_depth_m", 0.16),  # equal to the disc radius
        ("brake_pad_radial_depth_m", 0.2),
        ("front_brake_discs", 0),
        ("front_brake_discs", 1.5),
        ("pad_faces_per_disc", 0),
        ("brake_piston_diameters_m", ()),
        ("brake_piston_diameters_m", (0.027, float("nan"))),
        ("brake_pad_friction", float("nan")),
        ("caster_angle_deg", -1.0),
        ("sprung_mass_kg", "160"),
    ],
)
def test_invalid_value_raises_naming_field(field, value):
    with pytest.raises(ValueError, match=field):
        VehicleParams(**{field: value})
