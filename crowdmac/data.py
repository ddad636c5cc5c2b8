"""Clips of crowd density maps for CrowdMAC: vendored ETH-UCY (pixel coordinates) and simulated
CrowdNav-v0 scenarios, all rasterised by the one shared rasteriser (``crowdnav_env.density``).

ETH-UCY protocol (DESIGN §8): map coords = pixel * 80 / max(H, W), origin top-left; windows of 20
consecutive frames (frame step 10 = 2.5 fps), stride 1, every frame with >= 1 person;
leave-one-scene-out splits ``S/train`` (fit), ``S/val`` (selection), ``S/test`` (all windows).

The data ships inside the package (``crowdmac/data/eth_ucy_px.npz`` + ``.json``), deduplicated by
content (the 74 split files are 22 distinct files). ``python -m crowdmac.data --vendor SRC`` rebuilds
it from ``../shared/data/eth_ucy_px``; product code never reads ``../shared`` at run time.

Augmentation (rotation, scaling, flips) acts on trajectories *before* rasterising, as in the paper,
so the Gaussians stay round and mass-exact. Optional iid miss-detection drops observed points from
the model's input only (the target stays clean).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from crowdnav_env.density import MAP_SIZE_PX, WorldGrid, rasterize_px

DATA_DIR = Path(__file__).resolve().parent / "data"
NPZ_PATH = DATA_DIR / "eth_ucy_px.npz"
JSON_PATH = DATA_DIR / "eth_ucy_px.json"
SCENES = ("eth", "hotel", "univ", "zara1", "zara2")
SPLITS = ("train", "val", "test")
FRAME_STEP = 10
T_OBS, T_PRED, T_TOTAL = 8, 12, 20
ATTRIBUTION = ("ETH (Pellegrini et al., ICCV 2009) and UCY (Lerner et al., Eurographics 2007) "
               "pedestrian datasets, pixel coordinates and splits as used by the CrowdMAC public code.")

# Source-file stem (without _train/_val) -> key in image_sizes_hw.json
_SIZE_KEY = {"biwi_eth": "eth", "biwi_hotel": "hotel", "crowds_zara01": "zara01",
             "crowds_zara02": "zara02", "crowds_zara03": "zara03", "students001": "students001",
             "students003": "students003", "uni_examples": "uni_examples"}


def size_key(filename: str) -> str:
    """'crowds_zara01_train.csv' -> 'zara01' (the image whose size sets the pixel->map scale)."""
    stem = Path(filename).stem
    for suffix in ("_train", "_val"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
    if stem not in _SIZE_KEY:
        raise ValueError(f"{filename}: unknown ETH-UCY source file (no image size)")
    return _SIZE_KEY[stem]


def read_trajectory_csv(path: str | Path) -> np.ndarray:
    """Parse a ``frame,ped_id,x_px,y_px`` file (header optional) -> (N, 4) float64.

    Raises ValueError naming the file and 1-based line of the first malformed row, because a silent
    skip would change window counts and so every reported number.
    """
    path = Path(path)
    rows: list[list[float]] = []
    with open(path, "r", encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, start=1):
            s = line.strip()
            if not s:
                continue
            parts = [p.strip() for p in s.replace("\t", ",").split(",")]
            if lineno == 1 and parts[0].lower() == "frame":
                continue
            if len(parts) != 4:
                raise ValueError(f"{path}: line {lineno}: expected 4 fields, got {len(parts)}: {s!r}")
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                raise ValueError(f"{path}: line {lineno}: non-numeric field in {s!r}") from None
            if not all(math.isfinite(v) for v in vals):
                raise ValueError(f"{path}: line {lineno}: non-finite value in {s!r}")
            rows.append(vals)
    if not rows:
        raise ValueError(f"{path}: no data rows")
    return np.asarray(rows, dtype=np.float64)


def vendor(src: str | Path, npz_path: Path = NPZ_PATH, json_path: Path = JSON_PATH) -> None:
    """Copy ETH-UCY pixel data from ``src`` into the package, deduplicated by content hash."""
    src = Path(src)
    sizes = json.loads((src / "image_sizes_hw.json").read_text())
    arrays: dict[str, np.ndarray] = {}
    index: list[dict[str, str]] = []
    by_hash: dict[str, str] = {}
    for scene in SCENES:
        for split in SPLITS:
            for f in sorted((src / scene / split).glob("*.csv")):
                digest = hashlib.sha1(f.read_bytes()).hexdigest()
                if digest not in by_hash:
                    by_hash[digest] = f"f{len(by_hash)}"
                    arrays[by_hash[digest]] = read_trajectory_csv(f).astype(np.float32)
                index.append({"scene": scene, "split": split, "file": f.name, "key": by_hash[digest]})
    npz_path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(npz_path, **arrays)
    json_path.write_text(json.dumps({"attribution": ATTRIBUTION, "image_sizes_hw": sizes,
                                     "index": index}, indent=1))


@lru_cache(maxsize=1)
def _vendored() -> tuple[dict[str, np.ndarray], dict]:
    """The vendored arrays and index, loaded once."""
    if not NPZ_PATH.exists() or not JSON_PATH.exists():
        raise FileNotFoundError(f"vendored ETH-UCY data missing ({NPZ_PATH}); run "
                                "`python -m crowdmac.data --vendor ../shared/data/eth_ucy_px`")
    with np.load(NPZ_PATH) as z:
        arrays = {k: z[k] for k in z.files}
    return arrays, json.loads(JSON_PATH.read_text())


# A sequence is a list of per-frame (N_t, 2) arrays of map-pixel (u, v) points, one per 0.4 s frame.
FrameSeq = list[np.ndarray]


def rows_to_sequence(rows: np.ndarray, height_px: int, width_px: int,
                     frame_step: int = FRAME_STEP) -> FrameSeq:
    """(N, 4) frame,id,x_px,y_px rows -> per-frame map-pixel points (missing frames -> empty)."""
    scale = MAP_SIZE_PX / max(height_px, width_px)
    frames = np.rint(rows[:, 0]).astype(np.int64)
    f0 = frames.min()
    idx = (frames - f0) // frame_step
    n = int(idx.max()) + 1
    order = np.argsort(idx, kind="stable")
    idx_s, uv = idx[order], rows[order, 2:4] * scale
    bounds = np.searchsorted(idx_s, np.arange(n + 1))
    return [uv[bounds[i]:bounds[i + 1]].copy() for i in range(n)]


def eth_ucy_sequences(scene: str, split: str) -> list[tuple[FrameSeq, tuple[float, float]]]:
    """Sequences of one leave-one-out split, each with its augmentation centre (u, v) in map px."""
    if scene not in SCENES or split not in SPLITS:
        raise ValueError(f"unknown ETH-UCY split {scene}/{split}")
    arrays, meta = _vendored()
    out = []
    for e in meta["index"]:
        if e["scene"] == scene and e["split"] == split:
            h, w = meta["image_sizes_hw"][size_key(e["file"])]
            s = MAP_SIZE_PX / max(h, w)
            out.append((rows_to_sequence(arrays[e["key"]].astype(np.float64), h, w),
                        (0.5 * w * s, 0.5 * h * s)))
    return out


def valid_starts(seq: FrameSeq, length: int = T_TOTAL) -> np.ndarray:
    """Start indices of windows of ``length`` consecutive frames, each with >= 1 person."""
    occupied = np.array([len(p) > 0 for p in seq], dtype=np.int64)
    if len(occupied) < length:
        return np.zeros(0, dtype=np.int64)
    run = np.convolve(occupied, np.ones(length, dtype=np.int64), mode="valid")  # (n - L + 1,)
    return np.nonzero(run == length)[0]


@dataclass
class Augment:
    """Random similarity transform + flips applied to a window's trajectories before rasterising."""

    rotate: bool = True
    max_angle_deg: float = 180.0
    scale_range: tuple[float, float] = (0.8, 1.2)
    hflip: bool = True
    vflip: bool = True

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """A 2x2 matrix acting on (u, v) offsets from the centre."""
        a = math.radians(rng.uniform(-self.max_angle_deg, self.max_angle_deg)) if self.rotate else 0.0
        s = rng.uniform(*self.scale_range)
        m = s * np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        if self.hflip and rng.random() < 0.5:
            m = m @ np.diag([-1.0, 1.0])
        if self.vflip and rng.random() < 0.5:
            m = m @ np.diag([1.0, -1.0])
        return m


