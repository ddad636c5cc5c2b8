"""Observation adapter: raw CrowdNav-v0 observations -> what a policy network learns from.

Why an adapter: the env shows the whole 16 m arena (80 x 80 px) in world coordinates. A policy
only needs the crowd near the robot, and learns far faster when that neighbourhood is always at
the same place in its input. So each map is cropped around the robot (translation only, world
axes kept: the goal direction is in the state vector, and rotating would cost a warpAffine per
map). The default 32 x 32 px crop covers 6.4 m, i.e. 3.2 m either side, which a pedestrian at
1.2 m/s plus the robot at 1 m/s close in about 1.5 s, and a 4.8 s forecast reaches well past.

Scales (so every input is of order one, which PPO's unnormalised inputs need):
* maps x :data:`MAP_SCALE` (50): one isolated person's peak density 0.0177 -> 0.88;
* goal: unit direction plus distance / 10 m; velocity / v_max; position / 8 m (the arena's
  half-width, so the walls are at +-1).

Both the single-env :class:`EgoObservation` (gym ObservationWrapper) and the batched
:func:`adapt_batch` (used by :class:`agents.vec.ForecastVecWrapper`) call the same code, so a
policy trained on vectorised envs sees exactly what it sees at evaluation.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crowdnav_env.density import WorldGrid

MAP_SCALE = 50.0
OBS_MODES = ("state", "past", "forecast")
ROBOT_DIM = 7  # goal dir x, y, goal dist / 10, vel x, y / v_max, pos x, y / 8


@dataclass(frozen=True)
class ObsConfig:
    """What the policy sees. Stored next to a trained agent so evaluation rebuilds the same input.

    ``past_frames`` / ``forecast_frames`` index the env's 8 past (oldest first) and 12 forecast
    maps; the defaults take every other frame (0.8 s apart), which keeps motion visible while
    halving the CNN's input (the frames in between are nearly redundant at sigma = 0.6 m).
    """

    mode: str = "past"
    crop_px: int = 32
    pool: int = 1  # average-pool the crop by this factor (a wider view at the same CNN cost)
    past_frames: tuple[int, ...] = (1, 3, 5, 7)
    forecast_frames: tuple[int, ...] = (1, 3, 5, 7, 9, 11)
    v_max_mps: float = 1.0
    grid: WorldGrid = field(default_factory=WorldGrid)

    def __post_init__(self) -> None:
        if self.mode not in OBS_MODES:
            raise ValueError(f"obs mode {self.mode!r}; valid choices: {list(OBS_MODES)}")
        if self.crop_px < 4 or self.crop_px % 2:
            raise ValueError(f"crop_px must be an even number >= 4; got {self.crop_px}")
        if self.pool < 1 or self.crop_px % self.pool or self.crop_px // self.pool < 4:
            raise ValueError(f"pool must divide crop_px={self.crop_px} and leave >= 4 px; got {self.pool}")

    @property
    def map_px(self) -> int:
        """Side of the policy's map input (crop_px / pool)."""
        return self.crop_px // self.pool

    @property
    def n_channels(self) -> int:
        if self.mode == "state":
            return 0
        n = len(self.past_frames)
        return n + len(self.forecast_frames) if self.mode == "forecast" else n

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("grid")
        d["past_frames"], d["forecast_frames"] = list(self.past_frames), list(self.forecast_frames)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "ObsConfig":
        d = dict(d)
        d["past_frames"] = tuple(d.get("past_frames", cls.past_frames))
        d["forecast_frames"] = tuple(d.get("forecast_frames", cls.forecast_frames))
        return cls(**d)

    def observation_space(self) -> spaces.Dict:
        sp = {"robot": spaces.Box(-np.inf, np.inf, (ROBOT_DIM,), dtype=np.float32)}
        if self.n_channels:
            sp["maps"] = spaces.Box(0.0, np.inf, (self.n_channels, self.map_px, self.map_px), dtype=np.float32)
        return spaces.Dict(sp)


def robot_features(robot: np.ndarray, v_max_mps: float = 1.0) -> np.ndarray:
    """``(N, 8)`` raw robot obs -> ``(N, 7)`` scaled features (see the module docstring)."""
    r = np.asarray(robot, dtype=np.float32).reshape(-1, 8)
    dist = np.hypot(r[:, 0], r[:, 1])
    unit = r[:, :2] / np.maximum(dist, 1e-6)[:, None]
    out = np.empty((r.shape[0], ROBOT_DIM), dtype=np.float32)
    out[:, :2] = unit
    out[:, 2] = dist / 10.0
    out[:, 3:5] = r[:, 2:4] / v_max_mps
    out[:, 5:7] = r[:, 4:6] / 8.0
    return out


