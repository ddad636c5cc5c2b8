"""A tracker run forward through the observed frames (``constant_velocity_online``).

Why: :class:`~crowdnav_env.baselines.CoastingCVForecaster` links each recent point backwards
to older detections by how many frames a velocity hypothesis explains, and re-finds the people
missed in the last frames the same way. Under 30% i.i.d. misses that leaves a gap: within
0.5 m of a true person 0.4 s ahead it finds 85% of the people, against 95% when nobody is missed
(``docs/navigation.md``), and it reports ~25 points per frame where ~20 people are in view, because a person
can be both re-seen and coasted. A detection pipeline instead keeps its tracks from frame to
frame: each track is predicted one frame on, the detections are assigned to the predictions
within a gate, unmatched tracks coast for a few frames, unmatched detections open new tracks.
Run over the 8 observed frames, that is the same classical pipeline and needs no state beyond
the window, so it stays a :class:`~crowdnav_env.forecasters.Forecaster` (maps or points in,
maps out) that a memo can remember.

Units: map pixels (0.2 m) and frames (0.4 s); a pedestrian at 1.2 m/s moves 2.4 px per frame.
"""

from __future__ import annotations

import numpy as np

from .baselines import ConstantVelocityForecaster


class OnlineTrackerForecaster(ConstantVelocityForecaster):
    """Forward tracks over the window, moved on at their last velocity (straight lines, like the
    parent's; the forecast maps are drawn by the parent's ``from_points`` / ``__call__``).

    Args:
        gate_px: how far (px) a detection may lie from a confirmed track's prediction one frame on;
            it widens by half for each further frame the track has been missed.
        new_gate_px: the same per frame for a track seen once (no velocity yet): about the farthest
            a brisk walker (2.2 m/s) moves in a frame.
        coast_frames: frames a confirmed track survives unseen (and is still reported).
        velocity_frames: the velocity is the displacement over the track's last this-many
            detections. 2 (the last two) found the most people ahead on validation seeds 0-9
            (``runs/s40/sweep.py``): people turn under the social force, so older detections mislead.

    A track seen once survives ``ONE_OFF_FRAMES`` missed frames, its gate growing by
    ``new_gate_px`` a frame; so a stray detection can pair with another person up to 2.7 m away
    three frames later and make a fast walker that is not there (seen in review, not measured).
    """

    ONE_OFF_FRAMES = 2  # missed frames a track seen once survives (the recall above was measured with 2)

    name = "constant_velocity_online"

    def __init__(self, gate_px: float = 2.5, new_gate_px: float = 4.5, coast_frames: int = 3,
                 velocity_frames: int = 2) -> None:
        super().__init__()
        for name, value, ok, want in (("gate_px", gate_px, gate_px > 0, "> 0 px"),
                                      ("new_gate_px", new_gate_px, new_gate_px > 0, "> 0 px"),
                                      ("coast_frames", coast_frames, coast_frames >= 0, "an integer >= 0"),
                                      ("velocity_frames", velocity_frames, velocity_frames >= 2, "an integer >= 2")):
            if not ok:
                raise ValueError(f"{name}={value!r} is out of range; valid: {want}")
        self.gate_px, self.new_gate_px = float(gate_px), float(new_gate_px)
        self.coast_frames, self.velocity_frames = int(coast_frames), int(velocity_frames)

    @property
    def span(self) -> int:
        return self.t_obs  # every observed frame

    def tracks(self, frames: list[np.ndarray], masses: list[np.ndarray] | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions now ``(K, 2)`` (px), velocities ``(K, 2)`` (px/frame) and masses ``(K,)`` of the
        tracks alive after the last frame: confirmed ones (seen twice or more) seen in the last
        ``coast_frames`` + 1 frames, and tracks seen once if that was in the last frame (standing still)."""
        frames = [np.asarray(f, dtype=np.float64).reshape(-1, 2) for f in frames]
        if masses is None:
            masses = [np.ones(len(f)) for f in frames]
        if len(masses) != len(frames):
            raise ValueError(f"masses for {len(masses)} frames, points for {len(frames)}")
        pos, vel, wts = np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
        missed = np.zeros(0, dtype=np.int64)  # frames since the track was last seen
        confirmed = np.zeros(0, dtype=bool)  # seen twice or more
        seen: list[list[tuple[int, np.ndarray]]] = []  # per track: its last detections (frame, px)
        for t, (det, det_w) in enumerate(zip(frames, masses, strict=True)):
            pos, missed = pos + vel, missed + 1  # predicted one frame on
            taken = np.zeros(len(det), dtype=bool)
            if len(pos) and len(det):
                dist = np.hypot(pos[:, None, 0] - det[None, :, 0], pos[:, None, 1] - det[None, :, 1])  # (K, M)
                gate = np.where(confirmed, self.gate_px * (1 + 0.5 * (missed - 1)), self.new_gate_px * missed)
                score = dist / gate[:, None]
                ti, di = np.nonzero(score <= 1.0)
                # greedy assignment: confirmed tracks first (a known velocity is the better claim), then closest
                busy = np.zeros(len(pos), dtype=bool)
                for o in np.lexsort((score[ti, di], ~confirmed[ti])):  # the order is fixed before any update
                    a, b = ti[o], di[o]
                    if busy[a] or taken[b]:
                        continue
                    busy[a] = taken[b] = True
                    seen[a] = (seen[a] + [(t, det[b])])[-self.velocity_frames:]
                    t0, p0 = seen[a][0]
                    vel[a] = (det[b] - p0) / (t - t0)
                    pos[a], missed[a], wts[a] = det[b], 0, det_w[b]
                confirmed = confirmed | busy  # a matched track has been seen twice
            alive = missed <= np.where(confirmed, self.coast_frames, self.ONE_OFF_FRAMES)
            pos, vel, wts, missed, confirmed = pos[alive], vel[alive], wts[alive], missed[alive], confirmed[alive]
            seen = [s for s, a in zip(seen, alive) if a]
            new = det[~taken]
            pos = np.concatenate([pos, new])
            vel = np.concatenate([vel, np.zeros_like(new)])
            wts = np.concatenate([wts, np.asarray(det_w, dtype=np.float64)[~taken]])
            missed = np.concatenate([missed, np.zeros(len(new), dtype=np.int64)])
            confirmed = np.concatenate([confirmed, np.zeros(len(new), dtype=bool)])
            seen += [[(t, p)] for p in new]
        report = confirmed | (missed == 0)
        return pos[report], vel[report], wts[report]
