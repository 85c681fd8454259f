"""The native vector env: all sub-environments in one numba call.

stable-baselines3 uses it through :class:`ridegym.agents.sb3_adapter.SB3VecEnvAdapter`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ridegym.envs.episodes import EnvSettings, EpisodeBatch
from ridegym.physics.actions import check_real_array

__all__ = ["Motorcycle5DOFVectorEnv"]


class Motorcycle5DOFVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~ridegym.envs.env.Motorcycle5DOFEnv` stepped by one kernel call.

    Same settings as the single env. ``autoreset_mode`` is Gymnasium's ``NEXT_STEP`` (default:
    the step after an episode ends resets that sub-env and ignores its action) or ``SAME_STEP``
    (reset at once; the final observation and info in ``info["final_obs"]``,
    ``info["final_info"]``). Sub-env ``i`` is seeded with ``seed + i``.

    ``num_threads`` > 1 splits the sub-envs into that many contiguous parts stepped on numba's
    threads (one core each); the results are bit-identical to ``num_threads=1``. Worth it from
    a few dozen sub-envs up, on cores not already busy (with PPO, torch uses the other core);
    the env times both calls every 256 steps and runs the faster (:class:`ridegym.core.threads.FasterOfTwo`),
    so on a busy machine it is never slower than one thread.
    Numba's threads come from GNU OpenMP where TBB is not installed, which does not survive
    ``fork()``: a process forked after its parent used threads must keep ``num_threads=1``
    (SB3's SubprocVecEnv starts its workers by forkserver, which is safe).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None, num_threads: int = 1, **settings: Any) -> None:
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("the vector env does not render; use the single env with render_mode='rgb_array'")
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode must be NEXT_STEP or SAME_STEP")
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self.autoreset_mode = mode
        self.settings = EnvSettings.from_kwargs(**settings)
        self.num_envs = int(num_envs)
        self._batch = EpisodeBatch(self.num_envs, self.settings, num_threads=num_threads)
        low, high = self.settings.observation_bounds()
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed list must have {self.num_envs} entries, got {len(seeds)}")
        if seed is not None:
            self._np_random_seed = seeds[0]
        self._batch.reset_slots(range(self.num_envs), seeds, options)
        self._needs_reset[:] = False
        return self._batch.observe().copy(), {}

    def step(self, actions: np.ndarray):
        a = check_real_array(actions, (self.num_envs, 4), "actions")
        if np.isnan(a).any():  # before any autoreset, so a rejected step changes nothing
            raise ValueError(f"actions hold NaN: {actions!r}")
        batch = self._batch
        resetting = self._needs_reset.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP else None
        if resetting is not None and resetting.any():
            batch.reset_slots(np.flatnonzero(resetting))
            reward, terminated, truncated, (q_f, q_r, q_c, q_fail) = batch.step(a, active=~resetting)
        else:
            reward, terminated, truncated, (q_f, q_r, q_c, q_fail) = batch.step(a)
        # the batch's arrays are reused every step: hand out copies
        reward, terminated, truncated = reward.copy(), terminated.copy(), truncated.copy()
        if resetting is not None and resetting.any():
            reward[resetting] = 0.0
            terminated[resetting] = False
            truncated[resetting] = False
        infos: dict[str, Any] = {"reward_front": -q_f, "reward_rear": -q_r, "reward_comfort": -q_c}
        done = terminated | truncated
        if done.any():
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                final_obs = batch.obs.copy()
            for i in np.flatnonzero(done):
                end_info = {"episode_metrics": batch.episode_info(int(i)), "failure": batch.failure(int(i)),
                            "reward_failure": -float(q_fail[i]) * self.settings.failure_penalty_per_step}
                if self.autoreset_mode == AutoresetMode.SAME_STEP:
                    infos = self._add_info(infos, {"final_obs": final_obs[i], "final_info": end_info}, int(i))
                else:
                    infos = self._add_info(infos, end_info, int(i))
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                batch.reset_slots(np.flatnonzero(done))
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._needs_reset = done
            obs = batch.obs.copy()  # written by the step
        else:
            obs = batch.observe().copy()  # slots reset above
        return obs, reward, terminated, truncated, infos

    @property
    def engine(self):
        """The underlying :class:`~ridegym.physics.engine.RideEngine`."""
        return self._batch.engine
