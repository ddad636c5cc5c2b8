"""The social-force forecaster with each person's desired velocity inferred from their motion.

``social_force`` guesses where a person is going from their mean velocity over the observed frames.
But a person who gave way to someone moved off their course for a reason the model knows: the
social force. Solving the simulator's update for the one unknown left, each person's desired
velocity (preferred speed times the direction to the goal), gives it from three consecutive
detections and the people around the middle one:

    dv/dt = (w - v) / tau + F   =>   w = v + tau * (dv/dt - F)

with ``v`` and ``dv/dt`` finite differences of the detections (0.4 s apart) and ``F`` the
repulsion of the people detected in the middle frame. Averaged over every such triple in the
observed history. A track with no triple (a short or gappy track) falls back to the mean velocity.

What the inversion does not see ends up in ``w``: neighbours missed in the middle frame, walls, a
visible robot, pymunk's contacts and the speed cap. Each triple counts equally, so one wrong link
(the track jumping to somebody else) biases the mean; a median would resist it (not tried).

Measured (``benchmarks/experiments/social_force_error.py``: ``crossing``, no misses, 40 crowds,
4,274 person forecasts), mean position error on the tracker's tracks 1.6 / 3.2 / 4.8 s ahead:
0.13 / 0.29 / 0.50 m, against 0.24 / 0.56 / 0.91 m with the mean velocity (``social_force``) and
0.07 / 0.15 / 0.23 m from the true positions with each person's true goal and preferred speed;
the direction is 3.0 degrees off the true goal's on average (mean velocity: 6.9), the speed 0.024
m/s (0.111). Like ``social_force`` it knows the simulator's crowd model and its parameters
(``social_force.py``), though not the goals; on real crowds the inversion is only as good as the
model. Under misses fewer tracks have three detections in a row, and more fall back.
"""

from __future__ import annotations

import numpy as np

from .online_tracker import OnlineTrackerForecaster
from .scenarios import PED_RADIUS_M
from .simulation import FRAME_S, SUBSTEP_S
from .social_force import RELAXATION_TIME_S, social_force_velocities
from .social_force_forecast import SocialForceForecaster

_PROBE_SPEED_MPS = 100.0  # a preferred speed far above the speed cap's reach: the update is linear


def social_accelerations(pos_m: np.ndarray, heading_mps: np.ndarray) -> np.ndarray:
    """The social-force acceleration ``(N, 2)`` m/s^2 on each of ``pos_m`` ``(N, 2)`` from the others
    (no walls, robot invisible), each facing along ``heading_mps`` ``(N, 2)``, which also sets the
    anisotropy as in the simulator.

    Read off the simulator's own update (so the force law lives in one place): with a known
    desired velocity far above the speed cap's reach, ``new_v = v + dt * ((w - v) / tau + F)``
    gives ``F``."""
    pos = np.ascontiguousarray(pos_m, dtype=np.float64).reshape(-1, 2)
    vel = np.ascontiguousarray(heading_mps, dtype=np.float64).reshape(-1, 2)
    n = len(pos)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    unit = np.where(speed[:, None] > 1e-9, vel / np.maximum(speed, 1e-9)[:, None], np.array([1.0, 0.0]))
    new_vel = np.empty((n, 2))
    goal = pos + 1000.0 * unit  # m: far enough that the arrival slow-down (within 0.5 m) never applies
    social_force_velocities(pos, vel, goal, np.full(n, _PROBE_SPEED_MPS), np.ones(n, dtype=np.bool_),
                            np.zeros((0, 4)), PED_RADIUS_M, np.array([0.0, 0.0, -1.0]), SUBSTEP_S, new_vel)
    return (new_vel - vel) / SUBSTEP_S - (_PROBE_SPEED_MPS * unit - vel) / RELAXATION_TIME_S


class SocialForceFitForecaster(SocialForceForecaster):
    """``social_force`` with desired velocities from :meth:`inferred_desired` (module docstring)."""

    name = "social_force_fit"

    def inferred_desired(self, frames: list[np.ndarray], pos: np.ndarray, vel: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
        """Desired velocities ``(N, 2)`` px/frame of the tracks ``pos``/``vel`` and whether each has
        one ``(N,)``: the mean over the track's consecutive detection triples of the inverted update
        (module docstring); tracks without a triple get their mean velocity and False."""
        mean, found, pts, starts = self.follow_back(frames, pos, vel)
        res, n_frames = self.metres_per_px, len(starts) - 1
        total = np.zeros_like(mean)  # m/s, summed over triples
        count = np.zeros(len(mean))
        for k in range(1, n_frames - 1):
            ok = (found[:, k - 1] >= 0) & (found[:, k] >= 0) & (found[:, k + 1] >= 0)
            if not ok.any():
                continue
            before, mid, after = (pts[found[ok, j]] * res for j in (k - 1, k, k + 1))  # (M, 2) m
            v_in, v_out = (mid - before) / FRAME_S, (after - mid) / FRAME_S  # m/s over each interval
            v_mid = 0.5 * (v_in + v_out)
            crowd = pts[starts[k]:starts[k + 1]] * res  # everyone detected in frame k, m
            heading = np.zeros_like(crowd)  # facing of those not in a triple: unused
            heading[found[ok, k] - starts[k]] = v_mid  # two tracks on one point: the last one's
            force = social_accelerations(crowd, heading)[found[ok, k] - starts[k]]
            total[ok] += v_mid + RELAXATION_TIME_S * ((v_out - v_in) / FRAME_S - force)
            count[ok] += 1
        has = count > 0
        out = mean.copy()
        out[has] = total[has] / count[has, None] * (FRAME_S / res)  # px/frame
        return out, has

    def move(self, frames: list[np.ndarray], pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
        """The tracks' positions in each future frame ``(t_pred, N, 2)`` px: the social force from
        their current fit towards their inferred desired velocity, at its speed."""
        desired, inferred = self.inferred_desired(frames, pos, vel)
        return self.future_positions(pos, vel, desired, exact_speed=inferred)


class SocialForceFitOnlineForecaster(OnlineTrackerForecaster):
    """``social_force_fit`` run from the online tracker's tracks instead of the coasting tracker's.

    Why: the two gains come from different places. The online tracker (``constant_velocity_online``)
    finds who is where now, coasting the people missed in the last frames; the fitted social force
    moves them on better than a straight line once they are found (it knows the simulator's crowd
    model, not the goals). Each alone was measured against the other's weakness: the social force
    on the coasting tracker's tracks loses people under misses, the online tracker's straight lines
    walk people through each other. Together, with a caution tuned on validation seeds
    (``forecast_mpc_social_force_fit_online_tuned``), fewer collisions on the test seeds than the
    online tracker at miss 0 and at 30% misses, not at 50% or under dropouts (``docs/navigation.md``).

    The desired velocities are solved from each track's history found again by
    :meth:`SocialForceForecaster.follow_back` (``fit``'s ``link_px``, bridging up to the tracker's
    ``coast_frames`` missing frames in a row), not from the tracker's own assignments, which keep
    only the last ``velocity_frames`` detections of a track (solving them from its full assignments
    instead made no difference on validation seeds: docs/navigation.md).
    """

    name = "social_force_fit_online"

    def __init__(self, link_px: float = 2.0, **tracker) -> None:  # tracker: the parent's arguments
        super().__init__(**tracker)
        self.fit = SocialForceFitForecaster(link_px=link_px, coast_frames=self.coast_frames)

    def move(self, frames: list[np.ndarray], pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
        """The online tracks' positions in each future frame ``(t_pred, N, 2)`` px, by the fitted social force."""
        return self.fit.move(frames, pos, vel)