def drop_iid(frames: Sequence[np.ndarray], miss_rate: float, rng: np.random.Generator) -> FrameSeq:
    """Independently drop each point with probability ``miss_rate`` (the paper's miss-detection)."""
    return [p[rng.random(len(p)) >= miss_rate] for p in frames]


def drop_track(frames: Sequence[np.ndarray], ids: Sequence[np.ndarray], miss_rate: float,
               mean_dropout_frames: float, rng: np.random.Generator) -> FrameSeq:
    """Persistent dropouts, the env's ``miss_mode="track"``: each identity's visibility is the same
    two-state Markov chain, stepped as the env steps it (``crowdnav_env.perception.track_step``)
    from its stationary law, so a missed person tends to stay missed for ``mean_dropout_frames``."""
    from crowdnav_env.perception import track_step  # noqa: PLC0415 (lazy: the env's code)

    if len(frames) != len(ids) or any(len(p) != len(i) for p, i in zip(frames, ids)):
        raise ValueError("drop_track: every frame needs one identity per point")
    if miss_rate >= 1.0:
        return [p[:0] for p in frames]
    slots = 1 + max((int(i.max()) for i in ids if len(i)), default=-1)
    missing = rng.random(slots) < miss_rate
    out = []
    for p, i in zip(frames, ids):
        missing = track_step(missing, miss_rate, mean_dropout_frames, rng)
        out.append(p[~missing[i]])
    return out


