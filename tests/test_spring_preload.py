"""Springs preloaded at full extension (``front_spring_preload_m`` / ``rear_spring_preload_m``,
docs/MODEL.md section 4): with a preload the spring force is nonzero everywhere inside the
travel, from the top-out to the bump stop; without one (the default, the thesis's geometry) the
seated springs leave their seats 16.7 mm (front) and 21.3 mm (rear) before the top-out."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ridegym
from ridegym.physics import dynamics as dyn
from ridegym.physics.params import BANK_MODELS, VehicleParams

CORNERS = (("front", dyn.P_KF, dyn.P_SAGF, dyn.P_LFR, dyn.P_LFC), ("rear", dyn.P_KR, dyn.P_SAGR, dyn.P_LRR, dyn.P_LRC))
FRACTION = st.floats(0.0, 1.0, exclude_max=True)  # of the corner's sag: preload in [0, sag)


def _preloaded(front_fraction: float, rear_fraction: float, **kw) -> VehicleParams:
    sag = VehicleParams(**kw)
    return VehicleParams(front_spring_preload_m=front_fraction * sag.front_sag_m,
                         rear_spring_preload_m=rear_fraction * sag.rear_sag_m, **kw)


@settings(max_examples=300, deadline=None)
@given(front=FRACTION, rear=FRACTION, bank_deg=st.floats(0.0, 60.0), bank_model=st.sampled_from(BANK_MODELS),
       where=st.floats(0.0, 1.0, exclude_min=True, exclude_max=True))
def test_preloaded_spring_force_is_nonzero_inside_the_travel(front, rear, bank_deg, bank_model, where):
    """The kernel's spring law on the kernel's packed parameters, at any travel strictly between
    the top-out and the bump stop, at any bank angle."""
    packed = dyn.pack_params(_preloaded(front, rear, bank_model=bank_model))
    k_scale = math.cos(math.radians(bank_deg)) if bank_model == "thesis" else 1.0
    for _, k, sag, topout, limit in CORNERS:
        travel = -packed[topout] + where * (packed[topout] + packed[limit])
        if not -packed[topout] < travel < packed[limit]:  # rounding put it on a limit
            continue
        assert dyn._spring_force(packed[k], packed[sag], travel, k_scale, 0.0) > 0.0


def test_default_springs_leave_their_seats_inside_the_travel():
    packed = dyn.pack_params(VehicleParams())
    for name, k, sag, topout, _ in CORNERS:
        unseated = -packed[topout] + 0.5 * (packed[topout] - packed[sag])  # between the free length and the top-out
        assert dyn._spring_force(packed[k], packed[sag], unseated, 1.0, 0.0) == 0.0, name
    p = VehicleParams()
    assert round((p.front_rebound_limit_m - p.front_sag_m) * 1e3, 1) == 16.7
    assert round((p.rear_rebound_limit_m - p.rear_sag_m) * 1e3, 1) == 21.3


STEP = ridegym.make_scenario("step", step_rise_time_s=0.04, duration_s=1.0)  # unseated front: 0.51-0.71 s


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(front=FRACTION, rear=FRACTION)
def test_preloaded_springs_stay_seated_through_the_thesis_step(front, rear):
    """The whole kernel: on the 0.04 s step at 3000 N s/m, every substep whose travel lies inside
    the travel has a spring force (the default hangs the front free for 0.19 s there)."""
    p = _preloaded(front, rear)
    trace = ridegym.simulate(STEP, damping=[3000.0] * 4, params=p).trace
    for name, topout, limit in (("front", p.front_topout_m, p.front_compression_limit_m),
                                ("rear", p.rear_topout_m, p.rear_compression_limit_m)):
        travel = trace[f"{name}_travel_m"].to_numpy()
        inside = (travel > -topout) & (travel < limit)
        assert inside.any()
        assert np.all(trace[f"{name}_spring_force_n"].to_numpy()[inside] > 0.0), name


def test_default_front_hangs_without_spring_force_after_the_thesis_step():
    p = VehicleParams()
    trace = ridegym.simulate(STEP, damping=[3000.0] * 4, params=p).trace
    travel = trace["front_travel_m"].to_numpy()
    inside = (travel > -p.front_topout_m) & (travel < p.front_compression_limit_m)
    unseated_s = np.sum(inside & (trace["front_spring_force_n"].to_numpy() == 0.0)) / 10_000.0
    assert 0.15 < unseated_s < 0.25  # 0.19 s
