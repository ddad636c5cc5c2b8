"""Map-only forecasting baselines that need no training (torch-free).

* :class:`FlowForecaster`: dense optical flow (OpenCV Farneback) between the last observed maps,
  the last map pushed forward along it frame after frame by forward splatting, which conserves mass
  (nothing is created or destroyed except what leaves the map).
* :class:`ConstantVelocityForecaster`: the trajectory route. Detections (given as points with
  :meth:`~ConstantVelocityForecaster.from_points`, or found as peaks of the maps when only maps are
  given) are linked into tracks backwards from the last frame, extrapolated at constant velocity
  and rasterised with the shared rasteriser. A person missed in the last frame is lost, exactly as
  a detection-based pipeline loses them. From maps alone, people closer than about 2 sigma (1.2 m)
  merge into one peak, which is why the point route is stronger; ``CrowdNav-v0`` therefore feeds
  it the detector's points (``env.detections()``) rather than the maps.
* :class:`CoastingCVForecaster` (``constant_velocity_coast``): the same tracks, but a person missed
  in the last frame(s) is not dropped: their track coasts at its last velocity for up to
  ``coast_frames`` frames, as a tracker's unmatched tracks do. Why: under missed detections most of
  the planner's collisions come from people who vanish (DESIGN §11), and a few frames of memory is
  the classical repair that a learned completion has to beat. (Run forward by the social force
  instead of in straight lines: :mod:`crowdnav_env.social_force_forecast`.)

All follow the :class:`~crowdnav_env.forecasters.Forecaster` protocol (maps in, maps out).
"""

from __future__ import annotations

import cv2
import numpy as np
from numba import njit

from .density import SIGMA_PX, rasterize_px
from .forecasters import T_OBS, T_PRED, check_past

_PEAK = 1.0 / (2 * np.pi * SIGMA_PX**2)  # one isolated person's peak density


