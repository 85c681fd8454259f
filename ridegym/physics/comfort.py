"""ISO 2631-1 frequency weighting Wk and the weighted RMS of vertical (heave) acceleration.

A standard comfort measure beside the thesis's comfort index (MODEL.md section 8). ISO 2631-1
(Annex A) defines the principal vertical weighting Wk as the product of four analogue
transfer functions, with ``w_i = 2 pi f_i``:

* band limiting, a second-order high pass at ``f1 = 0.4 Hz`` and low pass at ``f2 = 100 Hz``,
  both ``Q1 = Q2 = 1/sqrt(2)`` (Butterworth):
  ``Hh = s^2 / (s^2 + w1 s / Q1 + w1^2)``, ``Hl = w2^2 / (s^2 + w2 s / Q2 + w2^2)``;
* the acceleration-velocity transition, ``f3 = f4 = 12.5 Hz``, ``Q4 = 0.63``:
  ``Ht = (1 + s / w3) / (1 + s / (Q4 w4) + s^2 / w4^2)``;
* the upward step, ``f5 = 2.37 Hz``, ``Q5 = 0.91``, ``f6 = 3.35 Hz``, ``Q6 = 0.91``:
  ``Hs = (1 + s / (Q5 w5) + s^2 / w5^2) / (1 + s / (Q6 w6) + s^2 / w6^2) * w5^2 / w6^2``;

and gain ``K = 1``. (Parameters as tabulated for Wk in ISO 8041's table of weighting parameters,
reproduced e.g. in the Larson Davis HVM200 reference manual, Table 3.1.) :func:`wk_magnitude`
evaluates ``|Wk|`` and reproduces ISO 2631-1 Table 3's factors within 0.5 % from 0.5 to 100 Hz
(tests/test_comfort.py).

The digital filter (:func:`wk_sos`) is the matched z-transform of this analogue filter: every
pole and zero mapped by ``z = exp(s / fs)``, one zero added at ``z = -1`` (the filter has three
more poles than zeros; one Nyquist zero is what keeps the magnitude on the analogue one), the gain
set so the digital magnitude equals ``|Wk|`` at 6.3 Hz. Below ``fs / 10`` it stays within 0.1 % of
the analogue ``|Wk|`` at 1 kHz and at 10 kHz, where a bilinear transform, even with each corner
pre-warped, is 3 % off at 100 Hz (fs = 1 kHz) and 10 % off at 1 kHz (fs = 10 kHz).

The ride model has no seat: the signal is the sprung body's heave acceleration at its centre of
gravity (the kernel's ``heave_accel_mps2``), which is the closest it offers.
"""

from __future__ import annotations

import functools
import math

import numpy as np

__all__ = [
    "COMFORT_RATE_HZ",
    "comfort_decimation",
    "WK_PARAMETERS",
    "MIN_SAMPLE_RATE_HZ",
    "wk_magnitude",
    "wk_sos",
    "design_wk_sos",
    "wk_weighted_rms",
    "box_average_gain",
    "decimated_rms_inputs",
]

# ISO 2631-1 Annex A / ISO 8041, weighting Wk: frequencies [Hz] and quality factors
WK_PARAMETERS: dict[str, float] = {
    "f1_hz": 0.4, "q1": 1.0 / math.sqrt(2.0),
    "f2_hz": 100.0, "q2": 1.0 / math.sqrt(2.0),
    "f3_hz": 12.5, "f4_hz": 12.5, "q4": 0.63,
    "f5_hz": 2.37, "q5": 0.91, "f6_hz": 3.35, "q6": 0.91,
}
MIN_SAMPLE_RATE_HZ = 250.0  # f2 = 100 Hz must lie well below the Nyquist frequency
_GAIN_REFERENCE_HZ = 6.3


