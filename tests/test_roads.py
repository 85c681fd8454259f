"""Road profiles: ISO 8608 spectra, the thesis's step, CSV input and its validation."""

import math

import numpy as np
import pytest
import scipy.signal

from ridegym.physics.roads import ISO8608_CLASSES, ROAD_DX_M, RoadProfile, flat_road, iso8608_road, road_from_csv, step_road
from ridegym.physics.scenarios import make_scenario

# ISO 8608 geometric-mean displacement PSD at n0 = 0.1 cycle/m [m^3], written out by hand
ISO_G0 = {"A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6}


def _psd_fit(road):
    """Log-log fit of the Welch PSD over 0.05-5 cycle/m: (G at n0 = 0.1 cycle/m, slope)."""
    n, psd = scipy.signal.welch(road.heights_m, fs=1.0 / road.dx_m, nperseg=8192)
    band = (n >= 0.05) & (n <= 5.0)
    slope, intercept = np.polyfit(np.log10(n[band] / 0.1), np.log10(psd[band]), 1)
    return 10.0**intercept, slope


def test_class_table():
    for c, g0 in ISO_G0.items():
        assert ISO8608_CLASSES[c] == pytest.approx(g0, rel=1e-12)


@pytest.mark.parametrize("road_class", ["B", "D"])
@pytest.mark.parametrize("seed", [1, 7])
def test_iso8608_psd_lies_in_its_class(road_class, seed):
    road = iso8608_road(road_class, seed, 0.0, 2000.0)
    g0_fit, slope = _psd_fit(road)
    g0 = ISO_G0[road_class]
    assert g0 / 2 <= g0_fit <= 2 * g0  # inside the class band
    assert slope == pytest.approx(-2.0, abs=0.15)
    # neighbouring classes are outside: the estimate is not merely "somewhere near"
    assert g0_fit > 2 * ISO_G0[chr(ord(road_class) - 1)]


def test_iso8608_rms_matches_the_band_integral():
    # variance = int G0 (n/n0)^-2 dn over 0.011-10 cycle/m = G0 n0^2 (1/0.011 - 1/10)
    road = iso8608_road("B", 3, 0.0, 2000.0)
    expected = math.sqrt(64e-6 * 0.1**2 * (1 / 0.011 - 1 / 10.0))  # 7.95 mm
    assert np.std(road.heights_m) == pytest.approx(expected, rel=0.05)


def test_classes_scale_by_two_in_amplitude():
    b = iso8608_road("B", 5, -3.0, 200.0)
    d = iso8608_road("D", 5, -3.0, 200.0)
    np.testing.assert_allclose(d.heights_m, 4.0 * b.heights_m, rtol=1e-12, atol=1e-15)


def test_seeded_roads_are_reproducible_and_seeds_differ():
    a = iso8608_road("B", 11, -3.0, 120.0)
    b = iso8608_road("B", 11, -3.0, 120.0)
    c = iso8608_road("B", 12, -3.0, 120.0)
    np.testing.assert_array_equal(a.heights_m, b.heights_m)
    assert a.start_m == -3.0 and a.dx_m == ROAD_DX_M and a.heights_m.size == 12_301
    assert np.abs(a.heights_m - c.heights_m).max() > 5e-3
    assert abs(np.corrcoef(a.heights_m, c.heights_m)[0, 1]) < 0.5


def test_iso8608_road_starts_level():
    road = iso8608_road("C", 4, -3.4, 102.0)
    x = road.start_m + road.dx_m * np.arange(road.heights_m.size)
    np.testing.assert_allclose(road.heights_m[x <= 0.0], 0.0, atol=1e-15)  # both wheels at rest on level road
    assert np.abs(road.heights_m[x > 5.0]).max() > 1e-3


def test_iso8608_rejects_unknown_class():
    with pytest.raises(ValueError, match="road_class"):
        iso8608_road("Z", 0, 0.0, 10.0)


def test_step_road_shape():
    road = step_road(0.1, ramp_start_m=2.0, ramp_length_m=4.0, start_m=-3.0, end_m=10.0)
    assert road.start_m == -3.0 and road.heights_m.size == 1301
    h = road.height_at(np.array([-3.0, 0.0, 2.0, 3.0, 4.0, 5.5, 6.0, 8.0, 10.0, 50.0]))
    np.testing.assert_allclose(h, [0.0, 0.0, 0.0, 0.025, 0.05, 0.0875, 0.1, 0.1, 0.1, 0.1], atol=1e-12)
    assert np.all(np.diff(road.heights_m) >= -1e-15)  # monotonic


def test_step_scenario_road_is_the_thesis_step():
    # "step": 0.1 m over a 0.2 s rise at 20 m/s (4 m of ramp), the front reaching it at 0.1 s (2 m)
    inputs = make_scenario("step").build(1.4)
    h = inputs.road.height_at(np.array([-1.4, 0.0, 1.99, 3.0, 4.0, 6.0, 7.0]))
    np.testing.assert_allclose(h, [0.0, 0.0, 0.0, 0.025, 0.05, 0.1, 0.1], atol=1e-12)


def test_road_sum_and_flat_road():
    flat = flat_road(-1.0, 5.0)
    assert np.all(flat.heights_m == 0.0) and flat.end_m == pytest.approx(5.0)
    total = flat + step_road(0.05, 1.0, 1.0, 0.0, 6.0)
    assert total.start_m == -1.0 and total.end_m == pytest.approx(6.0)
    np.testing.assert_allclose(total.height_at(np.array([-1.0, 1.5, 3.0])), [0.0, 0.025, 0.05], atol=1e-12)


def test_road_profile_rejects_bad_heights():
    with pytest.raises(ValueError, match="non-finite"):
        RoadProfile(0.0, 0.01, np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="dx_m"):
        RoadProfile(0.0, 0.0, np.zeros(3))


# ----------------------------------------------------------------------------- CSV
def _write(tmp_path, text, name="road.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_road_from_csv_resamples_linearly(tmp_path):
    path = _write(tmp_path, "distance_m,height_m\n0.0,0.0\n0.5,0.01\n1.25,-0.02\n2.0,0.0\n")
    road = road_from_csv(path)
    assert road.start_m == 0.0 and road.dx_m == ROAD_DX_M and road.heights_m.size == 201
    # by hand: 0.25 m is half-way up the first segment, 1.0 m two thirds along the second
    np.testing.assert_allclose(road.heights_m[[0, 25, 50, 100, 125, 200]],
                               [0.0, 0.005, 0.01, -0.01, -0.02, 0.0], atol=1e-12)
    np.testing.assert_allclose(road.height_at(1.625), -0.01, atol=1e-12)


def test_road_from_csv_extra_columns_and_order(tmp_path):
    path = _write(tmp_path, "note,height_m,distance_m\na,0.0,10.0\nb,0.2,12.0\n")
    road = road_from_csv(path)
    assert road.start_m == 10.0
    np.testing.assert_allclose(road.height_at(11.0), 0.1, atol=1e-12)


def test_csv_road_in_a_scenario(tmp_path):
    path = _write(tmp_path, "distance_m,height_m\n-5.0,0.0\n200.0,0.0\n")
    inputs = make_scenario("random_road", road_csv=str(path), road_class=None).build(1.4)
    assert inputs.road.start_m == -5.0 and np.all(inputs.road.heights_m == 0.0)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "empty"),
        ("distance_m,height_m\n", "at least 2 rows"),
        ("distance_m,height_m\n0.0,0.0\n", "at least 2 rows"),
        ("distance_m,z\n0.0,0.0\n1.0,0.0\n", "height_m"),
        ("x,height_m\n0.0,0.0\n1.0,0.0\n", "distance_m"),
        ("distance_m,height_m\n0.0,0.0\n1.0,abc\n2.0,0.0\n", "non-numeric height_m"),
        ("distance_m,height_m\n0.0,0.0\none,0.0\n2.0,0.0\n", "non-numeric distance_m"),
        ("distance_m,height_m\n0.0,0.0\n1.0,nan\n2.0,0.0\n", "NaN"),
        ("distance_m,height_m\n0.0,0.0\n1.0,\n2.0,0.0\n", "NaN"),
        ("distance_m,height_m\n0.0,0.0\n2.0,0.0\n1.0,0.0\n", "strictly increase"),
        ("distance_m,height_m\n0.0,0.0\n1.0,0.0\n1.0,0.1\n", "strictly increase"),
    ],
    ids=["empty", "header-only", "one-row", "no-height", "no-distance", "text-height", "text-distance",
         "nan", "blank", "decreasing", "repeated"],
)
def test_road_from_csv_rejects_bad_files(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError, match=message) as info:
        road_from_csv(path)
    assert "road.csv" in str(info.value)  # the message names the file


