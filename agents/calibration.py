"""The ``knock_hill_2013`` parameter preset: one parameter fitted to the thesis's logged dive.

The thesis's Knock Hill data (section 4.5, Figure 4-42) show 105-110 mm of front fork travel at
12 bar of brake line pressure. The printed parameters give a few millimetres (docs/MODEL.md
section 11): a fork of 79.3 kN/m cannot dive 0.1 m under 12 bar of load transfer. The preset
keeps every printed value but reads the fork springs as rates along the fork axis (projected
onto the wheel by cos^2 of the caster), adds the brake force's pro-dive component along the fork,
and scales the two fork springs by the one factor that puts the 12 bar hold of the braking
scenario in the middle of the logged band. The logged travel pins down one number, so one is
fitted.

    python -m ridegym.agents.calibration        # prints the fit and the travels at 6 and 12 bar
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.optimize import brentq

from ridegym.envs.simulate import simulate
from ridegym.physics.params import VehicleParams
from ridegym.physics.scenarios import make_scenario

__all__ = ["hold_fork_travel_m", "fit_fork_scale", "LOGGED_FORK_TRAVEL_M", "main"]

LOGGED_FORK_TRAVEL_M = (0.105, 0.110)  # thesis 4.5, Figure 4-42, at 12 bar
BASE_DAMPING_N_S_PER_M = (2500.0, 3000.0, 2500.0, 3000.0)


def hold_fork_travel_m(params: VehicleParams, brake_bar: float) -> float:
    """Mean front fork travel from full extension [m] over the hold of the thesis's braking
    programme (0.75-2.0 s of the ``braking`` scenario at ``brake_bar``), base damping."""
    scenario = make_scenario("braking", brake_peak_bar=float(brake_bar))
    trace = simulate(scenario, damping=BASE_DAMPING_N_S_PER_M, params=params).trace
    assert trace is not None  # recorded (record_trace=True)
    hold = (trace["time_s"] >= scenario.brake_ramp_s) & (trace["time_s"] <= scenario.brake_ramp_s + scenario.brake_hold_s)
    return float(trace.loc[hold, "front_fork_travel_m"].mean())


def _preset_with_scale(scale: float) -> VehicleParams:
    thesis = VehicleParams()
    return VehicleParams(
        caster_projection=True,
        brake_pro_dive=True,
        fork_spring_left_n_per_m=thesis.fork_spring_left_n_per_m * scale,
        fork_spring_right_n_per_m=thesis.fork_spring_right_n_per_m * scale,
    )


def fit_fork_scale(target_m: float = float(np.mean(LOGGED_FORK_TRAVEL_M))) -> float:
    """The fork-spring factor whose 12 bar hold travel is ``target_m`` (Brent's method)."""
    return float(brentq(lambda s: hold_fork_travel_m(_preset_with_scale(s), 12.0) - target_m, 0.05, 1.0, xtol=1e-5))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ridegym.agents.calibration", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.parse_args(argv)
    scale = fit_fork_scale()
    fitted = _preset_with_scale(scale)
    print(f"fork spring factor {scale:.5f}: fork rates {fitted.fork_spring_left_n_per_m:.0f} + "
          f"{fitted.fork_spring_right_n_per_m:.0f} N/m along the fork, wheel rate {fitted.front_spring_n_per_m:.0f} N/m")
    shipped = VehicleParams.preset("knock_hill_2013")
    for name, p in (("thesis", VehicleParams.preset("thesis")), ("knock_hill_2013 (shipped)", shipped)):
        for bar in (6.0, 12.0):
            print(f"{name:>26}: {bar:4.0f} bar -> fork travel {hold_fork_travel_m(p, bar) * 1e3:6.1f} mm "
                  f"(static {p.front_topout_m / np.cos(np.radians(p.caster_angle_deg)) * 1e3:5.1f} mm)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
