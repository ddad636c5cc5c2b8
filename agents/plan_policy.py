"""PPO over the planner's candidate plans: a policy that learns how to score each plan.

Why: PPO with a CNN on the crops (:mod:`agents.policies`) did not learn to avoid people on this
CPU budget (every shipped CNN agent collides in 51-90% of the test episodes, even on the true
future), while the sampling MPC on the same maps arrives in 88-97% of them. The MPC's cost is a
fixed, hand-set function of what the maps say along each candidate plan. This policy keeps the
candidates and the reading of the maps, and learns the scoring by RL instead:

* Action: ``Discrete(K)``, one of the MPC's K = 217 candidate plans (24 headings relative to the
  goal x 3 speeds x 3 first-segment lengths, then straight at the goal; plus stop). The env is
  sent the plan's first velocity (:func:`plan_velocities`), as the MPC executes its best plan's.
* Features per plan, all read off the policy's usual observation (the robot-centred crops and the
  robot state, :mod:`agents.observation`): the normalised density along the plan at 24 sample
  times 0.2 s apart (bilinear, from the crop at the nearest available map times before and after,
  their max; zero beyond the 3.2 m the crop shows), the goal distance at the horizon end and
  averaged over the plan, the plan's speed, its change from the current velocity, its heading
  relative to the goal and the share of its samples behind the walls.
* Score: one small MLP shared by all plans -> a logit per plan (a categorical policy over plans).
  The critic reads the robot state and the max and mean of the plans' hidden features.

So a ``past`` policy scores plans against the current map held still (what the ``reactive``
planner sees), a ``forecast`` one against the forecast crops, and an ``oracle`` one against the
true future, with the same network and PPO settings (where the training crowds differ, e.g. a
crowd pool for a learned forecaster, a past agent on the same pool is the control). This is a strong prior that the CNN policies lack; its results are
not those of the CNN agents and are reported under their own names (``ppo_plan_*``).

``--policy cnn_plans`` keeps the action space and drops the prior: the CNN of :mod:`agents.policies`
on the crops, with a categorical head over the same K plans (:class:`PlanIndexVecWrapper`). It
separates the two differences between the CNN agents and the plan policy: the CNN agents imitate
the teacher's velocity by MSE, which averages a pass on the left with a pass on the right, where a
categorical head picks one of them; the plan policy also reads the maps along each plan by fixed
geometry, where the CNN has to learn where to look.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import MultiInputActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from torch import nn

from .observation import MAP_SCALE, ObsConfig
from .planners import FORECAST_TUNED, FRAME_S, PEAK, WALL_M, SamplingMPC

N_SCALARS = 7  # end / mean goal distance, speed, change of velocity, cos / sin of heading, walls


@lru_cache(maxsize=1)
def _candidates() -> SamplingMPC:
    """The MPC whose candidate plans the policy chooses among (FORECAST_TUNED's geometry; read only)."""
    return SamplingMPC(FORECAST_TUNED, forecaster=None)


def n_plans() -> int:
    """K, the number of candidate plans (the size of the action space)."""
    return len(_candidates()._ang)


def plan_velocities(robot_feat: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Chosen plan ``index`` ``(N,)`` -> env action ``(N, 2)`` (velocity / v_max), from the scaled robot
    features ``(N, 7)`` (goal direction and distance / 10). Like the MPC, the straight-at-goal plan slows
    down inside one frame of the goal instead of overshooting it."""
    mpc = _candidates()
    r = np.asarray(robot_feat, dtype=np.float64).reshape(-1, 7)
    k = np.asarray(index, dtype=np.int64).reshape(-1)
    if k.shape[0] != r.shape[0]:
        raise ValueError(f"{k.shape[0]} plan indices for {r.shape[0]} robot states")
    if np.any((k < 0) | (k >= len(mpc._ang))):
        raise ValueError(f"plan index out of range 0..{len(mpc._ang) - 1}: {k.tolist()}")
    a = np.arctan2(r[:, 1], r[:, 0]) + mpc._ang[k]
    act = mpc._speed[k, None] * np.stack([np.cos(a), np.sin(a)], axis=1)
    dist = 10.0 * r[:, 2]
    slow = (mpc._ang[k] == 0.0) & (dist < FRAME_S)  # v_max = 1 in units of the action
    act[slow] *= (dist[slow] / FRAME_S)[:, None]
    return act.astype(np.float32)


def channel_times_s(cfg: ObsConfig) -> np.ndarray:
    """Time (s, 0 = now) of each map channel of the policy obs: past frames then forecast frames."""
    past = [(f - 7) * FRAME_S for f in cfg.past_frames]  # frame 7 is the current map
    fut = [(f + 1) * FRAME_S for f in cfg.forecast_frames] if cfg.mode == "forecast" else []
    return np.asarray(past + fut, dtype=np.float64)


class PlanFeatures(nn.Module):
    """Crops ``(B, C, S, S)`` + robot features ``(B, 7)`` -> per-plan features ``(B, K, J + N_SCALARS)``.

    Fixed geometry, no learned weights: computed once per env step (:class:`PlanVecWrapper`,
    :func:`plan_obs`), not in every PPO epoch.
    """

    def __init__(self, cfg: ObsConfig):
        super().__init__()
        if cfg.mode == "state":
            raise ValueError("the plan policy reads maps: obs mode 'past' or 'forecast'")
        if 7 not in cfg.past_frames:
            raise ValueError(f"the plan policy needs the current map (past frame 7); past_frames={cfg.past_frames}")
        if cfg.v_max_mps != 1.0 or (cfg.grid.center_x_m, cfg.grid.center_y_m) != (0.0, 0.0):
            raise ValueError("the plan policy's geometry assumes v_max 1 m/s and the arena centred on the origin; "
                             f"got v_max_mps={cfg.v_max_mps}, centre=({cfg.grid.center_x_m}, {cfg.grid.center_y_m})")
        mpc = _candidates()
        self.n_plans, self.n_times = len(mpc._ang), len(mpc._t)
        self.n_features = self.n_times + N_SCALARS
        self.crop_px, self.res_m = cfg.crop_px, cfg.grid.resolution_m
        self.half_extent_m = 0.5 * cfg.grid.extent_m
        self.register_buffer("ang", torch.tensor(mpc._ang, dtype=torch.float32))  # (K,)
        self.register_buffer("speed", torch.tensor(mpc._speed, dtype=torch.float32))  # (K,)
        self.register_buffer("t_switch", torch.tensor(mpc._switch_half * 0.5 * FRAME_S, dtype=torch.float32))  # (K,)
        self.register_buffer("t", torch.tensor(mpc._t, dtype=torch.float32))  # (J,)
        # which channels a sample at time t reads: the latest map at or before t and the first at or
        # after it (the last one beyond the last map); their max, as the MPC does between frames
        times = channel_times_s(cfg)
        order = np.argsort(times)
        ts = times[order]
        lo = [order[np.searchsorted(ts, t + 1e-9, side="right") - 1] for t in mpc._t]
        hi = [order[min(np.searchsorted(ts, t - 1e-9, side="left"), len(ts) - 1)] for t in mpc._t]
        self.register_buffer("ch_lo", torch.tensor(lo, dtype=torch.long))  # (J,)
        self.register_buffer("ch_hi", torch.tensor(hi, dtype=torch.long))  # (J,)

    @torch.no_grad()
    def forward(self, maps: torch.Tensor, robot: torch.Tensor) -> torch.Tensor:
        b = robot.shape[0]
        goal_dir = robot[:, :2] / robot[:, :2].norm(dim=1, keepdim=True).clamp_min(1e-6)  # (B, 2)
        goal = goal_dir * (10.0 * robot[:, 2:3])  # (B, 2) goal relative to the robot, m
        pos = 8.0 * robot[:, 5:7]  # (B, 2) world m
        a = torch.atan2(goal_dir[:, 1:2], goal_dir[:, 0:1]) + self.ang  # (B, K)
        v1 = self.speed[:, None] * torch.stack([a.cos(), a.sin()], dim=-1)  # (B, K, 2), m/s (v_max = 1)
        t = self.t.view(1, 1, -1, 1)  # (1, 1, J, 1)
        t_sw = self.t_switch.view(1, -1, 1, 1)  # (1, K, 1, 1)
        seg1 = v1[:, :, None] * torch.minimum(t, t_sw)  # (B, K, J, 2)
        to_goal = goal[:, None] - v1 * self.t_switch.view(1, -1, 1)  # (B, K, 2)
        dist = to_goal.norm(dim=-1, keepdim=True)  # (B, K, 1)
        unit = to_goal / dist.clamp_min(1e-6)
        run = torch.minimum((t - t_sw).clamp_min(0.0)[..., 0], dist)  # (B, K, J)
        plans = seg1 + unit[:, :, None] * run[..., None]  # (B, K, J, 2) relative to the robot, m
        # crop pixel coordinates: crop column c holds map column floor(u_robot) - S/2 + c (crop_maps). The
        # crops were cut at the float64 position, this floors the float32 one of the robot features: within
        # ~1e-6 px of a pixel edge the two can differ and every read shifts by one pixel (0.2 m); measured
        # (review, 2M random positions) 1.5e-6 / 3e-6 of the steps in u / v.
        u_r = (pos[:, 0] + self.half_extent_m) / self.res_m  # (B,)
        v_r = (self.half_extent_m - pos[:, 1]) / self.res_m
        col = (u_r - torch.floor(u_r) + self.crop_px // 2)[:, None, None] + plans[..., 0] / self.res_m
        row = (v_r - torch.floor(v_r) + self.crop_px // 2)[:, None, None] - plans[..., 1] / self.res_m
        grid = torch.stack([2 * col / self.crop_px - 1, 2 * row / self.crop_px - 1], dim=-1)  # (B, K, J, 2)
        val = F.grid_sample(maps, grid, mode="bilinear", padding_mode="zeros", align_corners=False)  # (B, C, K, J)
        val = val.permute(0, 3, 1, 2)  # (B, J, C, K)
        jr = torch.arange(val.shape[1], device=val.device)
        rho = torch.maximum(val[:, jr, self.ch_lo], val[:, jr, self.ch_hi]).transpose(1, 2)  # (B, K, J)
        rho = rho / (MAP_SCALE * PEAK)  # 1 = on top of one person
        gap = (goal[:, None, None] - plans).norm(dim=-1)  # (B, K, J)
        world = pos[:, None, None] + plans
        outside = (world.abs() > WALL_M).any(dim=-1).float().mean(dim=-1)  # (B, K)
        dv = (v1 - robot[:, None, 3:5]).norm(dim=-1)  # (B, K)
        rel = self.ang.expand(b, -1)
        scalars = torch.stack([gap[..., -1] / 10.0, gap.mean(dim=-1) / 10.0, self.speed.expand(b, -1), dv,
                               rel.cos(), rel.sin(), outside], dim=-1)  # (B, K, N_SCALARS)
        return torch.cat([rho, scalars], dim=-1)


def plan_obs(policy_obs: dict[str, np.ndarray], features: PlanFeatures) -> dict[str, np.ndarray]:
    """Batched policy obs (``maps``, ``robot``) -> the plan policy's obs (``plans`` (N, K, F), ``robot``)."""
    plans = features(torch.as_tensor(policy_obs["maps"]), torch.as_tensor(policy_obs["robot"]))
    return {"plans": plans.numpy(), "robot": policy_obs["robot"]}


def plan_observation_space(features: PlanFeatures) -> spaces.Dict:
    return spaces.Dict({"plans": spaces.Box(-np.inf, np.inf, (features.n_plans, features.n_features), dtype=np.float32),
                        "robot": spaces.Box(-np.inf, np.inf, (7,), dtype=np.float32)})


class PlanIndexVecWrapper(VecEnvWrapper):
    """On top of :class:`agents.vec.ForecastVecWrapper`: ``Discrete(K)`` plan indices -> the env's
    velocity actions, from the latest obs; the obs pass through (the CNN over plans, ``cnn_plans``)."""

    def __init__(self, venv: VecEnv, observation_space: spaces.Space | None = None):
        super().__init__(venv, observation_space=observation_space, action_space=spaces.Discrete(n_plans()))
        self._robot: np.ndarray | None = None

    def _obs(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return obs

    def reset(self) -> dict[str, np.ndarray]:
        obs = self._obs(self.venv.reset())
        self._robot = obs["robot"]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        if self._robot is None:
            raise RuntimeError("step before reset")
        self.venv.step_async(plan_velocities(self._robot, actions))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        obs = self._obs(obs)
        self._robot = obs["robot"]  # after an episode end: the new episode's first obs, as SB3 acts on it
        for info in infos:
            if "terminal_observation" in info:
                t = info["terminal_observation"]
                one = self._obs({k: np.asarray(v)[None] for k, v in t.items()})
                info["terminal_observation"] = {k: v[0] for k, v in one.items()}
        return obs, rewards, dones, infos


class PlanVecWrapper(PlanIndexVecWrapper):
    """:class:`PlanIndexVecWrapper` whose obs are the per-plan features of the crops (terminal obs too)."""

    def __init__(self, venv: VecEnv, cfg: ObsConfig):
        self.features = PlanFeatures(cfg)
        super().__init__(venv, observation_space=plan_observation_space(self.features))

    def _obs(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return plan_obs(obs, self.features)


class PlanScorer(BaseFeaturesExtractor):
    """``{"plans": (K, F), "robot": (7,)}`` -> ``[K plan logits, critic features]``: one MLP scores every plan."""

    def __init__(self, observation_space: gym.spaces.Dict, hidden: int = 64):
        k, f = observation_space["plans"].shape
        super().__init__(observation_space, features_dim=k + 7 + 2 * hidden)
        self.n_plans, self.value_dim = k, 7 + 2 * hidden
        self.plan_mlp = nn.Sequential(nn.Linear(f, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.logit = nn.Linear(hidden, 1)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        h = self.plan_mlp(obs["plans"])  # (B, K, H)
        logits = self.logit(h)[..., 0]  # (B, K)
        critic = torch.cat([obs["robot"], h.amax(dim=1), h.mean(dim=1)], dim=1)  # (B, 7 + 2H)
        return torch.cat([logits, critic], dim=1)


class _SplitHeads(nn.Module):
    """SB3's mlp_extractor slot: the logits pass through, the critic features get an MLP."""

    def __init__(self, n_plans: int, value_in: int, value_hidden: int = 128):
        super().__init__()
        self.n_plans = n_plans
        self.latent_dim_pi, self.latent_dim_vf = n_plans, value_hidden
        self.value = nn.Sequential(nn.Linear(value_in, value_hidden), nn.ReLU())

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return features[:, :self.n_plans]

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.value(features[:, self.n_plans:])


class PlanPolicy(MultiInputActorCriticPolicy):
    """Actor-critic over plans: :class:`PlanScorer` features, logits used as they are."""

    def __init__(self, observation_space: gym.spaces.Dict, action_space: gym.spaces.Space, lr_schedule: Any,
                 **kwargs: Any):
        if not isinstance(action_space, spaces.Discrete):
            raise ValueError(f"the plan policy chooses a plan: needs a Discrete action space, got {action_space}")
        kwargs.setdefault("features_extractor_class", PlanScorer)
        kwargs["ortho_init"] = False  # PyTorch's default init; the logits start near uniform
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build_mlp_extractor(self) -> None:
        fe = self.features_extractor
        if self.action_space.n != fe.n_plans:
            raise ValueError(f"action space has {self.action_space.n} actions, the scorer {fe.n_plans} plans")
        self.mlp_extractor = _SplitHeads(fe.n_plans, fe.value_dim)

    def _build(self, lr_schedule: Any) -> None:
        super()._build(lr_schedule)
        self.action_net = nn.Identity()  # the scorer's logits are the policy's
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