def _polynomials() -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of the analogue Wk (descending powers of s)."""
    p = WK_PARAMETERS
    w1, w2, w3, w4, w5, w6 = (2.0 * math.pi * p[k] for k in ("f1_hz", "f2_hz", "f3_hz", "f4_hz", "f5_hz", "f6_hz"))
    g56 = (w5 / w6) ** 2
    sections = (
        ([1.0, 0.0, 0.0], [1.0, w1 / p["q1"], w1 * w1]),  # high pass (band limit)
        ([w2 * w2], [1.0, w2 / p["q2"], w2 * w2]),  # low pass (band limit)
        ([1.0 / w3, 1.0], [1.0 / w4**2, 1.0 / (p["q4"] * w4), 1.0]),  # a-v transition
        ([g56 / w5**2, g56 / (p["q5"] * w5), g56], [1.0 / w6**2, 1.0 / (p["q6"] * w6), 1.0]),  # upward step
    )
    num, den = np.array([1.0]), np.array([1.0])
    for b, a in sections:
        num, den = np.polymul(num, b), np.polymul(den, a)
    return num, den


def wk_magnitude(f_hz: float | np.ndarray) -> np.ndarray:
    """|Wk(j 2 pi f)| of the analogue weighting (ISO 2631-1 Annex A) at ``f_hz`` [-]."""
    f = np.asarray(f_hz, dtype=np.float64)
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ValueError(f"f_hz must be finite and >= 0, got {f_hz!r}")
    num, den = _polynomials()
    s = 2j * np.pi * f
    return np.abs(np.polyval(num, s) / np.polyval(den, s))


def _check_rate(fs_hz: float) -> float:
    if isinstance(fs_hz, bool) or not isinstance(fs_hz, (int, float, np.integer, np.floating)) \
            or not math.isfinite(fs_hz) or fs_hz < MIN_SAMPLE_RATE_HZ:
        raise ValueError(f"fs_hz must be a number >= {MIN_SAMPLE_RATE_HZ} Hz, got {fs_hz!r}")
    return float(fs_hz)


def wk_sos(fs_hz: float) -> np.ndarray:
    """Second-order sections (scipy.signal ``sos``) of the digital Wk at ``fs_hz``.

    Matched z-transform with one zero at Nyquist, gain matched at 6.3 Hz (module docstring);
    within 0.1 % of :func:`wk_magnitude` below ``fs_hz / 10`` at 1 kHz and 10 kHz. Designed
    once per rate in a process (every engine asks for it); each call returns its own copy.
    """
    return _wk_sos(_check_rate(fs_hz)).copy()


COMFORT_RATE_HZ = 1_000.0  # sample rate of the ISO 2631-1 comfort filter [Hz]


def comfort_decimation(physics_hz: float) -> int:
    """Physics steps averaged into one sample of the ISO 2631-1 comfort filter (about 1 kHz)."""
    return max(1, int(round(physics_hz / COMFORT_RATE_HZ)))


#: :func:`wk_sos` at 1 kHz, the comfort rate of every engine at a physics rate that is a multiple of
#: 1 kHz (:data:`COMFORT_RATE_HZ`), as scipy.signal designs it, bit for bit (float.hex; tested
#: against the design): an engine then needs no scipy.signal, whose import takes longer than a
#: whole first episode
_WK_SOS_1KHZ = (
    ("0x1.3cb3a4e65d238p-7", "0x1.3cb3a4e65d238p-7", "0x0.0p+0", "0x1.0p+0", "-0x1.2875b2330a777p+0",
     "0x1.a51c484dec5b0p-2"),
    ("0x1.0p+0", "-0x1.d95382614f16dp-1", "0x0.0p+0", "0x1.0p+0", "-0x1.e082bc39eef53p+0", "0x1.c3fd3b264138ap-1"),
    ("0x1.0p+0", "-0x1.fbc9e3718398ap+0", "0x1.f7b09ac654851p-1", "0x1.0p+0", "-0x1.fa08d247fb127p+0",
     "0x1.f44b0b951d5a4p-1"),
    ("0x1.0p+0", "-0x1.0p+1", "0x1.0p+0", "0x1.0p+0", "-0x1.ff1710b285714p+0", "0x1.fe2ef4f76d142p-1"),
)


@functools.lru_cache(maxsize=16)
def _wk_sos(fs: float) -> np.ndarray:
    """The design of :func:`wk_sos` at a checked rate (read-only: shared by the copies)."""
    if fs == 1000.0:
        sos = np.array([[float.fromhex(x) for x in row] for row in _WK_SOS_1KHZ])
    else:
        sos = design_wk_sos(fs)
    sos.flags.writeable = False
    return sos


def design_wk_sos(fs: float) -> np.ndarray:
    """The matched-z design of :func:`wk_sos` at ``fs`` [Hz], computed by scipy.signal."""
    from scipy import signal

    zeros, poles, _ = signal.tf2zpk(*_polynomials())
    z_d = np.concatenate([np.exp(zeros / fs), [-1.0]])
    p_d = np.exp(poles / fs)
    _, h = signal.freqz_zpk(z_d, p_d, 1.0, worN=[_GAIN_REFERENCE_HZ], fs=fs)
    gain = float(wk_magnitude(_GAIN_REFERENCE_HZ)) / abs(h[0])
    return signal.zpk2sos(z_d, p_d, gain)


def wk_weighted_rms(accel_mps2: np.ndarray, fs_hz: float) -> float:
    """ISO 2631-1 Wk-weighted RMS [m/s^2] of a vertical acceleration sampled at ``fs_hz``.

    The mean is removed (a constant acceleration, e.g. gravity or a held offset, is not
    vibration; Wk's high pass would remove it only after a transient), the signal is filtered by
    :func:`wk_sos` from a zero initial state, and the RMS is taken over every filtered sample:
    nothing is discarded, so the high pass's settling (time constant about 0.56 s) is part of
    the figure, as in an instrument switched on at the start of the record.
    """
    from scipy import signal

    a = np.asarray(accel_mps2, dtype=np.float64)
    if a.ndim != 1 or a.size < 2:
        raise ValueError(f"accel_mps2 must be a 1-D array of at least 2 samples, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("accel_mps2 must be finite")
    weighted = signal.sosfilt(wk_sos(fs_hz), a - a.mean())
    return float(np.sqrt(np.mean(weighted * weighted)))


def box_average_gain(f_hz: float | np.ndarray, box_s: float = 1e-3) -> np.ndarray:
    """Magnitude of a moving average over ``box_s`` at ``f_hz``: ``|sin(pi f T) / (pi f T)|``."""
    x = np.pi * np.asarray(f_hz, dtype=np.float64) * box_s
    return np.abs(np.sinc(x / np.pi))


def decimated_rms_inputs(accel_mps2: np.ndarray, physics_hz: float, output_hz: float = 1000.0) -> tuple[np.ndarray, float]:
    """Average a physics-rate acceleration over consecutive blocks of ``1 / output_hz``.

    Returns ``(block means, output_hz)``, ready for :func:`wk_weighted_rms`. This is the input
    the kernel gives the comfort metric (the heave acceleration averaged over each 1 ms, i.e. a
    box filter then decimation to 1 kHz). ``physics_hz / output_hz`` must be a whole number; an
    incomplete last block is averaged over the samples it has (nothing is dropped).

    What the 1 ms box average does to Wk: it multiplies the weighting by
    ``|sinc(f T)| = |sin(pi f T) / (pi f T)|`` (:func:`box_average_gain`), T = 1 ms: 0.99996 at
    5 Hz, 0.9993 at 20 Hz, 0.9959 at 50 Hz and 0.9836 at 100 Hz (-1.6 %, -0.14 dB), the top of
    Wk's band. The decimation folds content near ``k kHz +- f`` onto ``f``; the box average has
    its zeros exactly at those multiples of 1 kHz, so what folds onto 100 Hz from 900 Hz is
    attenuated to 0.109 by the box and, being the body's heave acceleration at 900 Hz, is itself
    negligible. The half-block delay (0.5 ms) changes no RMS.
    """
    a = np.asarray(accel_mps2, dtype=np.float64)
    if a.ndim != 1 or a.size < 1:
        raise ValueError(f"accel_mps2 must be a non-empty 1-D array, got shape {a.shape}")
    if not (isinstance(physics_hz, (int, float, np.integer, np.floating)) and math.isfinite(physics_hz) and physics_hz > 0):
        raise ValueError(f"physics_hz must be a number > 0, got {physics_hz!r}")
    ratio = physics_hz / output_hz
    block = int(round(ratio))
    if block < 1 or abs(ratio - block) > 1e-9 * ratio:
        raise ValueError(f"physics_hz ({physics_hz}) must be a whole multiple of output_hz ({output_hz})")
    n_full = a.size // block
    means = a[:n_full * block].reshape(n_full, block).mean(axis=1)
    if a.size > n_full * block:
        means = np.append(means, a[n_full * block:].mean())
    return means, float(output_hz)
