"""SB3 vector env with one batched forecaster call per vector step, and the policy-obs adapter.

Why here and not in the subprocesses: a learned forecaster (CrowdMAC) is far cheaper per sample
in one batch of N than in N calls of batch 1, and one copy of its weights in the main process
beats N copies. So the N subprocess envs run *without* a forecaster, and
:class:`ForecastVecWrapper` forecasts all N past-map stacks at once, then crops everything
(:func:`agents.observation.adapt_batch`) so only small policy observations reach PPO.

Terminal observations (SB3 puts them in ``info["terminal_observation"]`` and PPO bootstraps
from them on time-outs) go into the *same* forecaster call, appended to the batch, so they are
adapted exactly like every other observation.

The oracle is the exception: it needs each env's simulator. Those envs are made with
``forecaster="oracle"`` inside the subprocess, where the true future is simulated ahead once and
rasterised (exact, also for terminal observations), so no forecaster call happens here.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecEnvWrapper, VecMonitor

from crowdnav_env.env import CrowdNavEnv
from crowdnav_env.forecasters import Forecaster, is_oracle, resolve_forecaster

from .observation import ObsConfig, adapt_batch


class ForecastVecWrapper(VecEnvWrapper):
    """Raw CrowdNav-v0 obs from ``venv`` -> policy obs, forecasting all envs in one call.

    Args:
        venv: SB3 VecEnv of CrowdNav-v0 envs (no forecaster, or ``"oracle"`` for the oracle).
        cfg: the policy observation config.
        forecaster: name or object; needed only for ``cfg.mode == "forecast"`` (not the oracle).
    """

    def __init__(self, venv: VecEnv, cfg: ObsConfig, forecaster: str | Forecaster | None = None):
        super().__init__(venv, observation_space=cfg.observation_space())
        self.cfg = cfg
        self.forecaster = resolve_forecaster(forecaster) if cfg.mode == "forecast" else None
        if is_oracle(self.forecaster):
            self.forecaster = None  # filled inside the envs (see the module docstring)
        if cfg.mode == "forecast" and self.forecaster is None and \
                "forecast" not in venv.observation_space.spaces:
            raise ValueError("obs mode 'forecast' needs a forecaster (or envs made with forecaster='oracle')")
        self.forecast_calls = 0  # one per reset/step: tests check the batching

    def _adapt(self, obs: dict[str, np.ndarray], extra: list[dict[str, np.ndarray]]
               ) -> tuple[dict[str, np.ndarray], list[dict[str, np.ndarray]]]:
        n = obs["robot"].shape[0]
        batch = {k: np.asarray(v) for k, v in obs.items()}
        if extra:
            batch = {k: np.concatenate([batch[k], np.stack([e[k] for e in extra])]) for k in batch}
        if self.forecaster is not None:
            batch["forecast"] = np.asarray(self.forecaster(batch["density"]), dtype=np.float32)
            self.forecast_calls += 1
        out = adapt_batch(batch, self.cfg)
        main = {k: v[:n] for k, v in out.items()}
        rest = [{k: v[n + i] for k, v in out.items()} for i in range(len(extra))]
        return main, rest

    def reset(self) -> dict[str, np.ndarray]:
        obs, _ = self._adapt(self.venv.reset(), [])
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        term_idx = [i for i, info in enumerate(infos) if "terminal_observation" in info]
        obs, terms = self._adapt(obs, [infos[i]["terminal_observation"] for i in term_idx])
        for i, t in zip(term_idx, terms):
            infos[i]["terminal_observation"] = t
        return obs, rewards, dones, infos


def env_factory(seed: int, rank: int, env_kwargs: dict[str, Any]) -> Callable[[], CrowdNavEnv]:
    """A picklable constructor for a subprocess env (SubprocVecEnv seeds it via ``venv.seed``)."""

    def make() -> CrowdNavEnv:
        return CrowdNavEnv(**env_kwargs)

    return make


def make_vec_env(cfg: ObsConfig, n_envs: int, seed: int, forecaster: str | Forecaster | None = None,
                 subprocess: bool = True, monitor: bool = True, **env_kwargs: Any) -> ForecastVecWrapper:
    """N CrowdNav-v0 envs -> VecMonitor -> ForecastVecWrapper (policy obs), seeded ``seed + i``.

    Episode statistics are taken *below* the adapter so they are the env's own rewards/lengths.
    """
    fc = forecaster if cfg.mode == "forecast" else None
    oracle = fc is not None and (fc == "oracle" if isinstance(fc, str) else is_oracle(fc))
    kwargs = dict(env_kwargs)
    if oracle:
        kwargs["forecaster"] = "oracle"
        fc = None
    CrowdNavEnv(**kwargs)  # validate here, with a clear error, not inside a subprocess
    fns = [env_factory(seed, i, kwargs) for i in range(n_envs)]
    venv: VecEnv = SubprocVecEnv(fns, start_method="fork") if subprocess and n_envs > 1 else DummyVecEnv(fns)
    venv.seed(seed)
    if monitor:
        venv = VecMonitor(venv, info_keywords=("is_success", "collision", "timeout"))
    return ForecastVecWrapper(venv, cfg, fc)
