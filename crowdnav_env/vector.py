"""Vectorised CrowdNav-v0 with one batched forecaster call per vector step.

``gymnasium.make_vec("CrowdNav-v0", num_envs=N, forecaster=...)`` lands here: the N envs run without
a forecaster and :class:`BatchedForecast` forecasts all N past-map stacks in a single call, instead
of N calls of batch 1 (a learned forecaster is far cheaper per sample in a batch).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils import batch_space

from .forecasters import MAX_DENSITY, T_PRED, Forecaster, is_oracle, resolve_forecaster, run_forecast, uses_points


class BatchedForecast(gym.vector.VectorWrapper):
    """Adds ``"forecast"`` ``(N, 12, 80, 80)`` to a vector env's observations with one call per step."""

    def __init__(self, env: gym.vector.VectorEnv, forecaster: str | Forecaster):
        super().__init__(env)
        self.forecaster = resolve_forecaster(forecaster)
        single = dict(env.single_observation_space.spaces)
        h, w = single["density"].shape[1:]
        single["forecast"] = spaces.Box(0.0, MAX_DENSITY, (T_PRED, h, w), dtype=np.float32)
        self.single_observation_space = spaces.Dict(single)
        self.observation_space = batch_space(self.single_observation_space, env.num_envs)

    def _with_forecast(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if is_oracle(self.forecaster):
            forecast = np.stack(self.env.call("true_future", T_PRED))
        else:
            points = list(self.env.call("detections_px")) if uses_points(self.forecaster) else None
            forecast = run_forecast(self.forecaster, obs["density"], points)
        return {**obs, "forecast": forecast}

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self._with_forecast(obs), info

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        return self._with_forecast(obs), reward, terminated, truncated, info


def make_vector_env(num_envs: int = 1, forecaster: str | Forecaster | None = None, async_envs: bool = False,
                    max_episode_steps: int | None = None, **env_kwargs: Any) -> gym.vector.VectorEnv:
    """The vector entry point of ``CrowdNav-v0`` (``async_envs=True`` runs envs in subprocesses)."""
    from .env import CrowdNavEnv

    CrowdNavEnv(**env_kwargs)  # validate the arguments here, with a clear error, not in a subprocess
    if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int)
                                          or max_episode_steps < 1):
        raise ValueError(f"max_episode_steps={max_episode_steps!r}; valid: a positive integer or None")

    def make():
        env = CrowdNavEnv(**env_kwargs)
        return gym.wrappers.TimeLimit(env, max_episode_steps) if max_episode_steps else env

    vec_cls = gym.vector.AsyncVectorEnv if async_envs else gym.vector.SyncVectorEnv
    venv = vec_cls([make for _ in range(num_envs)])
    return venv if forecaster is None else BatchedForecast(venv, forecaster)