def forward_splat(mass: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """Move each pixel's mass by ``flow`` ``(H, W, 2)`` (u, v in px), bilinearly; mass is conserved."""
    h, w = mass.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    u = uu + flow[..., 0]
    v = vv + flow[..., 1]
    u0, v0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    fu, fv = u - u0, v - v0
    out = np.zeros(h * w)
    m = mass.astype(np.float64)
    for du, dv, wgt in ((0, 0, (1 - fu) * (1 - fv)), (1, 0, fu * (1 - fv)), (0, 1, (1 - fu) * fv), (1, 1, fu * fv)):
        uc, vc = u0 + du, v0 + dv
        ok = (uc >= 0) & (uc < w) & (vc >= 0) & (vc < h) & (m > 0)
        np.add.at(out, vc[ok] * w + uc[ok], (m * wgt)[ok])
    return out.reshape(h, w).astype(np.float32)


@njit(cache=True)
def _has_point_within(query: np.ndarray, pts: np.ndarray, radius: float) -> np.ndarray:
    """For each query point ``(Q, 2)``, whether some point of ``pts`` ``(P, 2)`` is within ``radius``.

    Compiled: a map of noise has hundreds of peaks, and the tracker asks this for every velocity
    hypothesis (Q ~ 10^4-10^5), so a dense numpy distance matrix would take seconds."""
    r2 = radius * radius
    out = np.zeros(query.shape[0], dtype=np.bool_)
    for q in range(query.shape[0]):
        for j in range(pts.shape[0]):
            dx = query[q, 0] - pts[j, 0]
            dy = query[q, 1] - pts[j, 1]
            if dx * dx + dy * dy <= r2:
                out[q] = True
                break
    return out


def _pairwise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances ``(len(a), len(b))`` between two point sets ``(N, 2)``, ``(M, 2)``."""
    return np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])


class FlowForecaster:
    """Farneback flow between the last two maps (averaged with the pair before), extrapolated."""

    name = "flow"
    t_obs = T_OBS
    t_pred = T_PRED

    def __init__(self, pairs: int = 2):
        self.pairs = pairs

    @staticmethod
    def _to_u8(m: np.ndarray) -> np.ndarray:
        return np.clip(m / (1.2 * _PEAK) * 255.0, 0, 255).astype(np.uint8)

    def flow(self, maps: np.ndarray) -> np.ndarray:
        """Mean per-frame flow ``(H, W, 2)`` over the last ``pairs`` frame pairs of ``maps`` (T, H, W)."""
        flows = []
        for k in range(1, self.pairs + 1):
            a, b = self._to_u8(maps[-k - 1]), self._to_u8(maps[-k])
            flows.append(cv2.calcOpticalFlowFarneback(a, b, None, pyr_scale=0.5, levels=2, winsize=9,
                                                      iterations=3, poly_n=5, poly_sigma=1.1, flags=0))
        return np.mean(flows, axis=0)

    def __call__(self, past: np.ndarray) -> np.ndarray:
        past = check_past(past, self.t_obs)
        out = np.empty((past.shape[0], self.t_pred) + past.shape[2:], dtype=np.float32)
        for b in range(past.shape[0]):
            f = self.flow(past[b])
            cur = past[b, -1]
            for k in range(self.t_pred):
                cur = forward_splat(cur, f)
                out[b, k] = cur
        return out


def _log_parabola(m: np.ndarray, r: int, c: int, axis: int) -> float:
    """Sub-pixel offset of a peak along one axis; exact for a lone Gaussian (its log is a parabola)."""
    lo = (r, c - 1) if axis == 0 else (r - 1, c)
    hi = (r, c + 1) if axis == 0 else (r + 1, c)
    if min(lo) < 0 or hi[0] >= m.shape[0] or hi[1] >= m.shape[1] or m[lo] <= 0 or m[hi] <= 0:
        return 0.0
    a, b, d = np.log(m[lo]), np.log(m[r, c]), np.log(m[hi])
    denom = a - 2 * b + d
    return float(np.clip(0.5 * (a - d) / denom, -1.0, 1.0)) if denom < 0 else 0.0


def find_people(m: np.ndarray, min_peak_frac: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """Peaks of a density map: sub-pixel positions ``(K, 2)`` (u, v) and masses ``(K,)``.

    The mass of a peak is the map's mass in a 9x9 window, rounded to whole people (at least 1), so
    two people standing together count as two.
    """
    if m.max() <= 0:
        return np.zeros((0, 2)), np.zeros(0)
    dil = cv2.dilate(m, np.ones((3, 3), np.uint8))
    rows, cols = np.nonzero((m >= dil) & (m > min_peak_frac * _PEAK))
    order = np.argsort(-m[rows, cols], kind="stable")
    keep: list[tuple[int, int]] = []
    for r, c in zip(rows[order], cols[order]):  # one peak per plateau (a point on a pixel corner ties 4)
        if all(abs(r - kr) > 1 or abs(c - kc) > 1 for kr, kc in keep):
            keep.append((r, c))
    h, w = m.shape
    pts, mass = [], []
    for r, c in keep:
        pts.append((c + 0.5 + _log_parabola(m, r, c, 0), r + 0.5 + _log_parabola(m, r, c, 1)))
        R0, R1, C0, C1 = max(0, r - 4), min(h, r + 5), max(0, c - 4), min(w, c + 5)
        mass.append(max(1.0, np.round(m[R0:R1, C0:C1].sum() / 0.9)))
    return np.array(pts), np.array(mass)


class ConstantVelocityForecaster:
    """Peaks -> tracks (greedy nearest neighbour, backwards) -> constant velocity -> maps."""

    name = "constant_velocity"
    t_obs = T_OBS
    t_pred = T_PRED

    def __init__(self, gate_px: float = 5.0, track_frames: int = 4, max_gap: int = 2, support_px: float = 2.0):
        self.gate_px = gate_px
        self.track_frames = track_frames
        self.max_gap = max_gap
        self.support_px = support_px

    def velocities(self, frames: list[np.ndarray]) -> np.ndarray:
        """Velocity (px/frame) of each point of the last frame, from points ``(N_t, 2)`` per frame.

        For each point, every detection up to ``max_gap`` + 1 frames back within ``gate_px`` per
        frame is a velocity hypothesis; it is scored by how many of the older frames (up to
        ``track_frames`` + ``max_gap`` back) have a detection within ``support_px`` of where the
        hypothesis puts the person then. The best-supported hypothesis wins (ties: the shorter
        step, then the closer point), and the velocity is re-estimated from its oldest supporting
        detection. Why not nearest neighbour: with ~20 people in view, a person missed in the frame
        before is often "matched" to a neighbour, and a wrong velocity is worse than none. A point
        without any hypothesis stands still.
        """
        pos = np.asarray(frames[-1], dtype=np.float64).reshape(-1, 2)
        vel = np.zeros_like(pos)
        horizon = min(self.track_frames + self.max_gap, len(frames))
        older = [np.asarray(frames[-k], dtype=np.float64).reshape(-1, 2) for k in range(2, horizon + 1)]
        if not older or pos.shape[0] == 0:
            return vel
        # every hypothesis (last-frame point i, detection c of frame -k): velocity (p_i - c) / (k - 1)
        hi, hv, hk, hd = [], [], [], []
        for k in range(2, min(self.max_gap + 2, horizon) + 1):
            cand = older[k - 2]
            if cand.shape[0] == 0:
                continue
            d = _pairwise(pos, cand)  # (N, C)
            i_idx, c_idx = np.nonzero(d <= self.gate_px * (k - 1))
            hi.append(i_idx)
            hv.append((pos[i_idx] - cand[c_idx]) / (k - 1))
            hk.append(np.full(i_idx.size, k))
            hd.append(d[i_idx, c_idx])
        if not hi or sum(a.size for a in hi) == 0:
            return vel
        hi, hv, hk, hd = (np.concatenate(a) for a in (hi, hv, hk, hd))
        support = np.zeros(hi.size, dtype=np.int64)
        oldest = hk.copy()  # oldest supporting frame within track_frames, for the refit
        for kk in range(2, horizon + 1):
            pts = older[kk - 2]
            if pts.shape[0] == 0:
                continue
            hit = _has_point_within(pos[hi] - hv * (kk - 1), pts, float(self.support_px))  # (H,)
            support += hit
            if kk <= self.track_frames:
                oldest = np.where(hit & (kk > oldest), kk, oldest)
        order = np.lexsort((hd, hk, -support, hi))  # per point: most support, shorter step, closer
        first = order[np.r_[True, hi[order][1:] != hi[order][:-1]]]
        for h in first:  # refit on the longest baseline the chosen hypothesis explains
            p, v, ko = pos[hi[h]], hv[h], int(oldest[h])
            if ko > hk[h]:
                pts = older[ko - 2]
                q = pts[np.argmin(np.hypot(*(pts - (p - v * (ko - 1))).T))]
                v = (p - q) / (ko - 1)
            vel[hi[h]] = v
        return vel

    @property
    def span(self) -> int:
        """How many of the latest frames the tracks read."""
        return self.track_frames + self.max_gap

    def tracks(self, frames: list[np.ndarray], masses: list[np.ndarray] | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Current positions ``(N, 2)``, velocities ``(N, 2)`` (px/frame) and masses ``(N,)``:
        here the last frame's points (a person missed in it is lost)."""
        pos = np.asarray(frames[-1], dtype=np.float64).reshape(-1, 2)
        mass = np.ones(len(pos)) if masses is None else np.asarray(masses[-1], dtype=np.float64)
        return pos, self.velocities(frames), mass

    def from_points(self, frames: list[np.ndarray], height: int, width: int,
                    masses: list[np.ndarray] | None = None) -> np.ndarray:
        """Forecast ``(t_pred, H, W)`` from detections: points ``(N_t, 2)`` in pixel (u, v), per frame;
        ``masses``: optional per-frame masses of those points (default 1 each)."""
        return self.draw(frames, *self.tracks(frames, masses), height, width)

    def draw(self, frames: list[np.ndarray], pos: np.ndarray, vel: np.ndarray, wts: np.ndarray | None,
             height: int, width: int) -> np.ndarray:
        """The forecast maps ``(t_pred, H, W)`` of tracks ``pos`` (px), ``vel`` (px/frame) with masses
        ``wts`` (None: 1 each), moved on by :meth:`move`: how every tracker here turns tracks into maps,
        so that tracks from elsewhere (a benchmark's ground-truth tracks) are drawn the same way."""
        out = np.zeros((self.t_pred, height, width), dtype=np.float32)
        if pos.shape[0]:
            for k, p in enumerate(self.move(frames, pos, vel)):
                out[k] = rasterize_px(p, height, width, weights=wts)
        return out

    def move(self, frames: list[np.ndarray], pos: np.ndarray, vel: np.ndarray) -> list[np.ndarray]:
        """Where the tracks ``pos`` (px) with velocities ``vel`` (px/frame) are in each future
        frame: here in a straight line (the social-force forecaster overrides it)."""
        return [pos + (k + 1) * vel for k in range(self.t_pred)]

    def __call__(self, past: np.ndarray) -> np.ndarray:
        past = check_past(past, self.t_obs)
        b, _, h, w = past.shape
        out = np.empty((b, self.t_pred, h, w), dtype=np.float32)
        for i in range(b):
            found = [find_people(m) for m in past[i, -self.span:]]
            out[i] = self.from_points([p for p, _ in found], h, w, masses=[q for _, q in found])
        return out


class CoastingCVForecaster(ConstantVelocityForecaster):
    """Constant velocity that keeps a person missed in the last ``coast_frames`` frames.

    For m = 1..``coast_frames``, the points of the frame m steps back get their velocity from the
    frames before them (the parent's velocity hypotheses). Such a point becomes a coasting track,
    placed at ``pos + m * vel`` now, unless a detection in one of the m later frames lies within
    ``reseen_px`` of where the track would have been then: that person was seen again and is
    already represented by a more recent track. ``reseen_px`` is tighter than the linking gate
    because a 1-3 frame constant-velocity guess is good to ~0.1 m, while with ~20 people in view a
    1 m gate often finds somebody else and would drop the missed person.
    """

    name = "constant_velocity_coast"

    def __init__(self, gate_px: float = 5.0, track_frames: int = 4, max_gap: int = 2, support_px: float = 2.0,
                 coast_frames: int = 3, reseen_px: float = 2.0):
        super().__init__(gate_px, track_frames, max_gap, support_px)
        if coast_frames < 0 or not reseen_px > 0:
            raise ValueError(f"need coast_frames >= 0 and reseen_px > 0, got {coast_frames}, {reseen_px}")
        self.coast_frames, self.reseen_px = coast_frames, reseen_px

    @property
    def span(self) -> int:
        return self.track_frames + self.max_gap + self.coast_frames

    def tracks(self, frames: list[np.ndarray], masses: list[np.ndarray] | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The parent's tracks of the last frame plus the coasting ones (see the class docstring)."""
        frames = [np.asarray(f, dtype=np.float64).reshape(-1, 2) for f in frames]
        n_f = len(frames)
        p0, v0, w0 = super().tracks(frames, masses)
        pos, vel, wts = [p0], [v0], [w0]
        for m in range(1, min(self.coast_frames, n_f - 1) + 1):
            p, v = frames[-1 - m], self.velocities(frames[:n_f - m])
            if p.shape[0] == 0:
                continue
            seen_again = np.zeros(len(p), dtype=bool)
            for j in range(m):  # the m later frames: frame -1-j is m-j steps after frame -1-m
                if frames[-1 - j].shape[0]:
                    seen_again |= _has_point_within(p + (m - j) * v, frames[-1 - j], float(self.reseen_px))
            keep = ~seen_again
            pos.append(p[keep] + m * v[keep])
            vel.append(v[keep])
            wts.append((np.ones(len(p)) if masses is None else np.asarray(masses[-1 - m], np.float64))[keep])
        return np.concatenate(pos), np.concatenate(vel), np.concatenate(wts)