def crop_maps(maps: np.ndarray, centre_uv: np.ndarray, crop_px: int) -> np.ndarray:
    """Robot-centred crops of ``maps`` ``(N, C, H, W)`` at pixel centres ``(N, 2)`` (u, v).

    The crop's pixel ``(crop_px // 2, crop_px // 2)`` is the map pixel that holds the centre,
    i.e. crop pixel (r, c) is map pixel (floor(v) - h + r, floor(u) - h + c) with h = crop_px // 2.
    Outside the map is zero (no one is there: the arena's walls are its edge). Integer slicing of
    a zero-padded copy: exact pixels, no resampling blur, ~10 us per crop; the sub-pixel position
    the slicing drops (< 0.2 m) is in the state vector.
    """
    maps = np.asarray(maps, dtype=np.float32)
    n, c, h, w = maps.shape
    half = crop_px // 2
    padded = np.zeros((n, c, h + 2 * crop_px, w + 2 * crop_px), dtype=np.float32)
    padded[:, :, crop_px:crop_px + h, crop_px:crop_px + w] = maps
    cols = np.clip(np.floor(centre_uv[:, 0]).astype(np.int64), -half, w + half - 1)
    rows = np.clip(np.floor(centre_uv[:, 1]).astype(np.int64), -half, h + half - 1)
    out = np.empty((n, c, crop_px, crop_px), dtype=np.float32)
    for i in range(n):
        r0, c0 = rows[i] - half + crop_px, cols[i] - half + crop_px
        out[i] = padded[i, :, r0:r0 + crop_px, c0:c0 + crop_px]
    return out


def ego_maps(maps: np.ndarray, centre_uv: np.ndarray, cfg: ObsConfig) -> np.ndarray:
    """Crops (:func:`crop_maps`), average-pooled by ``cfg.pool``, x :data:`MAP_SCALE`: ``(N, C, S, S)``."""
    out = crop_maps(maps, centre_uv, cfg.crop_px)
    if cfg.pool > 1:
        n, c, s, _ = out.shape
        p = cfg.pool
        out = out.reshape(n, c, s // p, p, s // p, p).mean(axis=(3, 5))
    return out * np.float32(MAP_SCALE)


def adapt_batch(obs: dict[str, np.ndarray], cfg: ObsConfig) -> dict[str, np.ndarray]:
    """Batched raw obs (``robot`` (N, 8), ``density`` (N, 8, H, W), ``forecast`` (N, 12, H, W))
    -> policy obs (``robot`` (N, 7), ``maps`` (N, C, crop, crop)), float32."""
    robot = np.asarray(obs["robot"], dtype=np.float32).reshape(-1, 8)
    out = {"robot": robot_features(robot, cfg.v_max_mps)}
    if cfg.mode == "state":
        return out
    stacks = [np.asarray(obs["density"])[:, list(cfg.past_frames)]]
    if cfg.mode == "forecast":
        if "forecast" not in obs:
            raise KeyError("obs mode 'forecast' needs a 'forecast' entry: give the env or wrapper a forecaster")
        stacks.append(np.asarray(obs["forecast"])[:, list(cfg.forecast_frames)])
    maps = np.concatenate(stacks, axis=1) if len(stacks) > 1 else stacks[0]
    uv = cfg.grid.world_to_px(robot[:, 4:6])
    out["maps"] = ego_maps(maps, uv, cfg)
    return out


def adapt_single(obs: dict[str, np.ndarray], cfg: ObsConfig) -> dict[str, np.ndarray]:
    """One raw obs -> one policy obs (no batch axis)."""
    batched = {k: np.asarray(v)[None] for k, v in obs.items()}
    return {k: v[0] for k, v in adapt_batch(batched, cfg).items()}


class EgoObservation(gym.ObservationWrapper):
    """Single-env wrapper: a CrowdNav-v0 env (with a forecaster for mode 'forecast') -> policy obs."""

    def __init__(self, env: gym.Env, cfg: ObsConfig):
        super().__init__(env)
        if cfg.mode == "forecast" and "forecast" not in env.observation_space.spaces:
            raise ValueError("obs mode 'forecast' needs an env made with a forecaster")
        self.cfg = cfg
        self.observation_space = cfg.observation_space()

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return adapt_single(observation, self.cfg)
