"""The single Gymnasium environment ``ridegym/Motorcycle5DOF-v0``."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ridegym.envs.episodes import EnvSettings, EpisodeBatch
from ridegym.physics.actions import check_real_array

if TYPE_CHECKING:
    from ridegym.envs.render import SideViewRenderer

__all__ = ["Motorcycle5DOFEnv"]


class Motorcycle5DOFEnv(gym.Env):
    """Active damping control of the thesis's 5-DOF motorcycle ride model.

    ## Description

    A motorcycle (rigid sprung body in heave and pitch on two unsprung masses, tyres that can
    lift off, bump stops) rides a scenario: a road, a brake-pressure and a bank-angle programme
    at constant speed (the thesis's studies, or random ones from the training sampler). The
    agent sets the four damping coefficients every control step; the physics runs at
    ``physics_hz`` underneath. See ``docs/MODEL.md``.

    ## Action Space

    ``Box(-1, 1, (4,), float32)``, mapped to damping over ``damping_range`` (default
    200-30 000 N s/m = the thesis optimiser's 0.2-30 N s/mm) by a log map (``ridegym.physics.actions``);
    clipped to the box. Refused with ``ValueError`` (nothing advanced): NaN, a shape other than (4,),
    and anything that is not real numbers: strings (``"0.5"`` is not converted), bools (``True`` is
    not the action 1) and complex numbers (``ridegym.physics.actions.check_real_array``). Float and integer
    arrays of any precision, and lists of Python or numpy numbers, are accepted.

    | index | meaning                            | range   | unit  |
    |-------|------------------------------------|---------|-------|
    | 0     | front compression damping          | [-1, 1] | -> N s/m |
    | 1     | front rebound damping              | [-1, 1] | -> N s/m |
    | 2     | rear compression damping           | [-1, 1] | -> N s/m |
    | 3     | rear rebound damping               | [-1, 1] | -> N s/m |

    With ``action_mode="law_gains"`` or ``"law_residual"`` the actions drive the semi-active law
    ``inner_law`` (e.g. ``"skyhook_on_off"``), which runs inside the step at ``inner_law_hz``
    (default 1 kHz) from the state at each update (``ridegym.physics.laws``); zero actions are the law:

    | index | ``"law_gains"``: factor ``residual_ratio ** a`` on | ``"law_residual"``: factor on |
    |-------|----------------------------------------------------|-------------------------------|
    | 0     | the front gain (two-state: ``c_on``)              | front compression damping     |
    | 1     | the front off value (``c_off``)                   | front rebound damping         |
    | 2     | the rear gain                                     | rear compression damping      |
    | 3     | the rear off value                                | rear rebound damping          |

    ## Observation Space

    ``Box(float32)``, ``observation="sensors"`` (16 values) or ``"full"`` (26):

    | index | meaning                                          | unit  | range            |
    |-------|--------------------------------------------------|-------|------------------|
    | 0     | brake line pressure                              | bar   | [0, 20]          |
    | 1     | bank angle                                       | deg   | [-60, 60]        |
    | 2     | speed                                            | m/s   | [0, 100]         |
    | 3     | front suspension travel (compression +)          | m     | [-0.35, 0.35]    |
    | 4     | rear suspension travel                           | m     | [-0.35, 0.35]    |
    | 5     | front travel rate                                | m/s   | [-66, 66]        |
    | 6     | rear travel rate                                 | m/s   | [-66, 66]        |
    | 7     | pitch rate (nose-up +)                           | rad/s | [-20, 20]        |
    | 8     | body vertical acceleration at the fork           | m/s^2 | [-490.5, 490.5]  |
    | 9     | body vertical acceleration at the rear shock     | m/s^2 | [-490.5, 490.5]  |
    | 10    | front wheel vertical velocity                    | m/s   | [-25, 25]        |
    | 11    | rear wheel vertical velocity                     | m/s   | [-25, 25]        |
    | 12-15 | damping applied in the last step (FC, FR, RC, RR)| N s/m | [0, max damping] |

    ``"full"`` adds 16-25: heave, pitch, front and rear wheel positions, heave rate, front and
    rear tyre forces, road heights under both wheels, time (``ridegym.physics.observation``).
    ``observation_history=h`` appends the previous ``h`` observations, ``wheelbase_preview=True``
    the front's travel rate and wheel velocity over the road the rear meets now and in the next
    two control steps (``ridegym.envs.features``); ``EnvSettings.observation_names()`` names them all.

    ## Rewards

    Dense: minus the mean squared dynamic tyre load (fraction of static load, about the
    quasi-static load) over the step, weighted by ``objective`` (average / front / rear), minus
    ``comfort_weight`` times the mean squared heave acceleration [g^2]. Components in
    ``info["reward_front"]``, ``info["reward_rear"]``, ``info["reward_comfort"]``. A failure
    costs ``failure_penalty_per_step`` (default 1.0) per control step left, in
    ``info["reward_failure"]`` at the end, so crashing never beats riding on.
    With ``grip_measure="capacity"`` the grip terms are instead the mean force capacity each tyre
    lost over the step, ``1 - c`` (docs/MODEL.md section 8), and the episode metrics carry the
    capacity figures and ``grip_measure``.

    ## Starting State

    Static equilibrium on the scenario's start (level road, initial bank), damping at
    ``initial_damping_n_s_per_m`` (thesis base 2.5/3.0 N s/mm).

    ## Episode End

    Truncated at the scenario's duration (5 s by default, 3.5 s for the thesis's braking).
    Terminated on a numerical failure (runaway travel, pitch or velocity, a wheel airborne too
    long, non-finite state) with the reason in ``info["failure"]``; the observation is then
    the last sound state. At the end ``info["episode_metrics"]`` holds the thesis's indexes
    (of a failed episode: over the steps before the failure, with its ``failure`` reason; score
    an episode with :func:`ridegym.physics.metrics.episode_score`, which gives a failed one 0, as every
    evaluation of the product does)
    (a :class:`~gymnasium.wrappers.TimeLimit` from ``gymnasium.make(..., max_episode_steps=N)``
    truncates from outside: wrap the made env in :class:`ridegym.envs.wrappers.EpisodeMetricsOnTruncation`
    to get them then too, or call :meth:`episode_metrics`).

    ## Rendering

    ``render_mode="rgb_array"``: one side-view frame per control step, so
    ``metadata["render_fps"]`` is the control rate (set per instance) and a recorded video plays
    in real time. Above about 50 Hz that is a frame rate players do not show (1000 fps at 1 kHz):
    :func:`ridegym.envs.render.record_episode` keeps one frame every ``round(control_hz / 25)`` steps
    instead, a real-time video at 25 frames/s (``scripts/render_episode.py``).

    ## Arguments

    ``gymnasium.make("ridegym/Motorcycle5DOF-v0", scenario="training", physics_hz=10_000,
    control_hz=100, damper_delay_s=0.0, valve_lag_s=0.0, params=VehicleParams(),
    damping_range=DampingRange(), objective="average", comfort_weight=0.0, failure_penalty_per_step=1.0,
    observation="sensors", action_mode="damping", inner_law="skyhook_on_off", inner_law_hz=1000,
    residual_ratio=4.0, observation_history=0, wheelbase_preview=False, render_mode=None)``. Per episode:
    ``reset(options={"scenario": ..., "initial_damping_n_s_per_m": ...})``.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 100}  # per instance: the control rate

    def __init__(self, render_mode: str | None = None, **settings: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.settings = EnvSettings.from_kwargs(**settings)
        self.render_mode = render_mode
        # one frame per control step: a video at render_fps plays in real time
        self.metadata = dict(type(self).metadata, render_fps=float(self.settings.control_hz))
        self._batch = EpisodeBatch(1, self.settings)
        low, high = self.settings.observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self._action = np.zeros((1, 4))
        self._renderer: SideViewRenderer | None = None

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # the slot's generator follows the env's np_random so seeding is reproducible
        self._batch.rngs[0] = self.np_random
        self._batch.reset_slot(0, None, options)
        scenario = self._batch.scenarios[0]
        assert scenario is not None  # drawn by reset_slot
        return self._batch.observe()[0].copy(), {"scenario": scenario.name}

    def step(self, action: np.ndarray):
        self._action[0] = check_real_array(action, (4,))
        reward, terminated, truncated, _ = self._batch.step(self._action)
        terminated, truncated = bool(terminated[0]), bool(truncated[0])
        q_f, q_r, q_c, q_fail = self._batch.parts[0].tolist()  # one conversion for the four
        info = {"reward_front": -q_f, "reward_rear": -q_r, "reward_comfort": -q_c}
        if terminated or truncated:
            info["episode_metrics"] = self.episode_metrics()
            info["failure"] = self._batch.failure(0)
            info["reward_failure"] = -q_fail * self.settings.failure_penalty_per_step
        return self._batch.obs[0].copy(), float(reward[0]), terminated, truncated, info

    def episode_metrics(self) -> dict:
        """The thesis's indexes and ride metrics of the episode so far (what ``info["episode_metrics"]``
        holds at the end)."""
        return self._batch.episode_info(0)

    def episode_failure(self) -> str:
        """The failure reason of the episode so far (``""`` when none)."""
        return self._batch.failure(0)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from ridegym.envs.render import SideViewRenderer

        if self._renderer is None:
            self._renderer = SideViewRenderer(self.settings.params)
        return self._renderer.frame(self)

    # ------------------------------------------------------------------ helpers
    @property
    def engine(self):
        """The underlying :class:`~ridegym.physics.engine.RideEngine` (one slot)."""
        return self._batch.engine

    @property
    def scenario(self):
        """The scenario of the current episode."""
        return self._batch.scenarios[0]

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
