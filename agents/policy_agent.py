"""A trained SB3 policy behind the planners' interface (``reset``, ``predict(raw_obs)``).

A saved agent is two files: ``<name>.zip`` (SB3) and ``<name>.json`` beside it, which records
the observation config, the forecaster and the command that trained it, so evaluation rebuilds
exactly the input the policy was trained on.

Security: SB3 ``.zip`` files contain pickled objects (e.g. schedules), and unpickling runs code.
Only load files shipped in this package (``agents/trained/``) or ones you created yourself.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .observation import ObsConfig, adapt_single

ALGOS = ("ppo", "sac")
# cnn: the CNN on the crops, velocity actions; plans: the plan policy (agents/plan_policy.py);
# cnn_plans: the CNN on the crops choosing among the plan policy's candidate plans
POLICIES = ("cnn", "plans", "cnn_plans")
PLAN_POLICIES = ("plans", "cnn_plans")  # those whose actions index the MPC's candidate plans


def meta_path(zip_path: str | Path) -> Path:
    """The JSON sidecar of a saved agent."""
    p = Path(zip_path)
    return p.with_suffix(".json")


def save_agent(model: Any, path: str | Path, meta: dict[str, Any]) -> None:
    """Write ``path`` (.zip) and its JSON sidecar atomically (temp file + rename), sidecar first, so
    a run killed mid-write leaves the previous checkpoint whole."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    side = meta_path(path)
    tmp_side = side.with_suffix(".json.tmp")
    tmp_side.write_text(json.dumps(meta, indent=2))
    os.replace(tmp_side, side)
    tmp = path.with_name(path.stem + ".tmp.zip")
    model.save(str(tmp))
    os.replace(tmp, path)


class PolicyAgent:
    """SB3 model + obs config. ``predict`` takes the env's raw obs and returns a deterministic action."""

    def __init__(self, model: Any, cfg: ObsConfig, forecaster: str | None, name: str = "policy", policy: str = "cnn",
                 forecast_every: int = 1, forecast_between: str | None = None):
        if policy not in POLICIES:
            raise ValueError(f"unknown policy {policy!r}; valid: {list(POLICIES)}")
        self.model, self.cfg, self.name = model, cfg, name
        self.forecast_every = int(forecast_every)  # env steps between forecaster runs, as in training
        self.forecast_between = forecast_between  # the cheaper forecaster fused in between, as in training
        self.plan_actions = policy in PLAN_POLICIES
        self.plans = None  # the plan policy's feature geometry (agents/plan_policy.py), when it is one
        if policy == "plans":
            from .plan_policy import PlanFeatures

            self.plans = PlanFeatures(cfg)
        self.forecaster = forecaster if cfg.mode == "forecast" else None

    def reset(self) -> None:
        """The policies are feed-forward: nothing to reset."""

    def predict(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        adapted = adapt_single(obs, self.cfg)
        if not self.plan_actions:
            action, _ = self.model.predict(adapted, deterministic=True)
            return np.asarray(action, dtype=np.float32)
        from .plan_policy import plan_obs, plan_velocities

        batched = {k: v[None] for k, v in adapted.items()}
        if self.plans is not None:
            batched = plan_obs(batched, self.plans)
        index, _ = self.model.predict(batched, deterministic=True)
        return plan_velocities(adapted["robot"][None], np.asarray(index).reshape(1))[0]

    @classmethod
    def load(cls, path: str | Path, name: str | None = None) -> "PolicyAgent":
        """Load ``path`` (.zip) and its ``.json`` sidecar. See the module docstring on pickle."""
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"no saved agent at {path}")
        mp = meta_path(path)
        if not mp.exists():
            raise FileNotFoundError(f"{path} has no {mp.name} beside it (obs config and forecaster)")
        meta = json.loads(mp.read_text())
        algo = meta.get("algo", "ppo")
        if algo not in ALGOS:
            raise ValueError(f"{mp}: unknown algo {algo!r}; valid: {list(ALGOS)}")
        policy = meta.get("policy", "cnn")
        if policy not in POLICIES:
            raise ValueError(f"{mp}: unknown policy {policy!r}; valid: {list(POLICIES)}")
        import torch
        from stable_baselines3 import PPO, SAC

        torch.set_num_threads(1)  # batch-1 inference: threads only add overhead
        model = (PPO if algo == "ppo" else SAC).load(str(path), device="cpu")
        return cls(model, ObsConfig.from_dict(meta["obs"]), meta.get("forecaster"), name or path.stem,
                   policy=policy, forecast_every=meta.get("forecast_every", 1),
                   forecast_between=meta.get("forecast_between"))