def test_road_from_csv_missing_file(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        road_from_csv(tmp_path / "nope.csv")


# heights of seeded roads as the road generator first produced them (commit 3702b32): every
# committed result (benchmark, lookup tables, trained policies) rides on these realisations,
# so a speed-up of the generator must leave them unchanged
PINNED_ROADS = [
    ("B", 2, 152.0, 15541, {1000: -0.005530110736705518, 5001: 0.006704887765660193, 7770: -0.0012274090079319785,
                            15540: 0.0012194416998794026}),
    ("A", 17, 60.0, 9092, {1000: 0.0029121231426309665, 5001: 0.004309669278525631, 4546: 0.0008081445719998272,
                           9091: 0.0012586844325695788}),
    ("C", 123456, 175.0, 17841, {1000: -0.00423072223129678, 5001: 0.0016574942058305495, 8920: 0.020419522745490457,
                                 17840: -0.0024479266041656164}),
    ("D", 999999, 97.3, 10071, {1000: 0.04980726064975485, 5001: 0.007060835007724316, 5035: -0.008994844827966426,
                                10070: -0.023611032292336527}),
    ("E", 1000007, 130.1, 13351, {1000: -0.025738913237169016, 5001: -0.18588725544788548, 6675: -0.10114386822891168,
                                  13350: -0.00922899937483048}),
]


@pytest.mark.parametrize("road_class, seed, end_m, n, heights", PINNED_ROADS)
def test_seeded_road_realisations_are_pinned(road_class, seed, end_m, n, heights):
    for _ in range(2):  # the second time from the cached band amplitudes
        h = iso8608_road(road_class, seed, -3.4, end_m).heights_m
        assert h.size == n
        np.testing.assert_allclose([h[i] for i in heights], list(heights.values()), rtol=1e-12, atol=1e-16)


def test_fast_lengths_are_scipys():
    from scipy import fft

    from ridegym.physics.roads import next_fast_real_len

    for n in [*range(1, 5000), 9091, 12_300, 15_541, 65_537, 1_000_001]:
        assert next_fast_real_len(n) == fft.next_fast_len(n, real=True), n


@pytest.mark.parametrize("road_class, seed, end_m, n, heights", PINNED_ROADS)
def test_roads_made_without_scipy_equal_scipy_fft_bit_for_bit(road_class, seed, end_m, n, heights, monkeypatch):
    """The road generator's inverse FFT (numpy's from numpy 2 on) gives exactly scipy.fft's roads."""
    from scipy import fft

    from ridegym.physics import roads

    ours = iso8608_road(road_class, seed, -3.4, end_m).heights_m
    monkeypatch.setattr(roads, "_irfft", lambda: fft.irfft)
    np.testing.assert_array_equal(ours, iso8608_road(road_class, seed, -3.4, end_m).heights_m)
