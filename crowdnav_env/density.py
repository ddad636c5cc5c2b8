"""The one rasteriser: points -> crowd density maps.

Every map in the project (the env's observations, CrowdMAC's training clips, the benchmarks) comes
from here, so a model is trained on exactly the maps the env shows.

Conventions
-----------
* A map is ``(H, W)`` float32. Pixel ``(row r, col c)`` covers ``[c, c+1) x [r, r+1)`` in continuous
  pixel coordinates ``(u, v)`` (u = column, v = row, origin at the top-left corner), so its centre is
  ``(c + 0.5, r + 0.5)``.
* Each person is a Gaussian of ``sigma_px`` (default 3 px) renormalised to unit mass *over the map*,
  so a map's total mass equals the number of people inside it (people near the border are not
  partly lost, and the metric's mass balance is exact). People outside the map contribute nothing.
* Maps are summed, never clipped.
* World coordinates are metres with y up; :class:`WorldGrid` maps them to pixels (row grows as y
  falls), and back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .social_force import rasterize_kernel

MAP_SIZE_PX = 80  # CrowdMAC's map side
SIGMA_PX = 3.0  # CrowdMAC's ground-truth Gaussian


def rasterize_px(
    points_uv: np.ndarray,
    height: int = MAP_SIZE_PX,
    width: int | None = None,
    sigma_px: float = SIGMA_PX,
    weights: np.ndarray | None = None,
) -> np.ndarray:
    """Rasterise points given in continuous pixel coordinates ``(u, v)`` into one density map.

    Args:
        points_uv: ``(N, 2)`` array of ``(u=column, v=row)`` pixel coordinates.
        height, width: map size in pixels (``width`` defaults to ``height``).
        sigma_px: Gaussian standard deviation in pixels.
        weights: optional ``(N,)`` mass per point (default 1 each).

    Returns:
        ``(height, width)`` float32 map whose mass is the (weighted) number of points inside it.
    """
    width = height if width is None else width
    pts = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    if not np.all(np.isfinite(pts)):
        raise ValueError("rasterize_px: points contain NaN or infinite coordinates")
    inside = (pts[:, 0] >= 0) & (pts[:, 0] < width) & (pts[:, 1] >= 0) & (pts[:, 1] < height)
    pts = pts[inside]
    if pts.shape[0] == 0:
        return np.zeros((height, width), dtype=np.float32)
    mass = np.ones(pts.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)[inside]
    out = np.zeros((height, width), dtype=np.float64)
    rasterize_kernel(np.ascontiguousarray(pts), np.ascontiguousarray(mass), height, width, float(sigma_px), out)
    return out.astype(np.float32)


def rasterize_px_frames(
    frames_uv: Sequence[np.ndarray],
    height: int = MAP_SIZE_PX,
    width: int | None = None,
    sigma_px: float = SIGMA_PX,
) -> np.ndarray:
    """Rasterise a sequence of point sets (one per frame) into ``(T, height, width)`` float32."""
    width = height if width is None else width
    out = np.zeros((len(frames_uv), height, width), dtype=np.float32)
    for t, pts in enumerate(frames_uv):
        out[t] = rasterize_px(pts, height, width, sigma_px)
    return out


@dataclass(frozen=True)
class WorldGrid:
    """A square map over a square world region: the world <-> pixel transform.

    Defaults: a 16 m x 16 m arena centred on the origin at 80 px, i.e. 0.2 m/px, the scale of the
    ETH-UCY maps CrowdMAC was trained on (~0.19 m/px).
    """

    size_px: int = MAP_SIZE_PX
    extent_m: float = 16.0  # side of the mapped square
    center_x_m: float = 0.0
    center_y_m: float = 0.0
    sigma_px: float = SIGMA_PX

    @property
    def resolution_m(self) -> float:
        """Metres per pixel."""
        return self.extent_m / self.size_px

    def world_to_px(self, xy_m: np.ndarray) -> np.ndarray:
        """``(..., 2)`` world metres (x right, y up) -> ``(..., 2)`` pixel ``(u, v)``."""
        xy = np.asarray(xy_m, dtype=np.float64)
        half = 0.5 * self.extent_m
        u = (xy[..., 0] - (self.center_x_m - half)) / self.resolution_m
        v = ((self.center_y_m + half) - xy[..., 1]) / self.resolution_m
        return np.stack([u, v], axis=-1)

    def px_to_world(self, uv_px: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`world_to_px`."""
        uv = np.asarray(uv_px, dtype=np.float64)
        half = 0.5 * self.extent_m
        x = uv[..., 0] * self.resolution_m + (self.center_x_m - half)
        y = (self.center_y_m + half) - uv[..., 1] * self.resolution_m
        return np.stack([x, y], axis=-1)

    def rasterize(self, xy_m: np.ndarray) -> np.ndarray:
        """World points ``(N, 2)`` in metres -> ``(size_px, size_px)`` float32 density map."""
        return rasterize_px(self.world_to_px(np.asarray(xy_m).reshape(-1, 2)), self.size_px,
                            self.size_px, self.sigma_px)
