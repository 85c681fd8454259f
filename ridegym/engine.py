"""RideEngine: the batched simulation that the env, the vector env and ``simulate()`` share.

It owns the kernel's arrays for ``n_envs`` bikes, loads a scenario into any slot, advances all
slots one control step (``physics_hz / control_hz`` substeps) in one numba call, and reads out
observations, reward sums, metrics and traces. The kernel is :func:`ridegym.dynamics.advance`.
"""

from __future__ import annotations

import math

import numpy as np

from . import dynamics as dyn
from .metrics import metrics_from_sums
from .observation import N_FULL, N_SENSORS, write_observations
from .params import VehicleParams
from .roads import ROAD_DX_M
from .scenarios import INPUT_DT_S, SERIES_COLUMNS, ScenarioInputs

__all__ = ["RideEngine", "validate_rates", "BASE_DAMPING_N_S_PER_M"]

# thesis base setting, section 4.1: 2.5 N s/mm compression, 3.0 N s/mm rebound, front and rear
BASE_DAMPING_N_S_PER_M = np.array([2500.0, 3000.0, 2500.0, 3000.0])


def _is_number(x: object) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) and math.isfinite(x)


def validate_rates(physics_hz: float, control_hz: float, damper_delay_s: float, valve_lag_s: float) -> tuple[int, int]:
    """Check the timing settings; return (substeps per control step, delay in substeps)."""
    if not _is_number(physics_hz) or not 1_000 <= physics_hz <= 200_000:
        raise ValueError(f"physics_hz must be in [1000, 200000] Hz, got {physics_hz!r}")
    if not _is_number(control_hz) or not 1 <= control_hz <= physics_hz:
        raise ValueError(f"control_hz must be in [1, physics_hz = {physics_hz}] Hz, got {control_hz!r}")
    ratio = physics_hz / control_hz
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise ValueError(
            f"control_hz ({control_hz}) must divide physics_hz ({physics_hz}) into a whole number of substeps"
        )
    if not _is_number(damper_delay_s) or not 0.0 <= damper_delay_s <= 0.05:
        raise ValueError(f"damper_delay_s must be in [0, 0.05] s, got {damper_delay_s!r}")
    delay_steps = damper_delay_s * physics_hz
    if damper_delay_s > 0 and delay_steps < 1.0 - 1e-9:
        raise ValueError(
            f"damper_delay_s ({damper_delay_s}) is shorter than the physics step ({1 / physics_hz} s)"
        )
    if abs(delay_steps - round(delay_steps)) > 1e-6:
        raise ValueError(
            f"damper_delay_s ({damper_delay_s}) must be a whole number of physics steps (1/{physics_hz} s)"
        )
    if not _is_number(valve_lag_s) or not 0.0 <= valve_lag_s <= 0.1:
        raise ValueError(f"valve_lag_s must be in [0, 0.1] s, got {valve_lag_s!r}")
    return int(round(ratio)), int(round(delay_steps))


