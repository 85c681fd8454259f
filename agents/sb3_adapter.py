"""stable-baselines3's VecEnv over ridegym's native vector env (one process, one kernel call)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from ridegym.envs.vector_env import Motorcycle5DOFVectorEnv

__all__ = ["SB3VecEnvAdapter", "make_sb3_vec_env"]


class SB3VecEnvAdapter(VecEnv):
    """Present a SAME_STEP :class:`Motorcycle5DOFVectorEnv` with SB3's VecEnv semantics.

    Done sub-envs are reset in the same step; ``info["terminal_observation"]`` holds the final
    observation and ``info["TimeLimit.truncated"]`` is True when the episode was cut by time,
    not ended by a failure. ``info["episode_metrics"]`` carries the thesis's indexes at the end.
    """

    def __init__(self, venv: Motorcycle5DOFVectorEnv, seed: int | None = None) -> None:
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError("SB3VecEnvAdapter needs a vector env with autoreset_mode=SAME_STEP")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions = np.zeros((venv.num_envs, 4))
        self._seed = seed
        self.render_mode = None

    def reset(self) -> np.ndarray:
        seed, self._seed = self._seed, None
        obs, _ = self.venv.reset(seed=seed)
        self.reset_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 4)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, reward, terminated, truncated, infos = self.venv.step(self._actions)
        dones = terminated | truncated
        r_f, r_r, r_c = infos["reward_front"], infos["reward_rear"], infos["reward_comfort"]
        info_list: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            info: dict[str, Any] = {"reward_front": float(r_f[i]), "reward_rear": float(r_r[i]),
                                    "reward_comfort": float(r_c[i])}
            if dones[i]:
                final = infos["final_info"]
                info["terminal_observation"] = infos["final_obs"][i]
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                info["failure"] = str(final["failure"][i])
                info["episode_metrics"] = {k: v[i] for k, v in final["episode_metrics"].items() if not k.startswith("_")}
            info_list.append(info)
        return obs, reward.astype(np.float32), dones, info_list

    def close(self) -> None:
        self.venv.close()

    def seed(self, seed: int | None = None) -> list[int | None]:
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return [getattr(self.venv, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> list:
        return [None for _ in range(self.num_envs)]


def make_sb3_vec_env(num_envs: int = 8, seed: int | None = None, **settings: Any) -> SB3VecEnvAdapter:
    """An SB3 VecEnv of ``num_envs`` native sub-envs with ridegym ``settings``."""
    venv = Motorcycle5DOFVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **settings)
    return SB3VecEnvAdapter(venv, seed=seed)
