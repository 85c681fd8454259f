"""Episode logic shared by the single env and the native vector env.

:class:`EnvSettings` holds and validates every setting; :class:`EpisodeBatch` runs ``n`` episodes
on one :class:`~ridegym.engine.RideEngine`: actions -> damping, one kernel call per control
step, reward from the kernel's per-step sums, termination on failure, truncation at the
scenario's end. The single env is an ``EpisodeBatch`` of one, so both behave identically.

Reward (dense, per control step): ``-(w_f q_f + w_r q_r) - w_c q_c`` where ``q_f`` and ``q_r``
are the mean squared dynamic tyre load over the step, as a fraction of static load, about the
quasi-static load (static plus brake load transfer), and ``q_c`` the mean squared heave
acceleration in g. It is the per-step share of the variance behind the thesis's grip index
(4.6.1), so the episode return ranks dampings as the grip index does (tested). A numerical
failure ends the episode with ``failure_penalty_per_step`` times the control steps left (default
1.0, the per-step penalty of both tyres unloaded): the per-step rewards are never positive, so
without it ending an episode early would raise the return.
``objective="average"`` weighs front and rear equally (the thesis's average grip index),
``"front"`` uses the front alone (its braking objective), ``"rear"`` the rear.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from . import dynamics as dyn
from .actions import DampingRange
from .engine import BASE_DAMPING_N_S_PER_M, RideEngine, _is_number, validate_rates
from .observation import observation_bounds, observation_names
from .params import VehicleParams
from .roads import ROAD_DX_M
from .scenarios import INPUT_DT_S, Scenario, ScenarioInputs, TrainingSampler, resolve_scenario

__all__ = ["EnvSettings", "EpisodeBatch", "OBJECTIVES", "check_num_threads"]


OBJECTIVES = {"average": (0.5, 0.5), "front": (1.0, 0.0), "rear": (0.0, 1.0)}
BUILT_CACHE_SIZE = 16  # fixed scenarios whose built road and inputs a batch keeps


@dataclass(frozen=True)
class EnvSettings:
    """Settings of the env and the vector env (validated at construction).

    :param scenario: a scenario name, a :class:`Scenario`, ``"training"`` or a :class:`TrainingSampler`.
    :param physics_hz: integration rate [Hz] (default 10 kHz, thesis 4.9).
    :param control_hz: damping command rate [Hz], 50-1000, dividing ``physics_hz``.
    :param damper_delay_s: damper transport delay [s] (thesis 4.9: 0.003).
    :param valve_lag_s: first-order valve time constant [s].
    :param objective: ``"average"``, ``"front"`` or ``"rear"`` grip.
    :param comfort_weight: weight of the heave-acceleration term (0: grip only).
    :param failure_penalty_per_step: reward lost per control step left when an episode fails
        (1.0: as if both tyres carried no load for the rest of it), so failing never pays.
    :param observation: ``"sensors"`` or ``"full"``.
    :param initial_damping_n_s_per_m: damping applied before the first action.
    """

    scenario: object = "training"
    physics_hz: float = 10_000
    control_hz: float = 100
    damper_delay_s: float = 0.0
    valve_lag_s: float = 0.0
    params: VehicleParams = field(default_factory=VehicleParams)
    damping_range: DampingRange = field(default_factory=DampingRange)
    objective: str = "average"
    comfort_weight: float = 0.0
    failure_penalty_per_step: float = 1.0
    observation: str = "sensors"
    initial_damping_n_s_per_m: tuple[float, float, float, float] = tuple(BASE_DAMPING_N_S_PER_M)

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenario", resolve_scenario(self.scenario))
        if not _is_number(self.control_hz) or not 50 <= self.control_hz <= 1000:
            raise ValueError(f"control_hz must be in [50, 1000] Hz, got {self.control_hz!r}")
        validate_rates(self.physics_hz, self.control_hz, self.damper_delay_s, self.valve_lag_s)
        if not isinstance(self.params, VehicleParams):
            raise ValueError(f"params must be a VehicleParams, got {type(self.params).__name__}")
        if not isinstance(self.damping_range, DampingRange):
            raise ValueError(f"damping_range must be a DampingRange, got {type(self.damping_range).__name__}")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {tuple(OBJECTIVES)}, got {self.objective!r}")
        if not _is_number(self.comfort_weight) or not (
            math.isfinite(self.comfort_weight) and self.comfort_weight >= 0
        ):
            raise ValueError(f"comfort_weight must be a finite number >= 0, got {self.comfort_weight!r}")
        if not _is_number(self.failure_penalty_per_step) or self.failure_penalty_per_step < 0:
            raise ValueError(f"failure_penalty_per_step must be a finite number >= 0, got {self.failure_penalty_per_step!r}")
        observation_names(self.observation)
        c = np.asarray(self.initial_damping_n_s_per_m, dtype=np.float64)
        if c.shape != (4,) or not np.all(np.isfinite(c)) or np.any(c <= 0):
            raise ValueError(f"initial_damping_n_s_per_m must be 4 positive numbers, got {self.initial_damping_n_s_per_m!r}")
        lo, hi = self.damping_range.min_n_s_per_m, self.damping_range.max_n_s_per_m
        object.__setattr__(self, "initial_damping_n_s_per_m", tuple(float(v) for v in np.clip(c, lo, hi)))

    @classmethod
    def from_kwargs(cls, **kwargs: object) -> EnvSettings:
        known = set(cls.__dataclass_fields__)
        unknown = set(kwargs) - known
        if unknown:
            raise ValueError(f"unknown setting(s) {sorted(unknown)}; known: {sorted(known)}")
        return cls(**kwargs)

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return observation_bounds(self.observation, self.damping_range.max_n_s_per_m, self.params)


def check_num_threads(num_threads: object) -> int:
    """Validate a thread count for the kernel (1: the calling thread alone) against the threads
    numba may use (``NUMBA_NUM_THREADS``, the number of cores by default)."""
    import numba

    limit = numba.config.NUMBA_NUM_THREADS
    if not isinstance(num_threads, (int, np.integer)) or isinstance(num_threads, bool) or not 1 <= num_threads <= limit:
        raise ValueError(f"num_threads must be an integer in [1, {limit}] (numba's thread limit), got {num_threads!r}")
    return int(num_threads)


class EpisodeBatch:
    """``n`` independent episodes stepped together; slot ``i`` is reset with :meth:`reset_slot`."""

    def __init__(self, n: int, settings: EnvSettings, num_threads: int = 1) -> None:
        self.settings = settings
        self.num_threads = check_num_threads(num_threads)
        self.engine = RideEngine(
            n, settings.params, settings.physics_hz, settings.control_hz, settings.damper_delay_s,
            settings.valve_lag_s, observation=settings.observation,
        )
        self.n = n
        self.rngs = [np.random.default_rng() for _ in range(n)]
        self.scenarios: list[Scenario | None] = [None] * n
        self.steps = np.zeros(n, dtype=np.int64)
        self.max_steps = np.zeros(n, dtype=np.int64)
        w_f, w_r = OBJECTIVES[settings.objective]
        self.weights = np.array([w_f, w_r, float(settings.comfort_weight), float(settings.failure_penalty_per_step)])
        self.initial_damping = np.asarray(settings.initial_damping_n_s_per_m)
        self._all_active = np.ones(n, dtype=np.bool_)
        self._reward = np.zeros(n)
        self._q = np.zeros((n, 4))
        self._terminated = np.zeros(n, dtype=np.bool_)
        self._truncated = np.zeros(n, dtype=np.bool_)
        self._built: dict[Scenario, ScenarioInputs] = {}
        # one kernel call per control step: on the calling thread, or split over numba's threads
        parts = min(self.num_threads, n)
        self._control_step = partial(dyn.control_step_threaded, parts) if parts > 1 else dyn.control_step

    # ------------------------------------------------------------------ reset
    def reset_slot(self, i: int, seed: int | None = None, options: dict | None = None) -> None:
        """Start a new episode in slot ``i`` (``seed`` re-seeds its scenario draws)."""
        self.reset_slots([i], [seed], options)

    def reset_slots(self, slots, seeds=None, options: dict | None = None) -> None:
        """Start new episodes in ``slots`` (one seed per slot, or None), the same as
        :meth:`reset_slot` on each in turn. The scenarios are drawn slot by slot; their roads are
        then built shortest first, so that equal FFT lengths follow one another and reuse the
        FFT library's cached plans (the realisations do not depend on the order)."""
        slots = [int(i) for i in slots]
        seeds = [None] * len(slots) if seeds is None else list(seeds)
        drawn = [self._draw(i, seed, options) for i, seed in zip(slots, seeds)]
        order = sorted(range(len(slots)), key=lambda k: drawn[k][0].speed_mps * drawn[k][0].duration_s)
        built = {k: self._build(drawn[k][0], cache=drawn[k][2]) for k in order}
        for k, i in enumerate(slots):
            scenario, initial, _ = drawn[k]
            self.engine.load(i, built[k], initial)
            self.scenarios[i] = scenario
            self.steps[i] = 0
            self.max_steps[i] = int(math.ceil(self.engine.total_substeps[i] / self.engine.substeps - 1e-9))

    def _draw(self, i: int, seed: int | None, options: dict | None) -> tuple[Scenario, np.ndarray, bool]:
        """Slot ``i``'s next scenario and initial damping, and whether its build may be kept: a
        fixed scenario (not drawn by a sampler) whose road is not read from a file."""
        if seed is not None:
            self.rngs[i] = np.random.default_rng(seed)
        options = dict(options or {})
        spec = resolve_scenario(options.pop("scenario")) if "scenario" in options else self.settings.scenario
        damping = options.pop("initial_damping_n_s_per_m", None)
        if options:
            raise ValueError(f"unknown reset option(s) {sorted(options)}; known: scenario, initial_damping_n_s_per_m")
        sampled = isinstance(spec, TrainingSampler)
        scenario = spec.sample(self.rngs[i]) if sampled else spec
        initial = self.initial_damping if damping is None else np.asarray(damping, dtype=np.float64)
        if initial.shape != (4,) or not np.all(np.isfinite(initial)) or np.any(initial <= 0):
            raise ValueError(f"initial_damping_n_s_per_m must be 4 positive numbers, got {damping!r}")
        rng = self.settings.damping_range
        keep = not sampled and scenario.road_csv is None
        return scenario, np.clip(initial, rng.min_n_s_per_m, rng.max_n_s_per_m), keep

    def _build(self, scenario: Scenario, cache: bool) -> ScenarioInputs:
        """The scenario's road and inputs; with ``cache``, built once and kept (the engine copies
        them, so one build serves every reset of that scenario)."""
        if not cache:
            return scenario.build(self.settings.params.wheelbase_m)
        inputs = self._built.get(scenario)
        if inputs is None:
            inputs = scenario.build(self.settings.params.wheelbase_m)
            if len(self._built) >= BUILT_CACHE_SIZE:
                self._built.pop(next(iter(self._built)))  # the oldest
            self._built[scenario] = inputs
        return inputs

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray, active: np.ndarray | None = None):
        """Advance every slot (or only ``active`` ones) one control step.

        One numba call maps the actions, runs the kernel and computes rewards and flags.
        :returns: (reward, terminated, truncated, (q_front, q_rear, q_comfort, q_failure)) arrays of length n
            (views, overwritten by the next step); ``engine.obs`` holds the new observations.
        """
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.n, 4):
            raise ValueError(f"actions must have shape ({self.n}, 4), got {a.shape}")
        e = self.engine
        rng = self.settings.damping_range
        if active is None:
            active = self._all_active
        ok = self._control_step(
            a, rng.min_n_s_per_m, rng.max_n_s_per_m, rng.mapping == "log", active, self.weights,
            e.command, e.state, e.packed, e.road, e.road_start, ROAD_DX_M, e.series, INPUT_DT_S, e.dt_s,
            e.substeps, e.total_substeps, e.valve_alpha, e.delay_buf, e.delay_pos, e.acc, e.block, e.status, e.trace,
            self.steps, self.max_steps, self._reward, self._q, self._terminated, self._truncated, e.obs,
        )
        if not ok:
            raise ValueError(f"action holds NaN: {actions!r}")
        return self._reward, self._terminated, self._truncated, (self._q[:, 0], self._q[:, 1], self._q[:, 2], self._q[:, 3])

    def episode_info(self, i: int) -> dict:
        """Thesis indexes and ride metrics of slot ``i``'s episode so far, with its scenario."""
        m = self.engine.metrics(i)
        m["scenario"] = self.scenarios[i].name if self.scenarios[i] is not None else ""
        return m

    def failure(self, i: int) -> str:
        return dyn.FAILURE_REASONS.get(int(self.engine.status[i]), "")