class RideEngine:
    """``n_envs`` bikes advanced together by the one kernel.

    :param params: vehicle parameters (shared by all slots).
    :param physics_hz: integration rate [Hz]; ``control_hz``: rate at which damping may change.
    :param damper_delay_s: transport delay of the damper force (thesis 4.9) [s].
    :param valve_lag_s: first-order time constant of the damping valve [s] (0: none).
    :param trace_steps: substeps of trace to keep per slot (0: no trace).
    :param observation: ``"sensors"`` or ``"full"`` (see :mod:`ridegym.observation`).
    """

    def __init__(
        self,
        n_envs: int,
        params: VehicleParams | None = None,
        physics_hz: float = 10_000,
        control_hz: float = 100,
        damper_delay_s: float = 0.0,
        valve_lag_s: float = 0.0,
        trace_steps: int = 0,
        observation: str = "sensors",
    ) -> None:
        if not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}")
        if params is None:
            params = VehicleParams()
        if not isinstance(params, VehicleParams):
            raise ValueError(f"params must be a VehicleParams, got {type(params).__name__}")
        self.substeps, delay_steps = validate_rates(physics_hz, control_hz, damper_delay_s, valve_lag_s)
        if observation not in ("sensors", "full"):
            raise ValueError(f"observation must be 'sensors' or 'full', got {observation!r}")
        self.n_envs = int(n_envs)
        self.params = params
        self.physics_hz = float(physics_hz)
        self.control_hz = float(control_hz)
        self.dt_s = 1.0 / self.physics_hz
        self.damper_delay_s = float(damper_delay_s)
        self.valve_lag_s = float(valve_lag_s)
        self.valve_alpha = 1.0 if valve_lag_s == 0 else 1.0 - math.exp(-self.dt_s / valve_lag_s)
        self.packed = dyn.pack_params(params)
        n = self.n_envs
        self.state = np.zeros((n, dyn.STATE_SIZE))
        self.command = np.tile(BASE_DAMPING_N_S_PER_M, (n, 1))
        self.acc = np.zeros((n, dyn.ACC_SIZE))
        self.block = np.zeros((n, dyn.BLOCK_SIZE))
        self.status = np.zeros(n, dtype=np.int64)
        self.delay_buf = np.zeros((n, delay_steps, 2))
        self.delay_pos = np.zeros(n, dtype=np.int64)
        self.road = np.zeros((n, 2))
        self.road_start = np.zeros(n)
        self.series = np.zeros((n, 2, SERIES_COLUMNS))
        self.series[:, :, 3:] = 1.0  # cos(0), 1/cos(0)
        self.trace = np.zeros((n, int(trace_steps), dyn.TRACE_SIZE))
        self.obs = np.zeros((n, N_FULL if observation == "full" else N_SENSORS), dtype=np.float32)
        self.inputs: list[ScenarioInputs | None] = [None] * n
        self.total_substeps = np.zeros(n, dtype=np.int64)

    # ------------------------------------------------------------------ loading
    def load(self, i: int, inputs: ScenarioInputs, initial_damping_n_s_per_m: np.ndarray | None = None) -> None:
        """Put slot ``i`` at static equilibrium at the start of ``inputs``."""
        road = inputs.road
        if not math.isclose(road.dx_m, ROAD_DX_M):
            raise ValueError("all roads in one engine must share dx_m")
        self._fit(i, road.heights_m, inputs)
        self.road_start[i] = road.start_m
        self.inputs[i] = inputs
        brake, bank, speed = inputs.series[0]
        wheelbase = self.params.wheelbase_m
        u_front, u_rear = road.height_at(np.array([0.0, -wheelbase]))
        if bank == 0.0 and u_front == 0.0 and u_rear == 0.0:
            q = np.zeros(4)  # level road at zero bank: the equilibrium positions are the origin
        else:
            q = dyn.static_offsets(self.params, bank, u_front, u_rear)
        s = self.state[i]
        s[:] = 0.0
        s[dyn.S_Z:dyn.S_ZRU + 1] = q
        s[dyn.S_BRAKE], s[dyn.S_BANK], s[dyn.S_SPEED] = brake, bank, speed
        s[dyn.S_FTF], s[dyn.S_FTR] = self.params.front_static_tyre_load_n, self.params.rear_static_tyre_load_n
        damping = BASE_DAMPING_N_S_PER_M if initial_damping_n_s_per_m is None else initial_damping_n_s_per_m
        applied = np.asarray(damping, dtype=np.float64).copy()
        applied[:2] *= self.packed[dyn.P_DAMPSCALE]  # caster projection: fork only
        s[dyn.S_CFC:dyn.S_CRR + 1] = applied
        self.command[i] = damping
        self.acc[i] = 0.0
        self.status[i] = 0
        self.delay_buf[i] = 0.0
        self.delay_pos[i] = 0
        self.total_substeps[i] = int(round(inputs.duration_s * self.physics_hz))
        if self.trace.shape[1]:
            self.trace[i] = 0.0

    def _fit(self, i: int, heights: np.ndarray, inputs: ScenarioInputs) -> None:
        """Copy a road and the input series into slot ``i``, growing the shared arrays if needed."""
        n_series = inputs.series.shape[0]
        if heights.size > self.road.shape[1]:
            grown = np.empty((self.n_envs, heights.size))
            grown[:, : self.road.shape[1]] = self.road
            grown[:, self.road.shape[1]:] = self.road[:, -1:]
            self.road = grown
        if n_series > self.series.shape[1]:
            grown = np.empty((self.n_envs, n_series, SERIES_COLUMNS))
            grown[:, : self.series.shape[1]] = self.series
            grown[:, self.series.shape[1]:] = self.series[:, -1:]
            self.series = grown
        self.road[i, : heights.size] = heights
        self.road[i, heights.size:] = heights[-1]
        inputs.kernel_series(out=self.series[i, :n_series])
        self.series[i, n_series:] = self.series[i, n_series - 1]

    # ------------------------------------------------------------------ stepping
    def advance(self, command_n_s_per_m: np.ndarray | None = None, substeps: int | None = None) -> None:
        """Advance every healthy slot one control step (or ``substeps``) with the command held."""
        if command_n_s_per_m is not None:
            self.command[:] = command_n_s_per_m
        dyn.advance(
            self.state, self.command, self.packed, self.road, self.road_start, ROAD_DX_M, self.series,
            INPUT_DT_S, self.dt_s, self.substeps if substeps is None else int(substeps), self.total_substeps,
            self.valve_alpha,
            self.delay_buf, self.delay_pos, self.acc, self.block, self.status, self.trace,
        )

    def observe(self) -> np.ndarray:
        """Observations of every slot (a view, overwritten by the next call)."""
        write_observations(self.state, self.packed, self.obs)
        return self.obs

    # ------------------------------------------------------------------ read-out
    def metrics(self, i: int) -> dict[str, float | str]:
        """Thesis indexes and ride metrics of slot ``i`` over the episode so far."""
        m = metrics_from_sums(self.acc[i], self.params, self.dt_s)
        m["failure"] = dyn.FAILURE_REASONS[int(self.status[i])]
        return m

    def trace_frame(self, i: int):
        """The recorded trace of slot ``i`` as a pandas DataFrame (physics-rate rows)."""
        import pandas as pd

        n = min(int(self.state[i, dyn.S_STEP]), self.trace.shape[1])
        return pd.DataFrame(self.trace[i, :n].copy(), columns=list(dyn.TRACE_COLUMNS), copy=False)
