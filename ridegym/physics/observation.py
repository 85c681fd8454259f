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
static equilibrium), 20 heave_rate_mps, 21 front_tyre_force_n, 22 rear_tyre_force_n, 23
road_front_m, 24 road_rear_m, 25 time_s. The layout is written once, as ``SENSOR_FIELDS`` and
``FULL_FIELDS`` (name, unit, meaning); :func:`observation_layout` gives it as data (policy cards
record it).

Body vertical velocity at an axle point is ``wheel velocity - travel rate`` (what skyhook uses).
"""

from __future__ import annotations

import numpy as np

from ridegym.physics import dynamics as dyn
from ridegym.physics.params import VehicleParams
from ridegym.physics.roads import MAX_DURATION_S, MAX_ROAD_HEIGHT_M

__all__ = [
    "SENSOR_NAMES",
    "FULL_NAMES",
    "OBS_BRAKE", "OBS_BANK", "OBS_SPEED", "OBS_TRAVEL_F", "OBS_TRAVEL_R", "OBS_RATE_F", "OBS_RATE_R",
    "OBS_PITCH_RATE", "OBS_ACCEL_F", "OBS_ACCEL_R", "OBS_WHEEL_VEL_F", "OBS_WHEEL_VEL_R", "OBS_DAMPING",
    "SENSOR_FIELDS",
    "FULL_FIELDS",
    "observation_names",
    "observation_layout",
    "observation_bounds",
    "write_observations",
]

# The layout, written once: (name, unit, meaning). Names, indices, bounds and the docstring table
# (checked by tests/test_observation_layout.py) follow from it; how the kernel computes each entry
# is its row of :data:`ridegym.physics.dynamics.FULL_OBS_SOURCES` (beside the kernel: numba's cache
# follows one source file), which :func:`~ridegym.physics.dynamics.write_observations` reads.
SENSOR_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("brake_pressure_bar", "bar", "front brake line pressure"),
    ("bank_angle_deg", "deg", "bank (roll) angle"),
    ("speed_mps", "m/s", "forward speed"),
    ("front_travel_m", "m", "front suspension travel, compression +"),
    ("rear_travel_m", "m", "rear suspension travel, compression +"),
    ("front_travel_rate_mps", "m/s", "front travel rate"),
    ("rear_travel_rate_mps", "m/s", "rear travel rate"),
    ("pitch_rate_radps", "rad/s", "pitch rate, nose-up +"),
    ("front_body_accel_mps2", "m/s^2", "body vertical acceleration at the fork"),
    ("rear_body_accel_mps2", "m/s^2", "body vertical acceleration at the shock"),
    ("front_wheel_velocity_mps", "m/s", "front wheel vertical velocity"),
    ("rear_wheel_velocity_mps", "m/s", "rear wheel vertical velocity"),
    ("front_compression_damping_nspm", "N s/m", "applied front compression damping"),
    ("front_rebound_damping_nspm", "N s/m", "applied front rebound damping"),
    ("rear_compression_damping_nspm", "N s/m", "applied rear compression damping"),
    ("rear_rebound_damping_nspm", "N s/m", "applied rear rebound damping"),
)
FULL_FIELDS: tuple[tuple[str, str, str], ...] = SENSOR_FIELDS + (
    ("heave_m", "m", "CoG heave from static equilibrium"),
    ("pitch_rad", "rad", "pitch from static equilibrium"),
    ("front_wheel_m", "m", "front wheel position from static equilibrium"),
    ("rear_wheel_m", "m", "rear wheel position from static equilibrium"),
    ("heave_rate_mps", "m/s", "CoG heave rate"),
    ("front_tyre_force_n", "N", "front tyre contact force"),
    ("rear_tyre_force_n", "N", "rear tyre contact force"),
    ("road_front_m", "m", "road height under the front wheel"),
    ("road_rear_m", "m", "road height under the rear wheel"),
    ("time_s", "s", "time since the episode start"),
)
SENSOR_NAMES = tuple(f[0] for f in SENSOR_FIELDS)
FULL_NAMES = tuple(f[0] for f in FULL_FIELDS)
# the indices of the entries controllers read, from the layout (an entry added before them moves them)
(OBS_BRAKE, OBS_BANK, OBS_SPEED, OBS_TRAVEL_F, OBS_TRAVEL_R, OBS_RATE_F, OBS_RATE_R, OBS_PITCH_RATE,
 OBS_ACCEL_F, OBS_ACCEL_R, OBS_WHEEL_VEL_F, OBS_WHEEL_VEL_R) = (SENSOR_NAMES.index(name) for name in (
    "brake_pressure_bar", "bank_angle_deg", "speed_mps", "front_travel_m", "rear_travel_m", "front_travel_rate_mps",
    "rear_travel_rate_mps", "pitch_rate_radps", "front_body_accel_mps2", "rear_body_accel_mps2",
    "front_wheel_velocity_mps", "rear_wheel_velocity_mps"))
OBS_DAMPING = slice(SENSOR_NAMES.index("front_compression_damping_nspm"), SENSOR_NAMES.index("rear_rebound_damping_nspm") + 1)
N_SENSORS = len(SENSOR_NAMES)
N_FULL = len(FULL_NAMES)
ACCEL_RANGE_MPS2 = dyn.ACCEL_RANGE_MPS2  # accelerometer full scale
# the kernel writes each entry as its row of dyn.FULL_OBS_SOURCES says: the same names, in the same order
assert SENSOR_NAMES == tuple(r[0] for r in dyn.SENSOR_OBS_SOURCES), "the kernel's sources and the layout disagree"
assert FULL_NAMES == tuple(r[0] for r in dyn.FULL_OBS_SOURCES), "the kernel's sources and the layout disagree"


def observation_names(kind: str = "sensors") -> tuple[str, ...]:
    if kind == "sensors":
        return SENSOR_NAMES
    if kind == "full":
        return FULL_NAMES
    raise ValueError(f"observation must be 'sensors' or 'full', got {kind!r}")


def observation_layout(kind: str = "sensors") -> list[dict[str, object]]:
    """The layout as data (index, name, unit, meaning), e.g. for a policy card."""
    fields = SENSOR_FIELDS if observation_names(kind) is SENSOR_NAMES else FULL_FIELDS
    return [{"index": i, "name": n, "unit": u, "meaning": m} for i, (n, u, m) in enumerate(fields)]


def _field_bounds(max_damping_n_s_per_m: float, p: VehicleParams) -> dict[str, tuple[float, float]]:
    """(low, high) of every field by name: the kernel's runaway limits (an episode ends before a
    state leaves them), sensor ranges (accelerometers saturate at +-50 g) and the road's bounds."""
    lever = max(p.cog_to_front_axle_m, p.cog_to_rear_axle_m)
    rate = 2 * dyn.MAX_RATE_M_PER_S + lever * dyn.MAX_PITCH_RATE_RAD_PER_S  # |wheel| + |heave| + |pitch lever|
    travel, vel = dyn.MAX_TRAVEL_M, dyn.MAX_RATE_M_PER_S
    # positions follow the road, whose heights are held within +-MAX_ROAD_HEIGHT_M; tyre forces
    # are reported up to TYRE_FORCE_RANGE_N (a load cell's range); time to the longest scenario
    pos = MAX_ROAD_HEIGHT_M + 2 * dyn.MAX_TRAVEL_M + 1.0
    sym = lambda v: (-v, v)  # noqa: E731
    bounds = {
        "brake_pressure_bar": (0.0, 20.0), "bank_angle_deg": sym(60.0), "speed_mps": (0.0, 100.0),
        "front_travel_m": sym(travel), "rear_travel_m": sym(travel),
        "front_travel_rate_mps": sym(rate), "rear_travel_rate_mps": sym(rate),
        "pitch_rate_radps": sym(dyn.MAX_PITCH_RATE_RAD_PER_S),
        "front_body_accel_mps2": sym(ACCEL_RANGE_MPS2), "rear_body_accel_mps2": sym(ACCEL_RANGE_MPS2),
        "front_wheel_velocity_mps": sym(vel), "rear_wheel_velocity_mps": sym(vel),
        "heave_m": sym(pos), "pitch_rad": sym(dyn.MAX_PITCH_RAD), "front_wheel_m": sym(pos), "rear_wheel_m": sym(pos),
        "heave_rate_mps": sym(vel), "front_tyre_force_n": (0.0, dyn.TYRE_FORCE_RANGE_N),
        "rear_tyre_force_n": (0.0, dyn.TYRE_FORCE_RANGE_N), "road_front_m": sym(MAX_ROAD_HEIGHT_M),
        "road_rear_m": sym(MAX_ROAD_HEIGHT_M), "time_s": (0.0, MAX_DURATION_S),
    }
    for name in SENSOR_NAMES[OBS_DAMPING]:
        bounds[name] = (0.0, max_damping_n_s_per_m)
    return bounds


def observation_bounds(kind: str, max_damping_n_s_per_m: float, params: VehicleParams | None = None,
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 arrays for ``kind`` (the travel-rate bound follows the bike's geometry)."""
    bounds = _field_bounds(max_damping_n_s_per_m, params if params is not None else VehicleParams())
    names = observation_names(kind)
    low = np.array([bounds[n][0] for n in names], dtype=np.float32)
    high = np.array([bounds[n][1] for n in names], dtype=np.float32)
    return low, high


# the writer lives beside the kernel: numba invalidates a cache per source file only
write_observations = dyn.write_observations
