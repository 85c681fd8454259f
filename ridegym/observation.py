"""The observation layout shared by the env, the vector env and ``simulate()`` controllers.

``"sensors"`` is what a bike's data logger could measure; ``"full"`` appends the model state
for research use. Bounds follow from the kernel's runaway limits (an episode ends before a
state leaves them) and from sensor ranges (accelerometers saturate at +-50 g).

===== =================================== ========= ===================
index name                                unit      range
===== =================================== ========= ===================
0     brake_pressure_bar                  bar       [0, 20]
1     bank_angle_deg                      deg       [-60, 60]
2     speed_mps                           m/s       [0, 100]
3     front_travel_m (compression +)      m         [-0.35, 0.35]
4     rear_travel_m                       m         [-0.35, 0.35]
5     front_travel_rate_mps               m/s       [-66, 66] (ZX-10R geometry)
6     rear_travel_rate_mps                m/s       [-66, 66]
7     pitch_rate_radps (nose-up +)        rad/s     [-20, 20]
8     front_body_accel_mps2 (at fork)     m/s^2     [-490.5, 490.5]
9     rear_body_accel_mps2 (at shock)     m/s^2     [-490.5, 490.5]
10    front_wheel_velocity_mps            m/s       [-25, 25]
11    rear_wheel_velocity_mps             m/s       [-25, 25]
12-15 applied damping: front comp, front  N s/m     [0, max damping]
      reb, rear comp, rear reb
===== =================================== ========= ===================

``"full"`` adds: 16 heave_m, 17 pitch_rad, 18 front_wheel_m, 19 rear_wheel_m (absolute, from
static equilibrium), 20 heave_rate_mps, 21 front_tyre_force_n, 22 rear_tyre_force_n,
23 road_front_m, 24 road_rear_m, 25 time_s.

Body vertical velocity at an axle point is ``wheel velocity - travel rate`` (what skyhook uses).
"""

from __future__ import annotations

import numpy as np

from . import dynamics as dyn
from .params import VehicleParams
from .roads import MAX_ROAD_HEIGHT_M
from .scenarios import MAX_DURATION_S

__all__ = [
    "SENSOR_NAMES",
    "FULL_NAMES",
    "OBS_BRAKE", "OBS_BANK", "OBS_SPEED", "OBS_TRAVEL_F", "OBS_TRAVEL_R", "OBS_RATE_F", "OBS_RATE_R",
    "OBS_PITCH_RATE", "OBS_ACCEL_F", "OBS_ACCEL_R", "OBS_WHEEL_VEL_F", "OBS_WHEEL_VEL_R", "OBS_DAMPING",
    "observation_names",
    "observation_bounds",
    "write_observations",
]

SENSOR_NAMES = (
    "brake_pressure_bar", "bank_angle_deg", "speed_mps", "front_travel_m", "rear_travel_m",
    "front_travel_rate_mps", "rear_travel_rate_mps", "pitch_rate_radps",
    "front_body_accel_mps2", "rear_body_accel_mps2", "front_wheel_velocity_mps", "rear_wheel_velocity_mps",
    "front_compression_damping_nspm", "front_rebound_damping_nspm",
    "rear_compression_damping_nspm", "rear_rebound_damping_nspm",
)
FULL_NAMES = SENSOR_NAMES + (
    "heave_m", "pitch_rad", "front_wheel_m", "rear_wheel_m", "heave_rate_mps",
    "front_tyre_force_n", "rear_tyre_force_n", "road_front_m", "road_rear_m", "time_s",
)
(OBS_BRAKE, OBS_BANK, OBS_SPEED, OBS_TRAVEL_F, OBS_TRAVEL_R, OBS_RATE_F, OBS_RATE_R, OBS_PITCH_RATE,
 OBS_ACCEL_F, OBS_ACCEL_R, OBS_WHEEL_VEL_F, OBS_WHEEL_VEL_R) = range(12)
OBS_DAMPING = slice(12, 16)
N_SENSORS = len(SENSOR_NAMES)
N_FULL = len(FULL_NAMES)
ACCEL_RANGE_MPS2 = dyn.ACCEL_RANGE_MPS2  # accelerometer full scale


def observation_names(kind: str = "sensors") -> tuple[str, ...]:
    if kind == "sensors":
        return SENSOR_NAMES
    if kind == "full":
        return FULL_NAMES
    raise ValueError(f"observation must be 'sensors' or 'full', got {kind!r}")


def observation_bounds(kind: str, max_damping_n_s_per_m: float, params: VehicleParams | None = None,
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 arrays for ``kind`` (the travel-rate bound follows the bike's geometry)."""
    p = params if params is not None else VehicleParams()
    lever = max(p.cog_to_front_axle_m, p.cog_to_rear_axle_m)
    rate = 2 * dyn.MAX_RATE_M_PER_S + lever * dyn.MAX_PITCH_RATE_RAD_PER_S  # |wheel| + |heave| + |pitch lever|
    travel = dyn.MAX_TRAVEL_M
    high = [20.0, 60.0, 100.0, travel, travel, rate, rate, dyn.MAX_PITCH_RATE_RAD_PER_S, ACCEL_RANGE_MPS2, ACCEL_RANGE_MPS2,
            dyn.MAX_RATE_M_PER_S, dyn.MAX_RATE_M_PER_S] + [max_damping_n_s_per_m] * 4
    low = [0.0, -60.0, 0.0] + [-v for v in high[3:12]] + [0.0] * 4
    if observation_names(kind) is FULL_NAMES:
        # positions follow the road, whose heights are held within +-MAX_ROAD_HEIGHT_M; tyre
        # forces are reported up to TYRE_FORCE_RANGE_N (a load cell's range); time to the
        # longest scenario
        pos = MAX_ROAD_HEIGHT_M + 2 * dyn.MAX_TRAVEL_M + 1.0
        f_max = dyn.TYRE_FORCE_RANGE_N
        low += [-pos, -dyn.MAX_PITCH_RAD, -pos, -pos, -dyn.MAX_RATE_M_PER_S, 0.0, 0.0,
                -MAX_ROAD_HEIGHT_M, -MAX_ROAD_HEIGHT_M, 0.0]
        high += [pos, dyn.MAX_PITCH_RAD, pos, pos, dyn.MAX_RATE_M_PER_S, f_max, f_max,
                 MAX_ROAD_HEIGHT_M, MAX_ROAD_HEIGHT_M, MAX_DURATION_S]
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


# the writer lives beside the kernel: numba invalidates a cache per source file only
write_observations = dyn.write_observations
