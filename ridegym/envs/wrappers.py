"""Wrappers the registered env carries (``gymnasium.make`` applies them outside its own)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

__all__ = ["EpisodeMetricsOnTruncation"]


class EpisodeMetricsOnTruncation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Adds ``info["episode_metrics"]`` and ``info["failure"]`` when an episode ends without them.

    The env puts them in ``info`` when it ends an episode itself (scenario end, failure); a
    :class:`gymnasium.wrappers.TimeLimit` from ``gymnasium.make(..., max_episode_steps=N)``
    truncates from outside, so this wrapper, put around the made env, reads them from the env,
    whose state is still that of the last step::

        env = EpisodeMetricsOnTruncation(gymnasium.make(ENV_ID, max_episode_steps=50))
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if (terminated or truncated) and "episode_metrics" not in info:
            env = self.env.unwrapped
            info = dict(info, episode_metrics=env.episode_metrics(), failure=env.episode_failure())
        return obs, reward, terminated, truncated, info
