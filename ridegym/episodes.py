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
from dataclasses import dataclass

import numpy as np

from . import dynamics as dyn
from .engine import BASE_DAMPING_N_S_PER_M, RideEngine
from .observation import observation_bounds
from .scenarios import Scenario, ScenarioInputs, TrainingSampler, resolve_scenario
from .settings import RideSettings, is_number

__all__ = ["EnvSettings", "EpisodeBatch", "OBJECTIVES"]


OBJECTIVES = {"average": (0.5, 0.5), "front": (1.0, 0.0), "rear": (0.0, 1.0)}
BUILT_CACHE_SIZE = 16  # fixed scenarios whose built road and inputs a batch keeps


@dataclass(frozen=True)
class EnvSettings(RideSettings):
    """Settings of the env and the vector env (validated at construction): the simulation
    settings of :class:`~ridegym.settings.RideSettings` (params, physics_hz, control_hz,
    damper_delay_s, delay_model, valve_lag_s, damping_range, observation; one range each, stated
    there) and the episode's own:

    :param scenario: a scenario name, a :class:`Scenario`, ``"training"`` or a :class:`TrainingSampler`.
    :param objective: ``"average"``, ``"front"`` or ``"rear"`` grip.
    :param comfort_weight: weight of the heave-acceleration term (0: grip only).
    :param failure_penalty_per_step: reward lost per control step left when an episode fails
        (1.0: as if both tyres carried no load for the rest of it), so failing never pays.
    :param initial_damping_n_s_per_m: damping applied before the first action.
    """

    scenario: object = "training"
    objective: str = "average"
    comfort_weight: float = 0.0
    failure_penalty_per_step: float = 1.0
    initial_damping_n_s_per_m: tuple[float, float, float, float] = tuple(BASE_DAMPING_N_S_PER_M)

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "scenario", resolve_scenario(self.scenario))
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {tuple(OBJECTIVES)}, got {self.objective!r}")
        if not is_number(self.comfort_weight) or self.comfort_weight < 0:
            raise ValueError(f"comfort_weight must be a finite number >= 0, got {self.comfort_weight!r}")
        if not is_number(self.failure_penalty_per_step) or self.failure_penalty_per_step < 0:
            raise ValueError(f"failure_penalty_per_step must be a finite number >= 0, got {self.failure_penalty_per_step!r}")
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


class EpisodeBatch:
    """``n`` independent episodes stepped together; slot ``i`` is reset with :meth:`reset_slot`."""

    def __init__(self, n: int, settings: EnvSettings, num_threads: int = 1) -> None:
        self.settings = settings
        self.engine = RideEngine(n, settings=settings, num_threads=num_threads)
        self.num_threads = self.engine.num_threads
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
        rng = settings.damping_range
        self._episode = (
            float(rng.min_n_s_per_m), float(rng.max_n_s_per_m), dyn.MAP_LOG if rng.mapping == "log" else dyn.MAP_LINEAR,
            self.weights, self.steps,
            self.max_steps, self._reward, self._q, self._terminated, self._truncated, self.engine.obs,
        )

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
        fixed scenario (not drawn by a sampler) whose road and inputs are not read from files."""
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
        keep = not sampled and scenario.road_csv is None and scenario.inputs_csv is None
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
        if active is None:
            active = self._all_active
        if not self.engine.control_step(a, active, self._episode):
            raise ValueError(f"action holds NaN: {actions!r}")
        return self._reward, self._terminated, self._truncated, (self._q[:, 0], self._q[:, 1], self._q[:, 2], self._q[:, 3])

    def episode_info(self, i: int) -> dict:
        """Thesis indexes and ride metrics of slot ``i``'s episode so far, with its scenario."""
        m = self.engine.metrics(i)
        m["scenario"] = self.scenarios[i].name if self.scenarios[i] is not None else ""
        return m

    def failure(self, i: int) -> str:
        return dyn.FAILURE_REASONS.get(int(self.engine.status[i]), "")

