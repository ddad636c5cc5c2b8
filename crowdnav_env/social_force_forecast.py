"""The social-force forecaster (``social_force``): the coasting tracks run forward by the crowd model.

Each tracked person walks on towards where they were going, at the speed they want, and gives way
to the others as the simulated pedestrians do (``social_force.rollout_positions``). Why: with every
person detected, what constant velocity still gets wrong is people avoiding each other and then
returning to their course. The crowd model here is the simulator's own (``social_force.py``), so
on CrowdNav-v0 its gain over constant velocity shows what modelling the interactions is worth when
the model is right (each person's goal is still unknown to it, and a learned forecaster could learn
a scene's goals). On real crowds the same model is only an approximation. It reads the detector's
points like the trackers in :mod:`crowdnav_env.baselines`, whose tracks it starts from.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .baselines import CoastingCVForecaster
from .density import WorldGrid
from .scenarios import PED_RADIUS_M
from .simulation import FRAME_S, SUBSTEP_S, SUBSTEPS_PER_FRAME
from .social_force import rollout_positions


@njit(cache=True)
def _follow_back(pos: np.ndarray, pts: np.ndarray, starts: np.ndarray, link_px: float, max_missing: int,
                 vel: np.ndarray, found: np.ndarray) -> None:
    """:meth:`SocialForceForecaster.follow_back` compiled (a Python loop over tracks and frames
    doubled the forecaster's time): ``pts`` holds every frame's points, oldest frame first, frame k
    at ``starts[k]:starts[k + 1]``; ``vel`` ``(N, 2)`` comes in as the tracks' velocities and leaves
    as their mean velocities; ``found`` ``(N, frames)``, all -1 on entry, gets the index into ``pts``
    of each track's point in each frame (the last frame's: a point exactly at the track)."""
    n_frames = starts.shape[0] - 1
    for i in range(pos.shape[0]):
        cx, cy = pos[i, 0], pos[i, 1]
        for j in range(starts[n_frames - 1], starts[n_frames]):
            if pts[j, 0] == cx and pts[j, 1] == cy:
                found[i, n_frames - 1] = j
                break
        vx, vy = vel[i, 0], vel[i, 1]
        gap = 0
        oldest = -1
        ox, oy = 0.0, 0.0
        for back in range(1, n_frames):
            gap += 1
            k = n_frames - 1 - back
            px, py = cx - gap * vx, cy - gap * vy
            best, best_d = -1, np.inf
            for j in range(starts[k], starts[k + 1]):
                d = np.sqrt((pts[j, 0] - px) ** 2 + (pts[j, 1] - py) ** 2)
                if d < best_d:
                    best, best_d = j, d
            if best >= 0 and best_d <= link_px:
                found[i, k] = best
                vx, vy = (cx - pts[best, 0]) / gap, (cy - pts[best, 1]) / gap
                cx, cy = pts[best, 0], pts[best, 1]
                gap, oldest, ox, oy = 0, back, cx, cy
                continue
            if gap > max_missing:
                break
        if oldest > 0:
            vel[i, 0] = (pos[i, 0] - ox) / oldest
            vel[i, 1] = (pos[i, 1] - oy) / oldest


class SocialForceForecaster(CoastingCVForecaster):
    """The coasting tracks moved by the social force (module docstring), then rasterised.

    Each track starts at its constant-velocity fit. Where it is heading, and how fast it wants to
    walk, come from its whole observed history instead (:meth:`desired_velocities`): people turn
    aside and slow down for each other, then return to their course, so their velocity of the last
    1.6 s is a poor guess of where they are going. The goal is far ahead along the mean velocity;
    the preferred speed is the larger of the mean and the current speed, capped at
    ``max_speed_mps`` (the simulator's largest). A track whose mean speed is below ``still_mps``
    gets no goal and a preferred speed of 0, so the speed cap (1.3 x preferred) stops it within a
    substep and nobody can push it: it stands, as a track without velocity does in constant
    velocity (also a track that moves now but whose mean over its history is that slow). Walls are not known here:
    in the open scenarios people meet the arena's edge only where they leave the map, but in
    ``corridor`` and ``bottleneck`` the forecast walks them through the interior walls. The robot is
    invisible to the forecast's crowd, as it is to the simulated one by default (``robot_visible``
    False). Pixels become metres at ``metres_per_px`` (the env's grid); the map's v axis points
    down, a reflection the force law does not notice.

    Measured (``benchmarks/experiments/social_force_error.py``: ``crossing``, no misses, people
    in view for all 8 frames and not respawning in the next 12; 40 crowds, 4,274 person forecasts):
    mean position error 3.2 s ahead 0.78 m for constant velocity on the same tracks, 0.56 m for
    this forecaster. From the true positions: 0.66 m for constant velocity, 0.59 m for the social
    force heading where the person heads now, 0.46 m heading along their 8-frame mean velocity,
    and 0.15 m given each person's true goal and preferred speed: the unknown goal is
    most of what remains.
    """

    name = "social_force"

    def __init__(self, metres_per_px: float = WorldGrid().resolution_m, max_speed_mps: float = 1.8,
                 still_mps: float = 0.05, link_px: float = 2.0, **tracker):  # tracker: CoastingCVForecaster's
        super().__init__(**tracker)
        for name, value, ok in (("metres_per_px", metres_per_px, metres_per_px > 0),
                                ("max_speed_mps", max_speed_mps, max_speed_mps > 0),
                                ("still_mps", still_mps, still_mps >= 0), ("link_px", link_px, link_px > 0)):
            if not ok:
                raise ValueError(f"SocialForceForecaster: {name} must be {'>= 0' if name == 'still_mps' else '> 0'}, "
                                 f"got {value!r}")
        self.metres_per_px, self.max_speed_mps, self.still_mps = metres_per_px, max_speed_mps, still_mps
        self.link_px = link_px

    def desired_velocities(self, frames: list[np.ndarray], pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
        """Mean velocity (px/frame) of each track ``pos``/``vel`` (now) over its observed history.

        Each track is followed back frame by frame (:meth:`follow_back`). The mean velocity is the
        displacement from the oldest point found to now over the frames between; a track with no
        older point keeps ``vel``."""
        return self.follow_back(frames, pos, vel)[0]

    def follow_back(self, frames: list[np.ndarray], pos: np.ndarray, vel: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each track's observed history: mean velocities ``(N, 2)`` px/frame, the index of its point
        in each frame ``(N, frames)`` (-1: none), and every frame's points ``(P, 2)`` with the start
        of each frame's run in them ``(frames + 1,)``. In the last frame a track has a point only if
        it sits exactly on one (a coasting track's position now is a prediction, not a detection).

        Where a track's velocity puts it one frame earlier (at first its fit, then the last step
        between two points found), the nearest detection within ``link_px`` continues it; up to
        ``coast_frames`` frames in a row may be missing (a coasting track starts with such a gap),
        bridged with that last step, so a person missed right after turning can be lost there."""
        pts = [np.asarray(f, dtype=np.float64).reshape(-1, 2) for f in frames]
        starts = np.cumsum([0] + [len(p) for p in pts]).astype(np.int64)  # frame k's points: starts[k]:starts[k+1]
        mean = np.array(vel, dtype=np.float64, copy=True).reshape(-1, 2)
        found = np.full((len(mean), len(pts)), -1, dtype=np.int64)
        all_pts = np.concatenate(pts)
        _follow_back(np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 2), all_pts, starts,
                     float(self.link_px), int(self.coast_frames), mean, found)
        return mean, found, all_pts, starts

    def future_positions(self, pos_px: np.ndarray, vel_px: np.ndarray, desired_px: np.ndarray | None = None,
                         exact_speed: np.ndarray | bool = False) -> np.ndarray:
        """Tracks now (px, px/frame) and their desired velocities (px/frame; default ``vel_px``) ->
        their positions ``(t_pred, N, 2)`` in px, one per future frame. The preferred speed is the
        desired one where ``exact_speed`` (bool, or ``(N,)`` bools) holds, else the larger of the
        desired and the current speed (the class docstring); both capped at ``max_speed_mps``."""
        res = self.metres_per_px
        pos = np.ascontiguousarray(pos_px, dtype=np.float64) * res  # (N, 2) m
        vel = np.ascontiguousarray(vel_px, dtype=np.float64) * (res / FRAME_S)  # (N, 2) m/s
        want = vel if desired_px is None else np.asarray(desired_px, dtype=np.float64) * (res / FRAME_S)
        speed_now, speed_want = np.hypot(vel[:, 0], vel[:, 1]), np.hypot(want[:, 0], want[:, 1])  # (N,)
        moving = speed_want > self.still_mps
        heading = np.where(moving[:, None], want / np.maximum(speed_want, 1e-9)[:, None], 0.0)
        goal = pos + 100.0 * heading  # far ahead: nobody arrives within the horizon
        speed = np.where(exact_speed, speed_want, np.maximum(speed_want, speed_now))
        v_pref = np.where(moving, np.minimum(speed, self.max_speed_mps), 0.0)
        out = np.empty((self.t_pred, pos.shape[0], 2))
        rollout_positions(pos, vel, goal, v_pref, np.zeros((0, 4)), PED_RADIUS_M, SUBSTEP_S, SUBSTEPS_PER_FRAME, out)
        return out / res

    def move(self, frames: list[np.ndarray], pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
        """The tracks' positions in each future frame ``(t_pred, N, 2)`` px: the social force from
        their current fit, heading along their mean velocity (``from_points`` rasterises them)."""
        return self.future_positions(pos, vel, self.desired_velocities(frames, pos, vel))
