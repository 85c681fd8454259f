"""Tyre contact enveloping: the road averaged over the contact patch (ridegym.physics.roads.envelope_road)."""

import numpy as np
import pytest

from ridegym.physics.roads import ROAD_DX_M, RoadProfile, envelope_road, flat_road, iso8608_road, step_road


def _sine(wavelength_m: float, amplitude_m: float = 0.01, length_m: float = 20.0) -> RoadProfile:
    x = ROAD_DX_M * np.arange(round(length_m / ROAD_DX_M) + 1)
    return RoadProfile(0.0, ROAD_DX_M, amplitude_m * np.sin(2 * np.pi * x / wavelength_m), "sine")


def _amplitude(road: RoadProfile, wavelength_m: float, margin_m: float = 1.0) -> float:
    """Amplitude of the ``wavelength_m`` component, fitted away from the ends."""
    x = road.start_m + road.dx_m * np.arange(road.heights_m.size)
    keep = (x > x[0] + margin_m) & (x < x[-1] - margin_m)
    k = 2 * np.pi / wavelength_m
    basis = np.column_stack([np.sin(k * x[keep]), np.cos(k * x[keep])])
    coef, *_ = np.linalg.lstsq(basis, road.heights_m[keep], rcond=None)
    return float(np.hypot(*coef))


def test_long_wavelength_passes_unchanged():
    road = _sine(5.0)
    out = envelope_road(road, 0.1)
    assert _amplitude(out, 5.0) == pytest.approx(0.01, rel=1e-3)  # sinc(0.02) = 0.99934
    # centred window: no phase shift
    assert np.max(np.abs(out.heights_m[200:-200] - road.heights_m[200:-200] * np.sinc(0.1 / 5.0))) < 1e-6


@pytest.mark.parametrize("length_m", [0.05, 0.1, 0.137])
def test_wavelength_equal_to_the_patch_is_removed(length_m):
    out = envelope_road(_sine(length_m), length_m)
    assert _amplitude(out, length_m) < 0.01 * 0.01


def test_constant_stays_and_grid_is_kept():
    road = RoadProfile(-5.0, ROAD_DX_M, np.full(1001, 0.03), "constant")
    out = envelope_road(road, 0.12)
    np.testing.assert_allclose(out.heights_m, 0.03, rtol=1e-12)
    assert (out.start_m, out.dx_m, out.heights_m.size) == (road.start_m, road.dx_m, road.heights_m.size)
    assert envelope_road(flat_road(0.0, 10.0), 0.1).heights_m.max() == 0.0


def test_step_becomes_a_ramp_of_the_patch_length():
    length, height = 0.1, 0.05
    road = step_road(height, ramp_start_m=5.0, ramp_length_m=ROAD_DX_M, start_m=0.0, end_m=10.0)
    out = envelope_road(road, length)
    x = ROAD_DX_M * np.arange(out.heights_m.size)
    centre = 5.0 + ROAD_DX_M / 2
    ideal = height * np.clip((x - centre) / length + 0.5, 0.0, 1.0)
    # a ramp over the patch length, centred on the step (the grid's own 0.01 m ramp rounds its corners)
    assert np.max(np.abs(out.heights_m - ideal)) < 0.02 * height
    # 10-90 % rise over 0.8 of the patch length, on a monotone profile
    assert np.all(np.diff(out.heights_m) >= -1e-15)
    x10, x90 = np.interp([0.1 * height, 0.9 * height], out.heights_m, x)
    assert x90 - x10 == pytest.approx(0.8 * length, abs=0.1 * ROAD_DX_M)
    assert 0.5 * (x10 + x90) == pytest.approx(centre, abs=1e-9)


@pytest.mark.parametrize("length", [0.05, 0.1, 0.15])
def test_frequency_response_is_sinc(length):
    for wavelength in (2.0, 0.5, 0.3, 0.2, 0.15, 0.1, 0.07):
        gain = _amplitude(envelope_road(_sine(wavelength), length), wavelength) / 0.01
        n = 1.0 / wavelength
        # the moving average is sinc(n l); the profile it averages is the grid's linear
        # interpolation, whose own response is sinc^2(n dx) (0.93 at 14 cycles/m)
        assert gain == pytest.approx(abs(np.sinc(n * length)) * np.sinc(n * ROAD_DX_M) ** 2, abs=0.002)
        if n <= 5.0:
            assert gain == pytest.approx(abs(np.sinc(n * length)), abs=0.01)


def test_random_road_rate_variance_falls_and_ends_are_held():
    road = iso8608_road("B", seed=3, start_m=-10.0, end_m=200.0)
    out = envelope_road(road, 0.1)
    rate_var = np.var(np.diff(road.heights_m)), np.var(np.diff(out.heights_m))
    assert rate_var[1] < 0.5 * rate_var[0]
    assert out.heights_m[0] == pytest.approx(road.heights_m[0], abs=1e-12)  # level start stays level
    assert envelope_road(road, 0.0) is road


def test_bad_input():
    road = flat_road(0.0, 10.0)
    for bad in (-0.1, float("nan"), 2.0, True, "0.1"):
        with pytest.raises(ValueError, match="contact_length_m"):
            envelope_road(road, bad)
    with pytest.raises(ValueError, match="RoadProfile"):
        envelope_road(np.zeros(10), 0.1)
