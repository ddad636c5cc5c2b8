"""Classical planners with the agents' interface: ``reset()``, ``predict(obs) -> action``.

They show what a forecast is worth without the variance of RL (DESIGN §11): the same sampling
MPC is run on different beliefs about the next 4.8 s, so collision differences are the forecasts'.

* :class:`StraightPlanner` - full speed at the goal; the floor every avoider must beat.
* :class:`SamplingMPC` - scores ~220 candidate velocity plans against a sequence of density maps:
  ``reactive`` feeds it the *current* observed map for every future time (people frozen) over a
  short horizon with a wide margin (tuned on validation seeds 0-99, see ``REACTIVE_TUNED``);
  ``forecast_mpc`` feeds it the forecast maps over the full 4.8 s horizon. Every
  ``forecast_mpc_<forecaster>`` uses the same ``FORECAST_TUNED`` (tuned with oracle forecasts), so
  differences between them are the forecasts'. The ``*_tuned`` planners are the exceptions, each
  with its caution tuned for its own forecaster on validation seeds: the tracks planner
  (``TRACKS_TUNED``) and the two trackers it is compared with (``CV_TUNED``), so that that
  comparison does not rest on a setting tuned for another forecast. The head fine-tuned on
  dropouts has both the tracks planner's (``..._dropouts_tuned``) and its own (``..._dropouts_retuned``,
  ``DROPOUTS_TUNED``); fused with the coasting tracker it has ``MAX_COAST_TUNED``.

Candidate plans (vectorised numpy, no loops over candidates): a first segment at one of 24
headings (relative to the goal direction) x 3 speeds for 0.8 s, 2.4 s or the whole horizon, then
straight at the goal at full speed; plus "stop". Positions are sampled every 0.2 s (half a
frame), because robot and pedestrian close in at up to ~2.2 m/s, i.e. ~0.9 m per 0.4 s frame,
more than the 0.6 m contact distance. Between frames a sample takes the max of the two
neighbouring maps. Densities are read by bilinear interpolation and normalised by one person's
peak, so 1.0 = on top of someone, 0.61 = contact distance (0.6 m), 0.25 = 1 m.

Cost = goal distance left at the horizon end (m) + ``w_density`` * discounted mean density along
the plan + ``w_hard`` * discounted count of samples above ``threshold`` (the safety margin) +
walls + a small smoothness term (+ optionally ``w_progress`` * mean goal distance over the plan's
samples: without it every plan that reaches the goal inside the horizon costs 0 at the end, so near
the goal the smoothness term keeps the last heading and the robot orbits the goal until time runs
out). The first 0.4 s of the best plan is executed (receding horizon).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from crowdnav_env.density import SIGMA_PX, WorldGrid
from crowdnav_env.forecasters import T_PRED

FRAME_S = 0.4
PEAK = 1.0 / (2 * np.pi * SIGMA_PX**2)  # one isolated person's peak density
WALL_M = 7.6  # arena half-width (8 m) minus the robot radius and a little


class StraightPlanner:
    """Heads straight for the goal at full speed, ignoring everyone."""

    name = "straight"
    forecaster = None

    def reset(self) -> None:
        """Nothing to reset (stateless)."""

    def predict(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        g = np.asarray(obs["robot"][:2], dtype=np.float64)
        d = np.hypot(*g)
        return (g / max(d, 1e-6) * min(1.0, d / FRAME_S)).astype(np.float32)


@dataclass(frozen=True)
class MPCParams:
    """Knobs of :class:`SamplingMPC`. The defaults are the first shipped ``forecast_mpc`` (tuned on
    seeds 0-99, no progress term, ``PLANNER_V0``); ``FORECAST_TUNED`` is the one in use."""

    horizon_frames: int = T_PRED  # 12 x 0.4 s = 4.8 s
    threshold: float = 0.5  # normalised density counted as a near-collision (0.5 ~ 0.7 m from one person)
    w_hard: float = 2.0  # per discounted sample above the threshold, in metres of goal progress
    w_density: float = 0.0  # per unit of discounted mean density along the plan
    discount: float = 0.8  # per 0.4 s: near-term risk weighs more (forecasts blur, the plan is redone)
    w_smooth: float = 0.1  # per m/s of change from the last action (avoid dithering)
    n_headings: int = 24
    speeds: tuple[float, ...] = (0.35, 0.7, 1.0)
    switch_frames: tuple[int, ...] = (2, 6, 12)
    persistence: bool = False  # True: use only the current observed map (the reactive planner)
    # Per m of goal distance averaged over the plan's samples (0 = off, as in PLANNER_V0): rewards
    # arriving sooner, also once the goal is within the horizon's reach (end distance 0 for many plans).
    w_progress: float = 0.0
    # Per forecast frame (0.4 s, 0.8 s, ...): multiplier on the normalised density, (true density)
    # / (forecast density) at true person centres, from calibrate_peak_gain on validation seeds.
    # Why: a learned forecaster blurs a person more the further ahead, so a threshold tuned on sharp
    # maps stops firing; () = no correction (sharp forecasts: oracle, constant velocity).
    lead_gain: tuple[float, ...] = ()
    # Metres per second of lead time by which each forecast frame is dilated (a grey max filter of
    # radius spread * lead): a sharp trajectory forecast says where someone will be, not how sure it
    # is, and a person who turns 2 s from now is missed by a plan that skims the predicted disc.
    # Radii are rounded to whole pixels. 0 = off, in every shipped setting: on validation seeds it
    # never raised mean success (docs/navigation.md, "Growing the margin with lead time").
    spread_mps: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.spread_mps) and self.spread_mps >= 0):
            raise ValueError(f"MPCParams.spread_mps must be finite and >= 0, got {self.spread_mps!r}")
        g = np.asarray(self.lead_gain, dtype=np.float64)
        if g.size and (g.ndim != 1 or g.size != self.horizon_frames or not np.all(np.isfinite(g)) or np.any(g <= 0)):
            raise ValueError(f"MPCParams.lead_gain must be {self.horizon_frames} finite values > 0 "
                             f"(one per forecast frame), got {self.lead_gain!r}")


class SamplingMPC:
    """Sampling MPC over density maps (see the module docstring).

    Args:
        params: the knobs.
        forecaster: the name of the forecaster the env must supply ("forecast" obs); ignored
            when ``params.persistence`` (reactive).
        name: reported name.
        v_max_mps: the robot's top speed (holonomic action = velocity / v_max).
    """

    def __init__(self, params: MPCParams = MPCParams(), forecaster: str | None = "crowdmac",
                 name: str = "forecast_mpc", v_max_mps: float = 1.0, grid: WorldGrid | None = None):
        self.params = params
        self.forecaster = None if params.persistence else forecaster
        self.name = name
        self.v_max = v_max_mps
        self.grid = grid or WorldGrid()
        self._build_candidates()
        self.reset()

    def reset(self) -> None:
        """Forget the last action (the smoothness term's reference)."""
        self._last = np.zeros(2)

    def _build_candidates(self) -> None:
        p = self.params
        n_half = 2 * p.horizon_frames
        ang = np.linspace(-np.pi, np.pi, p.n_headings, endpoint=False)
        heads, speeds, switch = np.meshgrid(ang, np.asarray(p.speeds), np.asarray(p.switch_frames), indexing="ij")
        self._ang = np.append(heads.ravel(), 0.0)
        self._speed = np.append(speeds.ravel(), 0.0)
        sw = np.append(np.minimum(switch.ravel(), p.horizon_frames), p.horizon_frames)
        self._switch_half = 2 * sw  # first-segment length in half-frames
        self._t = 0.5 * FRAME_S * np.arange(1, n_half + 1)  # sample times (s)
        self._w = p.discount ** (self._t / FRAME_S)  # (J,)
        self._w /= self._w.sum()
        # density multiplier per frame index (frame 0 = the current observed map, gain 1)
        self._gain = np.concatenate([[1.0], np.asarray(p.lead_gain, dtype=np.float64)])
        # dilation kernel per forecast frame, radius rounded to whole pixels (None: rounds to 0)
        radius_px = [round(p.spread_mps * FRAME_S * f / self.grid.resolution_m) for f in range(1, p.horizon_frames + 1)]
        self._spread = [None if r < 1 else cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1,) * 2)
                        for r in radius_px]

    def _plans(self, pos: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(K, J, 2)`` of every candidate at the sample times, and first velocities ``(K, 2)``."""
        g = goal - pos
        base = np.arctan2(g[1], g[0])
        a = base + self._ang
        v1 = self.v_max * self._speed[:, None] * np.stack([np.cos(a), np.sin(a)], axis=1)  # (K, 2)
        t = self._t[None, :]  # (1, J)
        t_sw = (self._switch_half * 0.5 * FRAME_S)[:, None]  # (K, 1)
        seg1 = pos + v1[:, None, :] * np.minimum(t, t_sw)[..., None]  # (K, J, 2)
        p_sw = pos + v1 * t_sw  # (K, 2)
        to_goal = goal - p_sw
        dist = np.hypot(to_goal[:, 0], to_goal[:, 1])
        unit = to_goal / np.maximum(dist, 1e-6)[:, None]
        run = np.minimum(self.v_max * np.maximum(t - t_sw, 0.0), dist[:, None])  # (K, J)
        plans = seg1 + unit[:, None, :] * run[..., None]
        return plans, v1

    def _sample(self, frames: np.ndarray, plans: np.ndarray) -> np.ndarray:
        """Normalised density ``(K, J)`` along the plans; ``frames`` ``(F, H, W)`` at t = 0, 0.4, ...

        With ``lead_gain``, each frame is scaled by its own gain before the max over the two frames a
        0.2 s sample reads (frame 0, the current observed map, has gain 1)."""
        k, j, _ = plans.shape
        uv = self.grid.world_to_px(plans) - 0.5  # pixel-centre coordinates
        h, w = frames.shape[1:]
        u = np.clip(uv[..., 0], 0, w - 1.001)
        v = np.clip(uv[..., 1], 0, h - 1.001)
        u0, v0 = u.astype(np.int64), v.astype(np.int64)
        fu, fv = u - u0, v - v0
        out = np.zeros((k, j))
        half = np.arange(1, j + 1)
        for f_idx in (np.minimum(half // 2, frames.shape[0] - 1), np.minimum((half + 1) // 2, frames.shape[0] - 1)):
            f = np.broadcast_to(f_idx[None, :], (k, j))
            val = ((1 - fu) * (1 - fv) * frames[f, v0, u0] + fu * (1 - fv) * frames[f, v0, u0 + 1]
                   + (1 - fu) * fv * frames[f, v0 + 1, u0] + fu * fv * frames[f, v0 + 1, u0 + 1])
            if len(self._gain) > 1:
                val = val * self._gain[np.minimum(f_idx, len(self._gain) - 1)][None, :]
            out = np.maximum(out, val)
        return out / PEAK

    def _spread_out(self, future: np.ndarray) -> np.ndarray:
        """Forecast frames ``(F, H, W)`` (0.4 s, 0.8 s, ... ahead), each dilated by ``spread_mps`` x
        its lead time; as they are when ``spread_mps`` is 0."""
        if not self.params.spread_mps:
            return future
        return np.stack([f if k is None else cv2.dilate(f, k) for f, k in zip(future, self._spread)])

    def costs(self, obs: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Cost of every candidate and its first velocity (for tests and visualisation)."""
        p = self.params
        robot = np.asarray(obs["robot"], dtype=np.float64)
        pos, goal = robot[4:6], robot[4:6] + robot[:2]
        current = np.asarray(obs["density"][-1], dtype=np.float32)
        if p.persistence:
            frames = current[None]
        else:
            if "forecast" not in obs:
                raise KeyError(f"{self.name} needs obs['forecast']: make the env with forecaster={self.forecaster!r}")
            future = self._spread_out(np.asarray(obs["forecast"], dtype=np.float32)[:p.horizon_frames])
            frames = np.concatenate([current[None], future])
        plans, v1 = self._plans(pos, goal)
        rho = self._sample(frames, plans)  # (K, J)
        end = plans[:, -1]
        cost = np.hypot(end[:, 0] - goal[0], end[:, 1] - goal[1])
        cost = cost + p.w_density * (rho * self._w).sum(axis=1)
        cost = cost + p.w_hard * len(self._t) * ((rho > p.threshold) * self._w).sum(axis=1)
        outside = (np.abs(plans) > WALL_M).any(axis=2)
        cost = cost + 100.0 * outside.mean(axis=1)
        cost = cost + p.w_smooth * np.hypot(*(v1 - self._last * self.v_max).T)
        if p.w_progress:  # off (PLANNER_V0, reactive): skip the (K, J) distances
            cost = cost + p.w_progress * np.hypot(plans[..., 0] - goal[0], plans[..., 1] - goal[1]).mean(axis=1)
        return cost, v1

    def predict(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self.choose(obs)[1]

    def observe(self, action: np.ndarray) -> None:
        """Take ``action`` (velocity / v_max) as the last one executed: the smoothness term's reference
        when someone else drove (a DAgger student, agents/imitation.py)."""
        self._last = np.asarray(action, dtype=np.float64).reshape(2)

    def choose(self, obs: dict[str, np.ndarray]) -> tuple[int, np.ndarray]:
        """The index of the best candidate plan and the action taken (``predict``'s); the index is what
        the plan policy imitates (agents/imitation.py)."""
        cost, v1 = self.costs(obs)
        self.last_costs = cost  # every candidate's cost: the soft labels of DAgger's distillation (agents/imitation.py)
        best = int(np.argmin(cost))
        act = v1[best] / self.v_max
        g = np.asarray(obs["robot"][:2], dtype=np.float64)
        d = np.hypot(*g)
        if self._ang[best] == 0.0 and d < FRAME_S * self.v_max:  # do not overshoot the goal
            act = act * d / (FRAME_S * self.v_max)
        self._last = act
        return best, act.astype(np.float32)


# Reactive: only the current observed map, so a long horizon is meaningless (a frozen person
# looks safe to pass in front of); a short horizon and a wide margin do best (tuned on 0-99).
# Grid on seeds 0-99, miss 0 and 0.3 (runs/agents/tune): horizon 1-5 frames x threshold
# 0.05-0.4 x w_hard 2-6; collision rates ranged 54-82% (miss 0) and 83-96% (miss 0.3).
REACTIVE_TUNED = MPCParams(horizon_frames=1, threshold=0.15, w_hard=2.0, w_density=4.0, discount=1.0,
                           persistence=True)
# The first shared setting: a grid on seeds 0-99 with oracle forecasts (the forecast-independent
# part of the cost: how timid to be): discount 0.7-0.9 x threshold 0.25-0.6 x w_hard 0.5-6 x
# w_density 0-2. Kept to reproduce the results measured with it.
PLANNER_V0 = MPCParams()
# With PLANNER_V0 and oracle forecasts most timeouts (39 of 44 on seeds 0-499) got within 4.8 m of
# the goal (23 by 18 s, all 39 by 26 s), then orbited it (all plans end at the goal, so the
# smoothness term kept the last heading); w_progress rewards arriving sooner, w_hard is raised to
# keep the margin against it.
# Grid with oracle forecasts on seeds 0-499 (runs/s13/planner/tune_oracle_*): w_progress 0-2 x
# w_hard 2-6 at miss 0, the best 3 also at miss 0.3. Success / collision / timeout: PLANNER_V0
# 90.0 / 1.2 / 8.8% (miss 0), 89.8 / 1.2 / 9.0% (miss 0.3); this 98.0 / 1.0 / 1.0% at both.
FORECAST_TUNED = MPCParams(w_progress=1.0, w_hard=6.0)
# CrowdMAC's density deficit per forecast frame at miss 0.3: agents.tune.calibrate_peak_gain
# ("crowdmac", 15 validation episodes, miss 0.3) with the shipped sim weights. It turns collisions
# into timeouts (README, Navigation); it is not the default, because success does not improve.
CROWDMAC_LEAD_GAIN = (1.516, 1.992, 2.37, 2.704, 3.108, 3.182, 3.191, 3.363, 3.515, 3.688, 3.669, 3.724)
# FORECAST_TUNED's caution re-tuned for crowdmac_tracks forecasts
# (``forecast_mpc_crowdmac_tracks_tuned``): with them the shared setting times out 11% of the test
# episodes at miss 0. agents.tune on validation seeds, miss 0 and 0.3, best mean success (17 Dec, bf16
# machine), three grids: seeds 0-99, w_progress {1, 2, 4} x w_hard {3, 6} x threshold {0.5, 0.7}; seeds
# 0-199, threshold {0.35, 0.42, 0.5} x w_progress {2, 3} x w_hard {6, 9}; seeds 0-199, threshold {0.5,
# 0.55, 0.6} x w_progress {2, 3} x w_hard {3, 4.5}. Below threshold 0.5 arrivals turn into timeouts
# (18.5-38% at miss 0); above it collisions rise (0.7: 44-68%). The winner: 90.0 / 59.5% success and 5.5
# / 38.0% collisions at miss 0 / 0.3 on seeds 0-199 (the shared setting ran on 0-99 only: 85 / 56%, 7 /
# 37%). On the test seeds: docs/navigation.md. Written out, not derived from FORECAST_TUNED, so that a
# change there does not move this tuned setting. Not the shared default: the comparison of forecasts
# keeps one setting.
TRACKS_TUNED = MPCParams(w_progress=3.0, w_hard=3.0)  # threshold 0.5, discount 0.8, the candidates: as FORECAST_TUNED
# The same re-tuning for the trackers that the tracks planner is compared with (20 Dec, the AMD
# fp32 machine; one grid each, where the tracks planner had three): agents.tune --planner
# forecast_mpc_constant_velocity[_coast] --episodes 200 (seeds 0-199) --miss-rates 0,0.3, grid
# threshold {0.42, 0.5, 0.6} x w_progress {1, 2, 3} x w_hard {3, 6}, best mean success. Both
# picked the same point as the tracks planner: constant velocity 89.5 / 38.5% success at miss 0 /
# 0.3 (shared setting 88.5 / 34.0%), coasting 88.0 / 62.0% (86.0 / 50.0%). Written out for the same
# reason as TRACKS_TUNED. On the test seeds: docs/navigation.md.
CV_TUNED = MPCParams(w_progress=3.0, w_hard=3.0)
# The dropouts head's own caution (``forecast_mpc_crowdmac_tracks_dropouts_retuned``; the ``_tuned``
# name borrows TRACKS_TUNED and keeps it, so that its records reproduce). 21 Dec, AMD fp32 machine:
# agents.tune --planner forecast_mpc_crowdmac_tracks_dropouts_tuned --episodes 200 (seeds 0-199), the
# trackers' grid threshold {0.42, 0.5, 0.6} x w_progress {1, 2, 3} x w_hard {3, 6}, one process per miss
# rate (0 and 0.3, joined by the same rule: best mean success). Each rate alone picked the same point:
# 88.5 / 58.0% success, 5.5 / 39.5% collisions at miss 0 / 0.3; TRACKS_TUNED 88.5 / 57.5%, 7.5 / 40.5%
# (one validation episode apart). Threshold 0.42 turned arrivals into timeouts (10-28.5% at miss 0),
# 0.6 into collisions (12.5-18%). On the test seeds: docs/navigation.md.
DROPOUTS_TUNED = MPCParams(w_progress=2.0, w_hard=3.0)  # threshold 0.5, discount 0.8, the candidates: as FORECAST_TUNED
# The same head and the coasting tracker fused, cell by cell the larger of their forecasts
# (``crowdnav_env.forecasters.MaxForecaster``; ``forecast_mpc_crowdmac_tracks_dropouts_max_coast_tuned``).
# 21 Dec, AMD fp32 machine (runs/s28/val_max.py): seeds 0-199 at miss 0 only (the rate of the issue's
# success goal), two processes of 100 seeds, grid threshold {0.5, 0.6, 0.7} x w_progress {2, 3} x w_hard
# {3, 6}, best success: 91.0% success, 6.5% collisions, 2.5% timeouts. The union looks more occupied,
# so the margin moved up: at threshold 0.5 (DROPOUTS_TUNED) it timed out 9% (84.5% success); at 0.7,
# past the 0.61 of contact distance, it collided 31-33%. On the test seeds: docs/navigation.md.
MAX_COAST_TUNED = MPCParams(threshold=0.6, w_progress=2.0, w_hard=3.0)  # discount 0.8, the candidates: as FORECAST_TUNED
# The tracks head (not the dropouts one) and the coasting tracker fused the same way at every step
# (``forecast_mpc_crowdmac_tracks_max_coast_tuned``): what forecast_every=3 with the tracker between
# fuses, without the forecast's age. 24 Dec, AVX512-BF16 AMD EPYC (bf16): agents.tune --episodes 200
# (seeds 0-199), one process per miss rate, grid threshold {0.5, 0.6} x w_progress {2, 3} x w_hard {3, 6}
# (the one the every-3-steps planner was tuned on), joined by best mean success: 89.5 / 60.5% success,
# 5.5 / 32.0% collisions at miss 0 / 0.3 (miss 0 alone picked TRACKS_TUNED's point, 91.0 / 56.0%; three
# points within 1.5 points of mean success). On the test seeds: docs/navigation.md.
TRACKS_MAX_COAST_TUNED = MPCParams(threshold=0.6, w_progress=2.0, w_hard=6.0)  # discount 0.8, the candidates: as FORECAST_TUNED

# The social-force rollout of the coasting tracks (``forecast_mpc_social_force_tuned``): the trackers'
# grid and rule (CV_TUNED above), 22 Dec, AMD fp32 machine: agents.tune --planner forecast_mpc_social_force
# --episodes 200 (seeds 0-199), threshold {0.42, 0.5, 0.6} x w_progress {1, 2, 3} x w_hard {3, 6}, one process
# per miss rate (0 and 0.3), best mean success: 91.0 / 66.0% success, 4.5 / 27.0% collisions at miss 0 / 0.3
# (the shared setting 88.5 / 59.5%; CV_TUNED's point 90.5 / 65.5%, one validation episode per rate behind).
# Threshold 0.6 turned arrivals into collisions (12.5-17% at miss 0); w_hard 6 at 0.42 into timeouts (10-11%).
# On the test seeds: docs/navigation.md.
SOCIAL_FORCE_TUNED = MPCParams(threshold=0.42, w_progress=3.0, w_hard=3.0)  # discount 0.8, the candidates: as FORECAST_TUNED
# The same with each person's desired velocity solved from the crowd model (``social_force_fit``,
# ``forecast_mpc_social_force_fit_tuned``): the same grid, rule and seeds, 22 Dec, AMD fp32 machine
# (runs/s30/tune_fit_*.jsonl), best mean success: 94.0 / 69.5% success, 2.5 / 24.5% collisions at miss
# 0 / 0.3 (the shared setting 91.0 / 66.5%; SOCIAL_FORCE_TUNED's point 92.0 / 64.0%; 0.5, 3, 6 was 0.25
# points of mean success behind, 95.0 / 68.0%). Threshold 0.6 turned arrivals into collisions (7-12.5% at
# miss 0); 0.42 gave 87.5-92.0% success there. On the test seeds: docs/navigation.md.
SOCIAL_FORCE_FIT_TUNED = MPCParams(w_progress=1.0, w_hard=3.0)  # threshold 0.5, discount 0.8, the candidates: as FORECAST_TUNED

# The online tracker (``forecast_mpc_constant_velocity_online_tuned``): the trackers' grid and rule (CV_TUNED
# above), 25 Dec, 2-core AMD EPYC: agents.tune --planner forecast_mpc_constant_velocity_online --episodes 200
# (seeds 0-199), threshold {0.42, 0.5, 0.6} x w_progress {1, 2, 3} x w_hard {3, 6}, one process per miss rate
# (runs/s40/tune_online_m*.jsonl), best mean success: 94.0 / 83.5% success, 4.0 / 14.5% collisions at miss 0 /
# 0.3 (the shared setting 91.5 / 79.5%; the next three points within 0.7 points of mean success). Threshold
# 0.6 turned arrivals into collisions (10.5-13.5% at miss 0, 26.5-31% at 0.3). On the test seeds:
# docs/navigation.md.
ONLINE_TUNED = MPCParams(w_progress=2.0, w_hard=3.0)  # threshold 0.5, discount 0.8, the candidates: as FORECAST_TUNED

# The online tracker's tracks moved by the fitted social force (``forecast_mpc_social_force_fit_online_tuned``):
# the trackers' grid and rule, 25 Dec, 2-core AMD EPYC: agents.tune --planner forecast_mpc_social_force_fit_online
# --episodes 200 (seeds 0-199), one process per miss rate (runs/s43/tune_sfo_m*.jsonl), best mean success: 98.0 /
# 89.0% success, 1.5 / 10.5% collisions at miss 0 / 0.3 (the shared setting 94.0 / 83.0%; ONLINE_TUNED's point
# 99.0 / 85.0%, 1.5 points of mean success behind). Threshold 0.6 turned arrivals into collisions (6.5-9% at
# miss 0, 16.5-21% at 0.3). Threshold 0.5, discount 0.8, the candidates: as FORECAST_TUNED. On the test seeds:
# docs/navigation.md.
SOCIAL_FORCE_FIT_ONLINE_TUNED = MPCParams(w_progress=3.0, w_hard=3.0)

# Planners whose name is not ``forecast_mpc_<forecaster>`` on FORECAST_TUNED: (params, forecaster).
NAMED_PLANNERS: dict[str, tuple[MPCParams, str | None]] = {
    "reactive": (REACTIVE_TUNED, None),
    "forecast_mpc": (FORECAST_TUNED, "crowdmac"),
    "forecast_mpc_calibrated": (replace(FORECAST_TUNED, lead_gain=CROWDMAC_LEAD_GAIN), "crowdmac"),  # per-lead-time margin
    "forecast_mpc_crowdmac_tracks_tuned": (TRACKS_TUNED, "crowdmac_tracks"),  # its own caution, not the shared one
    # the head fine-tuned on persistent dropouts too, with the tracks head's caution (not re-tuned for it)
    "forecast_mpc_crowdmac_tracks_dropouts_tuned": (TRACKS_TUNED, "crowdmac_tracks_dropouts"),
    "forecast_mpc_crowdmac_tracks_dropouts_retuned": (DROPOUTS_TUNED, "crowdmac_tracks_dropouts"),  # its own
    # that head and the coasting tracker, the larger forecast of the two in every cell, its own caution
    "forecast_mpc_crowdmac_tracks_dropouts_max_coast_tuned": (MAX_COAST_TUNED, "crowdmac_tracks_dropouts_max_coast"),
    # the tracks head and the coasting tracker fused so at every step, its own caution (not in the default run)
    "forecast_mpc_crowdmac_tracks_max_coast_tuned": (TRACKS_MAX_COAST_TUNED, "crowdmac_tracks_max_coast"),
    # the trackers with the same re-tuning, for a comparison with the line above on equal terms
    "forecast_mpc_constant_velocity_tuned": (CV_TUNED, "constant_velocity"),
    "forecast_mpc_constant_velocity_coast_tuned": (CV_TUNED, "constant_velocity_coast"),
    "forecast_mpc_social_force_tuned": (SOCIAL_FORCE_TUNED, "social_force"),  # the coasting tracks, social force
    "forecast_mpc_social_force_fit_tuned": (SOCIAL_FORCE_FIT_TUNED, "social_force_fit"),  # desired velocities solved
    "forecast_mpc_constant_velocity_online_tuned": (ONLINE_TUNED, "constant_velocity_online"),  # tracks kept frame to frame
    # the online tracker's tracks moved by the fitted social force, its own caution
    "forecast_mpc_social_force_fit_online_tuned": (SOCIAL_FORCE_FIT_ONLINE_TUNED, "social_force_fit_online"),
}


def make_planner(name: str) -> StraightPlanner | SamplingMPC:
    """``straight``, a :data:`NAMED_PLANNERS` entry (``reactive``, ``forecast_mpc`` = CrowdMAC,
    ``forecast_mpc_calibrated``, the ``*_tuned`` planners) or ``forecast_mpc_<forecaster>`` on
    ``FORECAST_TUNED``."""
    if name == "straight":
        return StraightPlanner()
    if name in NAMED_PLANNERS:
        params, forecaster = NAMED_PLANNERS[name]
        return SamplingMPC(params, forecaster=forecaster, name=name)
    if name.startswith("forecast_mpc_"):
        fc = name[len("forecast_mpc_"):]
        from crowdnav_env.forecasters import FORECASTERS

        if fc not in FORECASTERS:
            raise ValueError(f"unknown forecaster {fc!r} in planner {name!r}; valid: {sorted(FORECASTERS)}")
        return SamplingMPC(FORECAST_TUNED, forecaster=fc, name=name)
    raise ValueError(f"unknown planner {name!r}")


def with_params(planner: SamplingMPC, **changes) -> SamplingMPC:
    """A copy of ``planner`` with some :class:`MPCParams` changed (for tuning sweeps)."""
    return SamplingMPC(replace(planner.params, **changes), forecaster=planner.forecaster,
                       name=planner.name, v_max_mps=planner.v_max, grid=planner.grid)
