"""The detection model: what an imperfect detector reports of the true crowd each frame.

The robot never sees true positions; it sees detections, rasterised into density maps. Knobs
(DESIGN §4), all drawn from the generator the env derives from its ``np_random``:

* ``miss_rate`` in [0, 1] and ``miss_mode``:
    - ``iid``: each person is missed independently in each frame with probability ``miss_rate``
      (the CrowdMAC paper's synthetic miss-detection);
    - ``track``: persistent dropouts, like a tracker losing someone. Each person's visibility is a
      two-state Markov chain with mean dropout length ``track_mean_dropout_frames``, whose
      stationary missed fraction is ``miss_rate``;
    - ``occlusion``: people hidden behind nearer people, seen from the camera (the robot), are
      missed; on top of that the remaining people are missed i.i.d. at ``miss_rate``, so
      ``miss_rate=0`` still loses the occluded (the physical effect this mode exists to show).
* ``position_noise`` (m): Gaussian noise on every detection;
* ``false_positive_rate``: mean number (Poisson) of spurious detections per frame, uniform over
  the arena.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MISS_MODES = ("iid", "track", "occlusion")


@dataclass
class DetectionConfig:
    miss_rate: float = 0.0  # probability a person is missed in a frame, [0, 1]
    miss_mode: str = "iid"  # one of MISS_MODES
    position_noise: float = 0.0  # std of detection noise, m
    false_positive_rate: float = 0.0  # mean spurious detections per frame
    track_mean_dropout_frames: float = 5.0  # mean length of a `track` dropout, frames (2 s)
    occluder_radius_m: float = 0.3  # body half-width that blocks the line of sight

    def validate(self) -> "DetectionConfig":
        checks = [
            ("miss_rate", self.miss_rate, 0.0, 1.0),
            ("position_noise", self.position_noise, 0.0, 5.0),
            ("false_positive_rate", self.false_positive_rate, 0.0, 1000.0),
            ("track_mean_dropout_frames", self.track_mean_dropout_frames, 1.0, 1e6),
        ]
        for name, value, lo, hi in checks:
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                    or not np.isfinite(value) \
                    or not lo <= value <= hi:
                raise ValueError(f"{name}={value!r} is out of range; valid: a number in [{lo}, {hi}]")
        if self.miss_mode not in MISS_MODES:
            raise ValueError(f"unknown miss_mode {self.miss_mode!r}; valid choices: {list(MISS_MODES)}")
        return self


def track_transition(miss_rate: float, mean_dropout_frames: float) -> tuple[float, float]:
    """(P(seen -> missed), P(missed -> seen)) per frame of the ``track`` chain: dropouts last
    ``mean_dropout_frames`` on average and the stationary missed fraction is ``miss_rate`` (< 1)."""
    p_recover = 1.0 / mean_dropout_frames
    return min(1.0, miss_rate * p_recover / (1.0 - miss_rate)), p_recover


def track_step(missing: np.ndarray, miss_rate: float, mean_dropout_frames: float,
               rng: np.random.Generator) -> np.ndarray:
    """One frame of the ``track`` chain: who is missed now, given who was (bool ``(N,)``). One
    uniform draw per person (none at ``miss_rate`` >= 1, where everyone stays missed). The env's
    detector and ``crowdmac.data.drop_track`` both step with this, so they draw alike."""
    if miss_rate >= 1.0:
        return np.ones_like(missing, dtype=bool)
    p_lose, p_recover = track_transition(miss_rate, mean_dropout_frames)
    u = rng.random(len(missing))
    return np.where(missing, u >= p_recover, u < p_lose)


@dataclass
class Detections:
    """One frame's detector output."""

    positions_m: np.ndarray  # (M, 2) detected positions, noisy, including false positives
    detected: np.ndarray  # (N,) bool, per true pedestrian
    num_false_positives: int = 0


@dataclass
class DetectionModel:
    config: DetectionConfig
    rng: np.random.Generator
    arena_half_m: float = 8.0
    _missing: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def reset(self, num_pedestrians: int) -> None:
        """Draw the initial per-person dropout state (``track``) from the stationary distribution."""
        self._missing = self.rng.random(num_pedestrians) < self.config.miss_rate

    def _track_step(self, n: int) -> np.ndarray:
        if self._missing.shape[0] != n:
            self.reset(n)
        self._missing = track_step(self._missing, self.config.miss_rate, self.config.track_mean_dropout_frames,
                                   self.rng)
        return self._missing.copy()

    def _occluded(self, pos: np.ndarray, camera: np.ndarray, present: np.ndarray) -> np.ndarray:
        rel = pos - camera
        dist = np.hypot(rel[:, 0], rel[:, 1])
        ang = np.arctan2(rel[:, 1], rel[:, 0])
        half_width = np.arcsin(np.clip(self.config.occluder_radius_m / np.maximum(dist, 1e-6), 0, 1))
        dang = np.abs((ang[None, :] - ang[:, None] + np.pi) % (2 * np.pi) - np.pi)  # (occluder, target)
        blocks = (dang < half_width[:, None]) & (dist[:, None] < dist[None, :]) & present[:, None]
        np.fill_diagonal(blocks, False)
        return blocks.any(axis=0)

    def detect(self, true_pos: np.ndarray, present: np.ndarray, camera_m: np.ndarray) -> Detections:
        """Detections of the pedestrians at ``true_pos`` ``(N, 2)``; ``present`` masks who exists."""
        cfg = self.config
        n = true_pos.shape[0]
        if cfg.miss_mode == "track":
            missed = self._track_step(n)
        else:
            missed = self.rng.random(n) < cfg.miss_rate if cfg.miss_rate > 0 else np.zeros(n, dtype=bool)
            if cfg.miss_mode == "occlusion" and n > 1:
                missed |= self._occluded(true_pos, camera_m, present)
        detected = present & ~missed
        pts = true_pos[detected]
        if cfg.position_noise > 0:
            pts = pts + self.rng.normal(0.0, cfg.position_noise, pts.shape)
        n_fp = 0
        if cfg.false_positive_rate > 0:
            n_fp = int(self.rng.poisson(cfg.false_positive_rate))
            if n_fp:
                fp = self.rng.uniform(-self.arena_half_m, self.arena_half_m, (n_fp, 2))
                pts = np.vstack([pts, fp])
        return Detections(positions_m=pts, detected=detected, num_false_positives=n_fp)
