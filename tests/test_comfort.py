"""ISO 2631-1 Wk weighting and the weighted RMS (ridegym.physics.comfort)."""

import math

import numpy as np
import pytest
from scipy import signal

from ridegym.physics.comfort import (
    box_average_gain,
    decimated_rms_inputs,
    wk_magnitude,
    wk_sos,
    wk_weighted_rms,
)

# ISO 2631-1:1997 Table 3, weighting Wk, factors at the nominal one-third-octave frequencies
# (the table's factor x 1000, divided by 1000)
ISO2631_TABLE3_WK = {
    0.5: 0.418, 0.63: 0.459, 0.8: 0.477, 1.0: 0.482, 1.25: 0.484, 1.6: 0.494, 2.0: 0.531,
    2.5: 0.631, 3.15: 0.804, 4.0: 0.967, 5.0: 1.039, 6.3: 1.054, 8.0: 1.036, 10.0: 0.988,
    12.5: 0.902, 16.0: 0.768, 20.0: 0.636, 25.0: 0.513, 31.5: 0.405, 40.0: 0.314, 50.0: 0.246,
    63.0: 0.186, 80.0: 0.132, 100.0: 0.0887,
}


@pytest.mark.parametrize("f_hz", sorted(ISO2631_TABLE3_WK))
def test_analogue_weighting_matches_table_3(f_hz):
    # the table gives 3 figures; 1 % is far inside the instrument tolerances of ISO 8041
    assert float(wk_magnitude(f_hz)) == pytest.approx(ISO2631_TABLE3_WK[f_hz], rel=0.01)


def test_weighting_shape():
    f = np.geomspace(0.05, 1000.0, 500)
    w = wk_magnitude(f)
    assert 5.0 < f[np.argmax(w)] < 7.0  # peak near 6 Hz
    assert w[0] < 0.05 and w[-1] < 0.01  # band limited at both ends


@pytest.mark.parametrize("fs_hz", [1000.0, 10_000.0])
def test_digital_filter_matches_analogue_below_a_tenth_of_fs(fs_hz):
    f = np.geomspace(0.2, fs_hz / 10, 600)
    _, h = signal.sosfreqz(wk_sos(fs_hz), worN=f, fs=fs_hz)
    np.testing.assert_allclose(np.abs(h), wk_magnitude(f), rtol=0.005)


@pytest.mark.parametrize("f_hz", [1.0, 6.3, 16.0, 63.0])
def test_sine_weighted_rms(f_hz):
    fs, amplitude = 1000.0, 2.0
    t = np.arange(round(60.0 * fs)) / fs  # 60 s: the high pass's settling is 0.3 % of the RMS at 1 Hz
    accel = 0.5 + amplitude * np.sin(2 * np.pi * f_hz * t)  # the mean is removed
    expected = amplitude / math.sqrt(2.0) * float(wk_magnitude(f_hz))
    assert wk_weighted_rms(accel, fs) == pytest.approx(expected, rel=0.005)


def test_box_average_then_decimation():
    """A 1 ms box average then 1 kHz: Wk times sinc(f T), 0.9836 at 100 Hz."""
    assert float(box_average_gain(100.0, 1e-3)) == pytest.approx(math.sin(0.1 * math.pi) / (0.1 * math.pi), rel=1e-12)
    assert float(box_average_gain(100.0, 1e-3)) == pytest.approx(0.98363, abs=1e-5)
    physics_hz = 10_000.0
    t = np.arange(round(30.0 * physics_hz)) / physics_hz
    for f_hz in (20.0, 100.0):
        accel = np.sin(2 * np.pi * f_hz * t)
        blocks, fs = decimated_rms_inputs(accel, physics_hz)
        assert fs == 1000.0 and blocks.size == t.size // 10
        expected = float(wk_magnitude(f_hz) * box_average_gain(f_hz, 1e-3)) / math.sqrt(2.0)
        assert wk_weighted_rms(blocks, fs) == pytest.approx(expected, rel=0.003)
    # the box loses 1.6 % at 100 Hz: not within the 0.3 % above without the sinc
    assert float(box_average_gain(100.0)) < 0.99


def test_decimation_keeps_an_incomplete_block():
    blocks, _ = decimated_rms_inputs(np.arange(25.0), 10_000.0)
    np.testing.assert_allclose(blocks, [4.5, 14.5, 22.0])


def test_bad_input():
    with pytest.raises(ValueError, match="fs_hz"):
        wk_sos(100.0)
    with pytest.raises(ValueError, match="accel_mps2"):
        wk_weighted_rms(np.array([1.0, np.nan, 2.0]), 1000.0)
    with pytest.raises(ValueError, match="whole multiple"):
        decimated_rms_inputs(np.zeros(10), 1500.0)
    with pytest.raises(ValueError, match="f_hz"):
        wk_magnitude(-1.0)


def test_filter_is_designed_once_per_rate_and_handed_out_as_copies():
    from ridegym.physics import comfort

    comfort._wk_sos.cache_clear()
    a, b = wk_sos(1000.0), wk_sos(1000)
    assert comfort._wk_sos.cache_info().misses == 1 and comfort._wk_sos.cache_info().hits == 1
    np.testing.assert_array_equal(a, b)
    a[0, 0] = 0.0  # a caller's copy: the design is untouched
    assert wk_sos(1000.0)[0, 0] == b[0, 0] and a.flags.writeable


@pytest.mark.parametrize("fs_hz", [1000.0, 2000.0])
def test_filter_held_for_1khz_is_the_design_bit_for_bit(fs_hz):
    """The 1 kHz coefficients kept as numbers are exactly what scipy.signal designs."""
    from ridegym.physics.comfort import design_wk_sos

    np.testing.assert_array_equal(wk_sos(fs_hz).view(np.uint64), design_wk_sos(fs_hz).view(np.uint64))  # zeros' signs too
    assert wk_sos(fs_hz).dtype == np.float64 and wk_sos(fs_hz).shape == design_wk_sos(fs_hz).shape
