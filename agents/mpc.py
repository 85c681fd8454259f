"""Sampling-based model-predictive damping control on the ride kernel itself: an upper bound
(``mpc_preview``) and a state-feedback baseline (``mpc_state``).

Each decision the controller clones the plant's slot (:meth:`ridegym.physics.engine.RideEngine.snapshot`)
into every slot of ONE batched rollout engine with the plant's own settings (physics rate, delay
model, damper delay, valve lag), one slot per candidate damping sequence, and advances them all
together through the horizon. A candidate is ``horizon_steps`` x 4 coefficients in the env's
action space (:func:`ridegym.physics.actions.action_to_damping`: the log domain of the damping range),
each held over one control step. Its score is the episode's grip index so far plus the horizon,
read from the kernel's accumulators (the average grip index is built from sums of tyre-force
deviations, so the score of a rollout is the whole-episode-so-far metric at the end of its
horizon); a rollout that fails (a kernel runaway) scores below every completed one. After the horizon
each rollout holds the base damping for ``tail_s`` before it is scored (a terminal cost for the
state a plan leaves behind). The optimiser is the cross-entropy method (default; MPPI,
``MPCSettings.method``, measured alike in docs/BOUNDS.md, CEM slightly ahead for the bound).

Fortified receding horizon (``verify``): the controller keeps the plan it follows (its horizon,
then the base damping to the end of the episode) and the whole-episode score of that plan; each
decision the best candidates are rolled out to the end of the episode the same way and replace
it only when they score higher. On an exact model (``mpc_preview``) the realised episode then
equals the last prediction and is never below the base policy's episode: with the base policy
the per-episode optimal passive damping (:func:`passive_floor`, computed when the plant is
attached), the bound is never below the passive floor, whatever the delay model. Without it a
greedy horizon under the thesis's delay model steers into the delay's instability and ends
below passive (docs/BOUNDS.md).

What each variant knows (nothing else is read from the plant):

========================= ======================================= ==========================
information               ``mpc_preview`` (clairvoyant bound)     ``mpc_state`` (baseline)
========================= ======================================= ==========================
model state (body, wheels, the plant's exact state              the plant's exact state (a
valves, delay line)                                               perfect state observer)
road behind the front     true road                               true road: the front wheel
wheel (the rear's road)                                           has passed it (wheelbase
                                                                  preview of the rear)
road ahead of the front   true road (the scenario's future)       held flat at the height now
wheel                                                             under the front wheel
brake, bank, speed        the scenario's future programme         held at their present values
vehicle parameters        exact                                   exact
========================= ======================================= ==========================

Why flat ahead: an ISO 8608 road's displacement PSD falls as ``n^-2``, the spectrum of an
integrated white noise (a random walk in distance), whose expectation of any future height given
the past is the present height; "flat at the last height" is therefore the class-conditional
expectation of the road ahead (its realisation is not known, so the rollout uses its mean).

``mpc_preview`` is not a controller a bike can have: it is a bound on what any schedule of the
semi-active damper could reach on this model, labelled so wherever it is reported (a lower
estimate of the true optimum: a better optimiser can only raise it). The plant must run in :func:`ridegym.envs.evaluation.drive`
(the benchmark, :func:`ridegym.simulate`), which hands the controller its slot through
:func:`ridegym.envs.evaluation.attach_plant`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from ridegym.agents.optimise import OBJECTIVES, PassiveOptimum, optimise_passive, passive_batch_width

from ridegym.controllers.base import DampingController, DampingRange
from ridegym.physics import dynamics as dyn
from ridegym.physics.actions import action_to_damping, damping_to_action
from ridegym.physics.engine import BASE_DAMPING_N_S_PER_M, RideEngine, SlotState
from ridegym.physics.metrics import RMS_FLOOR
from ridegym.physics.roads import ROAD_DX_M
from ridegym.physics.scenarios import Scenario
from ridegym.physics.settings import RideSettings, is_number

__all__ = [
    "MPCSettings",
    "SamplingMPC",
    "MPCPreview",
    "MPCState",
    "VARIANTS",
    "METHODS",
    "rollout_scores",
    "state_model_snapshot",
    "make_mpc",
    "passive_floor",
]

VARIANTS = ("preview", "state")
METHODS = ("cem", "mppi")
BASE_POLICIES = ("auto", "passive_floor", "initial")
#: score of a failed rollout: below any completed one (a grip index is > 0), later failures higher
FAILED_SCORE = -1.0
#: road kept behind the rear wheel in the state variant's road window [m]
REAR_MARGIN_M = 0.1


@dataclass(frozen=True)
class MPCSettings:
    """Settings of :class:`SamplingMPC` (ValueError naming the field when invalid).

    :param horizon_steps: control steps per rollout.
    :param samples: candidate sequences per iteration (slots of the rollout engine).
    :param iterations: optimiser iterations per decision.
    :param elite_fraction: share of the candidates the CEM refits to (at least one).
    :param control_hz: decision rate [Hz] (None: the plant's control rate); its period must be a
        whole number of the plant's control steps: between decisions the command is held.
    :param smoothing: weight of the previous distribution in each update (0: none).
    :param initial_std: sampling spread at the start of each decision [action units, of 2].
    :param min_std: floor of the spread [action units].
    :param method: ``"cem"`` (cross-entropy) or ``"mppi"`` (exponentially weighted mean).
    :param temperature: MPPI's temperature, in units of the iteration's score spread.
    :param tail_s: after the horizon, each rollout holds the initial damping (default the
        passive base) this long [s] before it is scored: a terminal cost for the state the plan
        leaves (stored energy, a growing oscillation), which a greedy horizon does not see.
    :param verify: candidates (the best ones) checked each decision against the plan followed so
        far over the whole rest of the episode (then the base damping); 0: off, follow the
        horizon's best (plain receding horizon).
    :param base_policy: the damping held after a plan (tail, verification) and planned at the
        start: ``"passive_floor"`` (per-episode optimal passive damping; clairvoyant, so
        mpc_preview only), ``"initial"`` (the controller's initial damping), ``"auto"``: the first
        for mpc_preview, the second for mpc_state.
    :param floor_iterations: L-BFGS-B iterations of the floor (:func:`passive_floor`).
    :param objective: ``"average"``, ``"front"`` or ``"rear"`` grip index.
    :param seed: seed of the sampling; the controller is deterministic for a seed.
    """

    horizon_steps: int = 8
    samples: int = 48
    iterations: int = 3
    elite_fraction: float = 0.125
    control_hz: float | None = 100.0
    smoothing: float = 0.0
    initial_std: float = 0.5
    min_std: float = 0.02
    method: str = "cem"
    temperature: float = 0.1
    tail_s: float = 0.1
    verify: int = 4
    base_policy: str = "auto"
    floor_iterations: int = 60
    objective: str = "average"
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("horizon_steps", "samples", "iterations", "seed", "verify", "floor_iterations"):
            v = getattr(self, name)
            low = 0 if name in ("seed", "verify") else 1
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < low:
                raise ValueError(f"MPCSettings.{name} must be an integer >= {low}, got {v!r}")
        if self.samples < 2:
            raise ValueError(f"MPCSettings.samples must be >= 2 (the mean and one draw), got {self.samples!r}")
        if not is_number(self.elite_fraction) or not 0.0 < self.elite_fraction <= 1.0:
            raise ValueError(f"MPCSettings.elite_fraction must be in (0, 1], got {self.elite_fraction!r}")
        if self.control_hz is not None and (not is_number(self.control_hz) or self.control_hz <= 0):
            raise ValueError(f"MPCSettings.control_hz must be > 0 Hz or None, got {self.control_hz!r}")
        if not is_number(self.smoothing) or not 0.0 <= self.smoothing < 1.0:
            raise ValueError(f"MPCSettings.smoothing must be in [0, 1), got {self.smoothing!r}")
        for name in ("initial_std", "min_std", "temperature"):
            v = getattr(self, name)
            if not is_number(v) or v <= 0:
                raise ValueError(f"MPCSettings.{name} must be > 0, got {v!r}")
        if not is_number(self.tail_s) or not 0.0 <= self.tail_s <= 10.0:
            raise ValueError(f"MPCSettings.tail_s must be in [0, 10] s, got {self.tail_s!r}")
        if self.verify + 2 > self.samples:
            raise ValueError(f"MPCSettings.verify ({self.verify}) + 2 must not exceed samples ({self.samples})")
        if self.base_policy not in BASE_POLICIES:
            raise ValueError(f"MPCSettings.base_policy must be one of {BASE_POLICIES}, got {self.base_policy!r}")
        if self.method not in METHODS:
            raise ValueError(f"MPCSettings.method must be one of {METHODS}, got {self.method!r}")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"MPCSettings.objective must be one of {sorted(OBJECTIVES)}, got {self.objective!r}")

    @property
    def n_elite(self) -> int:
        return max(1, int(round(self.elite_fraction * self.samples)))

    def replace(self, **changes: Any) -> MPCSettings:
        return replace(self, **changes)


def _grip(n: np.ndarray, s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
    """Grip index ``1000 / RMS(F - mean F)`` from sums (as :func:`ridegym.physics.metrics.grip_index`)."""
    safe = np.maximum(n, 1.0)
    mean = s1 / safe
    rms = np.sqrt(np.maximum(s2 / safe - mean * mean, 0.0))
    return 1000.0 / np.maximum(rms, RMS_FLOOR)


def rollout_scores(engine: RideEngine, objective: str = "average") -> np.ndarray:
    """Each slot's score: the objective's grip index over its episode so far (the kernel's
    accumulators); a failed slot ``FAILED_SCORE + completed fraction`` (below every completed one)."""
    acc = engine.acc
    n = acc[:, dyn.A_N]
    front = _grip(n, acc[:, dyn.A_SF1], acc[:, dyn.A_SF2])
    rear = _grip(n, acc[:, dyn.A_SR1], acc[:, dyn.A_SR2])
    score = {"average": 0.5 * (front + rear), "front": front, "rear": rear}[objective]
    failed = engine.status != 0
    done = n / np.maximum(engine.total_substeps, 1)
    return np.where(failed, FAILED_SCORE + np.minimum(done, 1.0) * 0.5, score)


def passive_floor(scenario: Scenario | str, settings: RideSettings | None = None, objective: str = "average",
                  **options: Any) -> PassiveOptimum:
    """The per-episode optimal passive damping of ``scenario`` at ``settings`` (physics rate,
    delay model, damper delay, valve lag): a floor for any schedule. ``options`` go to
    :func:`ridegym.agents.optimise.optimise_passive` (``n_screen``, ``max_iterations``, ...)."""
    s = RideSettings.resolve(settings).ride_settings()
    engine = RideEngine(passive_batch_width(), settings=s.replace(control_hz=s.physics_hz))
    return optimise_passive(scenario, objective, engine=engine, **options)


def state_model_snapshot(snap: SlotState, wheelbase_m: float) -> SlotState:
    """The plant's slot as ``mpc_state`` models it (module table): the same state, the road
    known up to the front wheel (the stretch the rear will meet) and held flat beyond it at the
    height under the front wheel, and brake, bank and speed held at their present values.

    The road row becomes a window from just behind the rear wheel to the front wheel's grid
    point, whose last sample is the height under the front wheel; the kernel holds a row's end,
    so beyond it the road is flat with zero slope. The inputs are a constant two-sample series.
    """
    s = snap.state
    x_m = float(s[dyn.S_X])
    u = (x_m - snap.road_start_m) / ROAD_DX_M
    last = snap.road.size - 1
    k_now = min(max(int(math.floor(u)), 0), last)
    if u <= 0.0:
        height = snap.road[0]
    elif k_now >= last:
        height = snap.road[last]
    else:
        height = snap.road[k_now] + (u - k_now) * (snap.road[k_now + 1] - snap.road[k_now])
    k0 = min(max(int(math.floor((x_m - wheelbase_m - REAR_MARGIN_M - snap.road_start_m) / ROAD_DX_M)), 0), k_now)
    road = np.append(snap.road[k0:k_now + 1], height)
    brake, bank, speed = s[dyn.S_BRAKE], s[dyn.S_BANK], s[dyn.S_SPEED]
    held = np.array([brake, bank, speed, math.cos(bank), 1.0 / math.cos(bank)])
    return replace(snap, road=road, road_start_m=snap.road_start_m + k0 * ROAD_DX_M,
                   series=np.tile(held, (2, 1)), inputs=None)


class SamplingMPC(DampingController):
    """Sampling MPC on the kernel (module docstring); ``variant`` ``"preview"`` or ``"state"``.

    :param settings: :class:`MPCSettings`.
    :param initial_damping_n_s_per_m: the plan at the start of an episode (default: the thesis
        base setting), held over the horizon.
    """

    variant = "preview"

    def __init__(self, settings: MPCSettings | None = None, damping_range: DampingRange | None = None,
                 initial_damping_n_s_per_m: np.ndarray | None = None) -> None:
        super().__init__(damping_range)
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        self.settings = settings if settings is not None else MPCSettings()
        if not isinstance(self.settings, MPCSettings):
            raise ValueError(f"settings must be an MPCSettings, got {type(self.settings).__name__}")
        base = BASE_DAMPING_N_S_PER_M if initial_damping_n_s_per_m is None else initial_damping_n_s_per_m
        self._given_action = damping_to_action(base, self.damping_range).astype(np.float64)
        if self.settings.base_policy == "passive_floor" and self.variant != "preview":
            raise ValueError("MPCSettings.base_policy 'passive_floor' needs the whole episode (mpc_preview only)")
        self._set_base(self._given_action)
        self._plant: RideEngine | None = None
        self._slot = 0
        self._rollout: RideEngine | None = None
        self._every = 1
        self.reset()

    @property
    def name(self) -> str:  # type: ignore[override]  # a property over the base's class attribute
        return f"mpc_{self.variant}"

    def describe(self) -> dict:
        return {"name": self.name, "clairvoyant": self.variant == "preview"} | asdict(self.settings)

    # ------------------------------------------------------------------ episode
    def _set_base(self, action: np.ndarray) -> None:
        """The base policy: this damping held (the initial plan, the tail and the verification's
        continuation); kept as an action so a plan's base steps give exactly the same command."""
        self._base_action = np.asarray(action, dtype=np.float64)
        self._base_command = action_to_damping(self._base_action, self.damping_range)

    @property
    def base_policy(self) -> str:
        """``"passive_floor"`` (the per-episode optimal passive damping, computed when the plant is
        attached) or ``"initial"`` (the initial damping held)."""
        b = self.settings.base_policy
        return b if b != "auto" else ("passive_floor" if self.variant == "preview" else "initial")

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.settings.seed)
        self._set_base(self._given_action)
        self._start_plan()
        self._decisions = 0
        #: per decision: (score of the first iteration's mean, best score found over the horizon)
        self.history: list[tuple[float, float]] = []
        #: per decision: whole-episode score of the plan followed (verification on)
        self.incumbent_scores: list[float] = []

    def _start_plan(self) -> None:
        self._plan = np.tile(self._base_action, (self.settings.horizon_steps, 1))
        self._command = self._base_command.copy()

    def attach_plant(self, engine: RideEngine, slot: int) -> None:
        """Take slot ``slot`` of ``engine`` as the plant (read only) and build the rollout engine
        with the plant's settings at the decision rate."""
        s = engine.settings.ride_settings()
        hz = s.control_hz if self.settings.control_hz is None else float(self.settings.control_hz)
        every = s.control_hz / hz
        if abs(every - round(every)) > 1e-9 or round(every) < 1:
            raise ValueError(f"MPCSettings.control_hz ({hz} Hz) must divide the plant's control rate "
                             f"({s.control_hz} Hz) into a whole number of control steps")
        self._every = int(round(every))
        rollout_settings = s.replace(control_hz=hz)
        if self._rollout is None or self._rollout.settings != rollout_settings:
            self._rollout = RideEngine(self.settings.samples, settings=rollout_settings)
        self._plant, self._slot = engine, int(slot)
        if self.variant == "preview":  # the true scenario's rows, once: the kernel never writes them
            self._rollout.restore(np.arange(self.settings.samples), engine.snapshot(slot))
        if self.base_policy == "passive_floor":  # clairvoyant: the episode's optimal passive damping
            inputs = engine.inputs[slot]
            if inputs is None or inputs.scenario is None:
                raise ValueError(f"{self.name}: the plant's slot {slot} holds no scenario to compute the floor of")
            floor = passive_floor(inputs.scenario, s, max_iterations=self.settings.floor_iterations)
            self._set_base(damping_to_action(floor.damping_n_s_per_m, self.damping_range).astype(np.float64))
            self.floor = floor
            self._start_plan()

    # ------------------------------------------------------------------ deciding
    def _engines(self) -> tuple[RideEngine, RideEngine]:
        """The plant's engine and the rollouts' (:meth:`attach_plant` sets both)."""
        if self._plant is None or self._rollout is None:
            raise ValueError(f"{self.name} needs the plant's engine: run it through ridegym.envs.evaluation.drive "
                             "(the benchmark, ridegym.simulate), which attaches it")
        return self._plant, self._rollout

    def act(self, observation: np.ndarray) -> np.ndarray:
        self._engines()  # attached
        if self._decisions % self._every == 0:
            self._command = self._decide()
        self._decisions += 1
        return self._command.copy()

    def _model_snapshot(self) -> tuple[SlotState, bool]:
        """The rollouts' start and whether its road and input rows must be written."""
        plant, _ = self._engines()
        snap = plant.snapshot(self._slot)
        if self.variant == "preview":
            return snap, False
        return state_model_snapshot(snap, plant.params.wheelbase_m), True

    def evaluate(self, plans: np.ndarray, snap: SlotState, write_inputs: bool = False) -> np.ndarray:
        """Scores of ``plans`` (samples, horizon, 4) [action units] rolled out from ``snap``."""
        _, engine = self._engines()
        slots = np.arange(engine.n_envs)
        engine.restore(slots, snap, inputs=write_inputs)
        for h in range(plans.shape[1]):
            engine.advance(action_to_damping(plans[:, h], self.damping_range))
        tail = int(round(self.settings.tail_s * engine.physics_hz))
        if tail:
            engine.advance(np.tile(self._base_command, (engine.n_envs, 1)), substeps=tail)
        return rollout_scores(engine, self.settings.objective)

    def _full_scores(self, plans: np.ndarray, snap: SlotState) -> np.ndarray:
        """Whole-episode scores of ``plans`` (m, horizon, 4), each followed by the base damping to
        the end of the episode (the slots beyond ``m`` are frozen, so they cost nothing)."""
        _, engine = self._engines()
        m = plans.shape[0]
        engine.restore(np.arange(m), snap, inputs=False)
        engine.status[m:] = 1  # a non-zero status: the kernel skips the slot (restored next time)
        command = np.tile(self._base_command, (engine.n_envs, 1))
        for h in range(plans.shape[1]):
            command[:m] = action_to_damping(plans[:, h], self.damping_range)
            engine.advance(command)
        remaining = max(int(snap.total_substeps - snap.state[dyn.S_STEP]), 0)
        engine.advance(np.tile(self._base_command, (engine.n_envs, 1)), substeps=remaining)
        return rollout_scores(engine, self.settings.objective)[:m]

    def _decide(self) -> np.ndarray:
        cfg = self.settings
        n, h = cfg.samples, cfg.horizon_steps
        snap, write_inputs = self._model_snapshot()
        mean = self._plan.copy()
        std = np.full((h, 4), cfg.initial_std)
        best_plan, best_score, first_score = mean.copy(), -math.inf, math.nan
        plans, scores = mean[None], np.zeros(1)
        for it in range(cfg.iterations):
            noise = self._rng.standard_normal((n, h, 4))
            plans = np.clip(mean + std * noise, -1.0, 1.0)
            plans[0] = mean  # the distribution's mean is always a candidate
            if it > 0:
                plans[1] = best_plan  # and the best so far (never lost)
            scores = self.evaluate(plans, snap, write_inputs=write_inputs and it == 0)
            if it == 0:
                first_score = float(scores[0])
            k = int(np.argmax(scores))
            if scores[k] > best_score:
                best_score, best_plan = float(scores[k]), plans[k].copy()
            if cfg.method == "cem":
                elite = plans[np.argsort(-scores, kind="stable")[: cfg.n_elite]]
                new_mean, new_std = elite.mean(axis=0), elite.std(axis=0)
            else:  # MPPI: exponentially weighted by score, spread-normalised temperature
                spread = max(float(np.std(scores)), 1e-12)
                w = np.exp((scores - scores.max()) / (cfg.temperature * spread))
                w /= w.sum()
                new_mean = np.tensordot(w, plans, axes=1)
                new_std = np.sqrt(np.tensordot(w, (plans - new_mean) ** 2, axes=1))
            mean = cfg.smoothing * mean + (1.0 - cfg.smoothing) * new_mean
            std = np.maximum(cfg.smoothing * std + (1.0 - cfg.smoothing) * new_std, cfg.min_std)
        self.history.append((first_score, best_score))
        chosen = best_plan
        if cfg.verify > 0:
            # fortified rollout: the incumbent (the plan followed so far, then the base damping to
            # the end) against the best candidates, each scored over the whole episode; a candidate
            # replaces it only when better, so on an exact model (mpc_preview) the realised
            # episode is never below the base policy's (the per-episode passive floor)
            top = plans[np.argsort(-scores, kind="stable")[: cfg.verify]]
            candidates = np.concatenate([self._plan[None], best_plan[None], top])
            full = self._full_scores(candidates, snap)
            j = int(np.argmax(full))  # ties keep the incumbent (index 0)
            chosen = candidates[j]
            self.incumbent_scores.append(float(full[j]))
        # receding horizon: the rest of the chosen plan, then the base damping, starts the next decision
        self._plan = np.vstack([chosen[1:], self._base_action[None]])
        return action_to_damping(chosen[0], self.damping_range)


class MPCPreview(SamplingMPC):
    """``mpc_preview``: CLAIRVOYANT bound, its rollouts see the true scenario ahead (road, brake,
    bank, speed). Not realisable on a bike; an upper bound on this model."""

    variant = "preview"


class MPCState(SamplingMPC):
    """``mpc_state``: the plant's state, the road the front wheel has passed (so the rear's road),
    the road ahead held flat and brake, bank and speed held at their present values."""

    variant = "state"


def make_mpc(variant: str, plant_control_hz: float = 100.0, **changes: Any) -> SamplingMPC:
    """The registry's MPC of ``variant`` for a plant at ``plant_control_hz``: decisions at 100 Hz
    when that period is a whole number of the plant's control steps (the command held between),
    else at the plant's rate; ``changes`` override :class:`MPCSettings`."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    ratio = float(plant_control_hz) / 100.0
    hz = 100.0 if ratio >= 1.0 and abs(ratio - round(ratio)) < 1e-9 else float(plant_control_hz)
    settings = MPCSettings(**{"control_hz": hz, **changes})
    return (MPCPreview if variant == "preview" else MPCState)(settings)
