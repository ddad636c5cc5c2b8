"""The ``eth_ucy`` scenario's crowd: recorded pedestrians replayed as kinematic pymunk bodies.

Recordings (metres, 0.4 s per frame) are vendored in ``data/eth_ucy_m.npz`` (see the README for
credit). Each scene is centred on the arena; an episode starts at a random frame. Pedestrians enter
and leave as the recording says; a fixed pool of kinematic bodies is reused, idle ones parked far
outside the arena. Recorded people do not react to the robot: they are a recording.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources

import numpy as np
import pymunk
import pymunk.batch as pb

from .scenarios import PED_RADIUS_M
from .simulation import SUBSTEP_S, SUBSTEPS_PER_FRAME, arena_walls

REPLAY_SCENES = ("eth", "hotel", "univ", "zara1", "zara2")
_PARK_M = 1000.0


def load_recording(scene: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per frame: (pedestrian ids ``(N_t,)``, positions ``(N_t, 2)`` m), scene centred on the origin.

    A scene made of several recordings (univ) lists them one after the other; an episode never
    crosses from one to the next (see :func:`recording_parts`).
    """
    return [f for part in recording_parts(scene) for f in part]


@lru_cache(maxsize=None)
def recording_parts(scene: str) -> tuple[list[tuple[np.ndarray, np.ndarray]], ...]:
    """The scene's recordings, each a list of frames as in :func:`load_recording`."""
    if scene not in REPLAY_SCENES:
        raise ValueError(f"unknown replay scene {scene!r}; valid choices: {list(REPLAY_SCENES)}")
    path = resources.files("crowdnav_env") / "data" / "eth_ucy_m.npz"
    try:
        with resources.as_file(path) as p, np.load(p) as data:
            parts = [k[: -len("/xy")] for k in data.files if k.endswith("/xy") and k.startswith(scene)]
            parts_frames: list[list[tuple[np.ndarray, np.ndarray]]] = []
            all_xy = []
            for part in sorted(parts):
                f, ped, xy = data[f"{part}/frame"], data[f"{part}/ped"], data[f"{part}/xy"].astype(np.float64)
                if not (f.ndim == ped.ndim == 1 and xy.shape == (f.shape[0], 2)):
                    raise ValueError(f"{path}: arrays of {part!r} have inconsistent shapes")
                all_xy.append(xy)
                order = np.argsort(f, kind="stable")
                f, ped, xy = f[order], ped[order] + 100000 * len(parts_frames), xy[order]
                bounds = np.searchsorted(f, np.arange(f.max() + 2))
                parts_frames.append([(ped[bounds[t]:bounds[t + 1]], xy[bounds[t]:bounds[t + 1]])
                                     for t in range(f.max() + 1)])
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"cannot read the vendored ETH-UCY recording {path}: {exc}") from exc
    xy_all = np.vstack(all_xy)
    centre = 0.5 * (xy_all.min(axis=0) + xy_all.max(axis=0))
    return tuple([(ids, xy - centre) for ids, xy in part] for part in parts_frames)


class ReplayCrowd:
    """Same interface as :class:`~crowdnav_env.simulation.CrowdSimulation`, driven by a recording."""

    def __init__(self, scene: str, rng: np.random.Generator, min_frames: int,
                 substeps: int = SUBSTEPS_PER_FRAME, substep_s: float = SUBSTEP_S):
        parts = recording_parts(scene)
        lengths = np.array([len(p) for p in parts], dtype=float)
        self.frames = parts[int(rng.choice(len(parts), p=lengths / lengths.sum()))] if len(parts) > 1 else parts[0]
        if len(self.frames) < 2:
            raise ValueError(f"recording {scene!r} is too short")
        self.substeps = substeps
        self.substep_s = substep_s
        self.ped_radius_m = PED_RADIUS_M
        self.walls = arena_walls()
        self.n = max(len(ids) for ids, _ in self.frames)
        self.t = int(rng.integers(0, max(1, len(self.frames) - min_frames)))
        self.pos = np.full((self.n, 2), _PARK_M)
        self.active = np.zeros(self.n, dtype=bool)
        self._slot_of: dict[int, int] = {}
        self.space = pymunk.Space()
        self.bodies = []
        for _ in range(self.n):
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            self.space.add(body, pymunk.Circle(body, self.ped_radius_m))
            self.bodies.append(body)
        ids = pb.Buffer()
        pb.get_space_bodies(self.space, pb.BodyFields.BODY_ID, ids)
        native = np.frombuffer(ids.int_buf(), dtype=np.int64)
        slot_of_id = {b.id: i for i, b in enumerate(self.bodies)}
        self._perm = np.array([slot_of_id[int(b)] for b in native])  # native row -> slot
        self._fields = pb.BodyFields.POSITION | pb.BodyFields.VELOCITY
        self._set_arr = np.zeros(self.n * 4)
        self._set_buf = pb.Buffer()
        self._set_buf.set_float_buf(self._set_arr)
        self._get_buf = pb.Buffer()
        self._place(self.t)

    def _frame(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        if t < len(self.frames):
            return self.frames[t]
        return np.zeros(0, dtype=np.int64), np.zeros((0, 2))

    def _place(self, t: int) -> None:
        """Assign slots for frame ``t``'s pedestrians and put them where the recording says."""
        ids, xy = self._frame(t)
        present = set(int(i) for i in ids)
        for pid in [p for p in self._slot_of if p not in present]:
            del self._slot_of[pid]
        taken = set(self._slot_of.values())
        free = [s for s in range(self.n) if s not in taken]
        self.active[:] = False
        self.pos[:] = _PARK_M + 3.0 * np.arange(self.n)[:, None]
        for pid, p in zip(ids, xy):
            slot = self._slot_of.get(int(pid))
            if slot is None:
                slot = free.pop(0)
                self._slot_of[int(pid)] = slot
            self.active[slot] = True
            self.pos[slot] = p

    def step_frame(self, robot_path: np.ndarray | None = None) -> np.ndarray:
        ids_next, xy_next = self._frame(self.t + 1)
        target = self.pos.copy()
        for pid, p in zip(ids_next, xy_next):
            slot = self._slot_of.get(int(pid))
            if slot is not None:
                target[slot] = p
        frame_s = self.substeps * self.substep_s
        vel = np.where(self.active[:, None], (target - self.pos) / frame_s, 0.0)
        arr = self._set_arr.reshape(-1, 4)
        arr[:, 0:2] = self.pos[self._perm]
        arr[:, 2:4] = vel[self._perm]
        pb.set_space_bodies(self.space, self._fields, self._set_buf)
        out = np.empty((self.substeps, self.n, 2))
        for s in range(self.substeps):
            self.space.step(self.substep_s)
            self._get_buf.clear()
            pb.get_space_bodies(self.space, pb.BodyFields.POSITION, self._get_buf)
            out[s, self._perm] = np.frombuffer(self._get_buf.float_buf(), dtype=np.float64).reshape(-1, 2)
        self.t += 1
        active_before = self.active.copy()
        self._place(self.t)
        # people who leave after this frame are still where they were during it
        out[:, ~active_before] = _PARK_M
        return out