# How a ClipDataset misses detections: "mixed" draws one of the other two per clip, at even odds.
MISS_MODES = ("iid", "track", "mixed")


class ClipDataset(Dataset):
    """All 20-frame windows of a set of sequences -> (observed, clean), each (20, 80, 80) float32.

    ``observed`` equals ``clean`` except that, with ``miss_rate > 0``, its first ``t_obs`` frames
    come from thinned detections (at that rate, or with ``miss_uniform`` at a rate drawn per
    clip from U[0, miss_rate], so one model serves every rate). ``miss_mode`` says how: ``iid``
    (the paper's), ``track`` (persistent dropouts as in the env, which needs each point's
    identity: sequences given as (frames, centre, ids)) or ``mixed``. Without augmentation,
    per-frame maps are rasterised once and cached (evaluation is then just slicing). Randomness is
    a function of (seed, epoch, index), so a resumed run sees exactly the same samples.
    """

    def __init__(self, sequences: Sequence[tuple],
                 augment: Augment | None = None, miss_rate: float = 0.0, seed: int = 0,
                 t_obs: int = T_OBS, miss_uniform: bool = False, miss_mode: str = "iid",
                 track_mean_dropout_frames: float = 5.0) -> None:
        if miss_mode not in MISS_MODES:
            raise ValueError(f"unknown miss_mode {miss_mode!r}; valid choices: {list(MISS_MODES)}")
        self.seqs = [s[0] for s in sequences]
        self.centres = [s[1] for s in sequences]
        self.ids = [s[2] if len(s) > 2 else None for s in sequences]
        if miss_mode != "iid" and miss_rate > 0 and any(i is None for i in self.ids):
            raise ValueError(f"miss_mode={miss_mode!r} needs each point's identity; these sequences have "
                             "none (a clip cache written before identities were stored: delete it to rebuild)")
        self.augment, self.miss_rate, self.seed, self.t_obs = augment, miss_rate, seed, t_obs
        self.miss_uniform, self.miss_mode = miss_uniform, miss_mode
        self.track_mean_dropout_frames = track_mean_dropout_frames
        self.epoch = 0
        pairs = [(i, int(s)) for i, seq in enumerate(self.seqs) for s in valid_starts(seq)]
        self.index = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)  # (num_windows, 2)
        self._cache: dict[int, np.ndarray] = {}

    def set_epoch(self, epoch: int) -> None:
        """Change the augmentation / miss draws (call once per epoch)."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.index)

    def _maps(self, i: int) -> np.ndarray:
        """Cached per-frame maps of sequence i, (n_frames, 80, 80)."""
        if i not in self._cache:
            self._cache[i] = np.stack([rasterize_px(p) for p in self.seqs[i]])
        return self._cache[i]

    def __getitem__(self, k: int) -> tuple[torch.Tensor, torch.Tensor]:
        observed, clean, _ = self.sample(k)
        return observed, clean

    def sample(self, k: int) -> tuple[torch.Tensor, torch.Tensor, FrameSeq]:
        """Window ``k`` as (observed maps, clean maps, observed points of the first ``t_obs`` frames).

        The points are the detections the observed maps were drawn from (after augmentation and
        misses), in map pixels: what a tracker running beside the forecaster would have seen."""
        i, s = (int(v) for v in self.index[k])
        frames = self.seqs[i][s:s + T_TOTAL]
        rng = np.random.default_rng([self.seed, self.epoch, k])
        if self.augment is None:
            clean = self._maps(i)[s:s + T_TOTAL]
        else:
            m, c = self.augment.sample(rng), np.asarray(self.centres[i])
            frames = [(p - c) @ m.T + c for p in frames]
            clean = np.stack([rasterize_px(p) for p in frames])
        observed, seen = clean, list(frames[:self.t_obs])
        if self.miss_rate > 0:
            rate = rng.uniform(0.0, self.miss_rate) if self.miss_uniform else self.miss_rate
            mode = self.miss_mode if self.miss_mode != "mixed" else ("iid", "track")[int(rng.random() < 0.5)]
            if mode == "iid":
                seen = drop_iid(frames[:self.t_obs], rate, rng)
            else:
                seen = drop_track(frames[:self.t_obs], self.ids[i][s:s + self.t_obs], rate,
                                  self.track_mean_dropout_frames, rng)
            observed = clean.copy()
            observed[:self.t_obs] = np.stack([rasterize_px(p) for p in seen])
        return torch.from_numpy(np.ascontiguousarray(observed)), torch.from_numpy(
            np.ascontiguousarray(clean)), seen


def eth_ucy_dataset(scene: str, split: str, augment: Augment | None = None,
                    miss_rate: float = 0.0, seed: int = 0, miss_uniform: bool = False) -> ClipDataset:
    """The windows of ETH-UCY leave-one-out split ``scene/split``."""
    return ClipDataset(eth_ucy_sequences(scene, split), augment, miss_rate, seed, miss_uniform=miss_uniform)


def simulated_sequences(scenarios: Sequence[str], num_sequences: int, num_frames: int,
                        seed: int, grid: WorldGrid | None = None,
                        num_pedestrians: int | None = None) -> list[tuple]:
    """Simulated CrowdNav-v0 sequences (true positions) as map-pixel points, each as
    ``(frames, centre, ids)`` with every point's identity (for ``track`` misses).

    Uses ``crowdnav_env.clips.simulate_tracks`` (imported lazily: it is the env's code). Points go
    through ``WorldGrid.world_to_px``, so ``rasterize_px`` of them is exactly ``WorldGrid.rasterize``.
    """
    from crowdnav_env.clips import simulate_tracks  # noqa: PLC0415 (lazy: optional dependency)

    grid = grid or WorldGrid()
    out = []
    for j in range(num_sequences):
        scen = scenarios[j % len(scenarios)]
        frames, ids = simulate_tracks(scen, num_frames, seed + j, num_pedestrians)
        seq = [grid.world_to_px(np.asarray(p, dtype=np.float64).reshape(-1, 2)) for p in frames]
        out.append((seq, (0.5 * grid.size_px, 0.5 * grid.size_px), [np.asarray(i, np.int64) for i in ids]))
    return out


def save_sequences(path: str | Path, seqs: Sequence[tuple]) -> None:
    """Store sequences compactly: concatenated points + per-frame counts (a reusable clip cache);
    the points' identities too when every sequence has them (``(frames, centre, ids)``)."""
    pts, counts, lens, centres, ids = [], [], [], [], []
    with_ids = bool(seqs) and all(len(s) > 2 for s in seqs)
    for item in seqs:
        seq, c = item[0], item[1]
        lens.append(len(seq))
        centres.append(c)
        for t, p in enumerate(seq):
            pts.append(np.asarray(p, dtype=np.float32).reshape(-1, 2))
            counts.append(len(p))
            if with_ids:
                ids.append(np.asarray(item[2][t], dtype=np.int32).reshape(-1))
    extra = {"ids": np.concatenate(ids) if ids else np.zeros(0, np.int32)} if with_ids else {}
    np.savez_compressed(path, pts=np.concatenate(pts) if pts else np.zeros((0, 2), np.float32),
                        counts=np.asarray(counts), lens=np.asarray(lens), centres=np.asarray(centres), **extra)


def load_sequences(path: str | Path) -> list[tuple]:
    """Inverse of :func:`save_sequences`: ``(frames, centre)`` each, or ``(frames, centre, ids)``."""
    with np.load(path) as z:
        pts, counts, lens, centres = (z[k] for k in ("pts", "counts", "lens", "centres"))
        ids = z["ids"] if "ids" in z.files else None
    if ids is not None and len(ids) != len(pts):
        raise ValueError(f"{path}: {len(ids)} identities for {len(pts)} points")
    bounds = np.concatenate([[0], np.cumsum(counts)])
    frames = [pts[bounds[i]:bounds[i + 1]].astype(np.float64) for i in range(len(counts))]
    idf = None if ids is None else [ids[bounds[i]:bounds[i + 1]].astype(np.int64) for i in range(len(counts))]
    fb = np.concatenate([[0], np.cumsum(lens)])
    out = []
    for j in range(len(lens)):
        item = (frames[fb[j]:fb[j + 1]], (float(centres[j][0]), float(centres[j][1])))
        out.append(item if idf is None else item + (idf[fb[j]:fb[j + 1]],))
    return out


def main(argv: Sequence[str] | None = None) -> None:
    """CLI: ``--vendor SRC`` rebuilds the packaged data; ``--counts`` prints window counts."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vendor", metavar="SRC", help="rebuild crowdmac/data from this eth_ucy_px dir")
    ap.add_argument("--counts", action="store_true", help="print window counts per split")
    args = ap.parse_args(argv)
    if args.vendor:
        vendor(args.vendor)
        print(f"wrote {NPZ_PATH} ({NPZ_PATH.stat().st_size / 1e6:.2f} MB) and {JSON_PATH}")
    if args.counts:
        for scene in SCENES:
            print(scene, {sp: len(eth_ucy_dataset(scene, sp)) for sp in SPLITS})


if __name__ == "__main__":
    main()
