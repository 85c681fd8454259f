"""How much of a class-B road's vertical-velocity input lies at short wavelengths, and how much a
contact patch removes.

The road rate under a point contact is the road's slope times the speed, ``v du/dx``. For an
ISO 8608 road ``G(n) ~ n^-2``, so the rate's spectrum ``(2 pi n v)^2 G(n)`` is flat in ``n``: each
cycle/m of the band carries the same share of the rate variance, and the short wavelengths
(above 3 cycles/m, shorter than 0.33 m), which a tyre bridges, carry most of it. The script
prints that share (analytic from the PSD, and measured on the seeded roads the scenarios use),
what :func:`ridegym.physics.roads.envelope_road` removes for contact lengths 0.05-0.15 m, and the contact
length the model's own tyre implies.

Usage::

    python scripts/road_content.py
"""

from __future__ import annotations

import math

import numpy as np

from ridegym.physics.params import VehicleParams
from ridegym.physics.roads import (
    ISO8608_N_MAX_CYCLES_PER_M,
    ISO8608_N_MIN_CYCLES_PER_M,
    ROAD_DX_M,
    envelope_road,
    iso8608_road,
)

SPLIT_CYCLES_PER_M = 3.0
CONTACT_LENGTHS_M = (0.05, 0.08, 0.10, 0.12, 0.15)
SEEDS = range(1, 7)
SPEED_MPS = 20.0
ROAD_LENGTH_M = 200.0


def _rate_spectrum(heights_m: np.ndarray, dx_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Wavenumbers [cycle/m] and the (one-sided, unnormalised) power of the segment slopes."""
    slope = np.diff(heights_m) / dx_m
    slope = slope - slope.mean()
    power = np.abs(np.fft.rfft(slope)) ** 2
    return np.fft.rfftfreq(slope.size, dx_m), power


def analytic_shares() -> None:
    n0, n1, s = ISO8608_N_MIN_CYCLES_PER_M, ISO8608_N_MAX_CYCLES_PER_M, SPLIT_CYCLES_PER_M
    print(f"Road rate (slope x speed) of an ISO 8608 road, band {n0}-{n1} cycle/m (ridegym.physics.roads.iso8608_road)")
    print(f"  analytic, flat rate spectrum: share above {s:g} cycle/m = ({n1:g} - {s:g}) / ({n1:g} - {n0:g})"
          f" = {100 * (n1 - s) / (n1 - n0):.1f} %")
    # the kernel reads the road linearly between 0.01 m grid points: slope spectrum x sinc^2(n dx)
    n = np.linspace(n0, n1, 200_001)
    w = np.sinc(n * ROAD_DX_M) ** 2
    print(f"  analytic, slope of the linearly interpolated grid (x sinc^2(n dx)):"
          f" {100 * np.trapezoid(w[n > s], n[n > s]) / np.trapezoid(w, n):.1f} %")
    print("  removed by a moving average over the contact length l (analytic, 1 - integral of sinc^2(n l) sinc^2(n dx)"
          " over the band):")
    for length in CONTACT_LENGTHS_M:
        kept = np.sinc(n * length) ** 2 * w
        above = n > s
        print(f"    l = {length:.2f} m: {100 * (1 - np.trapezoid(kept, n) / np.trapezoid(w, n)):5.1f} % of the rate variance,"
              f" {100 * (1 - np.trapezoid(kept[above], n[above]) / np.trapezoid(w[above], n[above])):5.1f} % of that above"
              f" {s:g} cycle/m, {100 * (1 - np.trapezoid(kept[~above], n[~above]) / np.trapezoid(w[~above], n[~above])):4.1f} %"
              f" of that below")


def measured_shares() -> None:
    s = SPLIT_CYCLES_PER_M
    print(f"\nMeasured on class B, seeds {SEEDS.start}-{SEEDS.stop - 1}, 0-{ROAD_LENGTH_M:g} m (from 2 m: past the fade-in),"
          f" road rate at {SPEED_MPS:g} m/s")
    columns = "".join(f" {'l=' + format(c, '.2f'):>7}" for c in CONTACT_LENGTHS_M)
    header = f"  {'seed':>4} {'rate RMS m/s':>12} {'> 3 c/m':>8}" + columns
    print(header + "   (rate variance removed by the enveloping, %)")
    removed_all = []
    for seed in SEEDS:
        road = iso8608_road("B", seed, 0.0, ROAD_LENGTH_M)
        i0 = int(round(2.0 / ROAD_DX_M))
        n, power = _rate_spectrum(road.heights_m[i0:], ROAD_DX_M)
        share = power[n > s].sum() / power.sum()
        rate = np.diff(road.heights_m[i0:]) / ROAD_DX_M * SPEED_MPS
        removed = []
        for length in CONTACT_LENGTHS_M:
            env = envelope_road(road, length).heights_m[i0:]
            removed.append(1.0 - np.var(np.diff(env)) / np.var(np.diff(road.heights_m[i0:])))
        removed_all.append(removed)
        print(f"  {seed:4d} {np.std(rate):12.3f} {100 * share:7.1f}%" + "".join(f" {100 * r:6.1f}%" for r in removed))
    mean = np.mean(removed_all, axis=0)
    print("  mean" + " " * 22 + "".join(f" {100 * r:6.1f}%" for r in mean))


def contact_length_estimate() -> None:
    p = VehicleParams()
    print("\nContact patch length implied by the model's tyres: the chord 2 sqrt(2 R d - d^2) of a tyre of radius R")
    print("deflected d = static load / tyre rate (a geometric estimate; the carcass spreads the real patch further)")
    rear_radius_m = (190 * 0.55 * 2 + 17 * 25.4) / 2000  # ZX-10R rear 190/55 R17 (not a model parameter)
    for name, load, k_t, radius in (
        ("front", p.front_static_tyre_load_n, p.front_tyre_stiffness_n_per_m, p.front_tyre_rolling_radius_m),
        ("rear", p.rear_static_tyre_load_n, p.rear_tyre_stiffness_n_per_m, rear_radius_m),
    ):
        d = load / k_t
        chord = 2.0 * math.sqrt(2.0 * radius * d - d * d)
        print(f"  {name:5s}: load {load:6.1f} N, deflection {1000 * d:.2f} mm, R = {radius:.3f} m -> {1000 * chord:.0f} mm")


def main() -> None:
    analytic_shares()
    measured_shares()
    contact_length_estimate()


if __name__ == "__main__":
    main()
