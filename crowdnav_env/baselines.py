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

Both follow the :class:`~crowdnav_env.forecasters.Forecaster` protocol (maps in, maps out).
"""

from __future__ import annotations

import cv2
import numpy as np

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

    def __init__(self, gate_px: float = 5.0, track_frames: int = 4, max_gap: int = 2):
        self.gate_px = gate_px
        self.track_frames = track_frames
        self.max_gap = max_gap

    def velocities(self, frames: list[np.ndarray]) -> np.ndarray:
        """Velocity (px/frame) of each point of the last frame, from points ``(N_t, 2)`` per frame.

        Tracks are grown backwards from the last frame by greedy nearest neighbour within
        ``gate_px`` per frame of the constant-velocity guess; a track may bridge up to
        ``max_gap`` frames in which its person was missed. A point without a match stands still.
        """
        pos = np.asarray(frames[-1], dtype=np.float64).reshape(-1, 2)
        vel = np.zeros_like(pos)
        last_age = np.ones(len(pos))  # frames back to each track's oldest matched point (1 = the last frame)
        horizon = min(self.track_frames + self.max_gap, len(frames))
        for k in range(2, horizon + 1):
            cand = np.asarray(frames[-k], dtype=np.float64).reshape(-1, 2)
            if cand.shape[0] == 0:
                continue
            used = np.zeros(cand.shape[0], dtype=bool)
            for i in range(len(pos)):
                gap = k - last_age[i]
                if gap > self.max_gap + 1 or last_age[i] >= self.track_frames:
                    continue
                d = np.hypot(*(cand - (pos[i] - vel[i] * (k - 1))).T)  # constant-velocity guess
                d[used] = np.inf
                j = int(np.argmin(d))
                if d[j] <= self.gate_px * gap:
                    used[j] = True
                    last_age[i] = k
                    vel[i] = (pos[i] - cand[j]) / (k - 1)
        return vel

    def from_points(self, frames: list[np.ndarray], height: int, width: int,
                    masses: np.ndarray | None = None) -> np.ndarray:
        """Forecast ``(t_pred, H, W)`` from detections: points ``(N_t, 2)`` in pixel (u, v), per frame."""
        pos = np.asarray(frames[-1], dtype=np.float64).reshape(-1, 2)
        vel = self.velocities(frames)
        out = np.zeros((self.t_pred, height, width), dtype=np.float32)
        if pos.shape[0]:
            for k in range(self.t_pred):
                out[k] = rasterize_px(pos + (k + 1) * vel, height, width, weights=masses)
        return out

    def __call__(self, past: np.ndarray) -> np.ndarray:
        past = check_past(past, self.t_obs)
        b, _, h, w = past.shape
        out = np.empty((b, self.t_pred, h, w), dtype=np.float32)
        for i in range(b):
            found = [find_people(m) for m in past[i, -(self.track_frames + self.max_gap):]]
            out[i] = self.from_points([p for p, _ in found], h, w, masses=found[-1][1])
        return out
