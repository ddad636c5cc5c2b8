"""Several agents on the same episode, side by side in one video: where they differ, seen at once.

``python -m agents.demo --agents forecast_mpc_constant_velocity forecast_mpc_crowdmac_tracks
--seed 1000 --miss-rate 0.3 --out docs/demo.gif``

Each agent drives its own env from the same seed, so every panel shows the same crowd and the same
missed detections (the robot is invisible to the crowd, and the detector has its own random stream).
A panel is the env's own rendering (observed density, detected and missed people, the robot, its
goal, and the agent's forecast as contours), shrunk to ``--size-px``, with the agent's name above
and its step and outcome below. An agent that finishes first holds its last frame. The episodes are
the ones ``agents.evaluate`` scores: its ``run_episode`` drives them, so a panel's outcome and step
count are those of the seed's record in a ``--per-episode`` file.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from agents.evaluate import resolve_agent, run_episode, set_threads
from crowdnav_env.perception import MISS_MODES
from crowdnav_env.scenarios import SCENARIOS
from crowdnav_env.simulation import FRAME_S

LABEL_PX = 22  # height of the name bar and of the status bar (px)
FONT_SCALE = 0.45  # the labels' largest font scale; a long label is drawn smaller to fit its panel
OUTCOME_RGB = {"success": (40, 150, 60), "collision": (200, 40, 40), "timeout": (140, 140, 140)}


def record(agent: Any, seed: int, miss_rate: float, miss_mode: str = "iid",
           scenario: str = "crossing") -> tuple[list[np.ndarray], dict[str, Any]]:
    """One episode of ``agent`` (a name, a path or an agent object) -> its RGB frames and its record."""
    from crowdnav_env import CrowdNavEnv

    agent = resolve_agent(agent)
    env = CrowdNavEnv(scenario=scenario, miss_rate=miss_rate, miss_mode=miss_mode,
                      forecaster=getattr(agent, "forecaster", None), render_mode="rgb_array")
    frames: list[np.ndarray] = []
    rec = run_episode(env, agent, seed, frames)
    env.close()
    return frames, rec


def panel(frame: np.ndarray, name: str, status: str, status_rgb: tuple[int, int, int], size_px: int) -> np.ndarray:
    """One agent's frame, resized to ``size_px`` square, with its name above and ``status`` below."""
    body = cv2.resize(frame, (size_px, size_px), interpolation=cv2.INTER_AREA)
    top = np.full((LABEL_PX, size_px, 3), 255, np.uint8)
    bottom = np.full((LABEL_PX, size_px, 3), 255, np.uint8)
    for bar, text, rgb in ((top, name, (0, 0, 0)), (bottom, status, status_rgb)):
        font = cv2.FONT_HERSHEY_SIMPLEX
        width_px = cv2.getTextSize(text, font, FONT_SCALE, 1)[0][0]
        scale = FONT_SCALE * min(1.0, (size_px - 8) / max(width_px, 1))  # shrink a label that would be cut off
        cv2.putText(bar, text, (4, LABEL_PX - 7), font, scale, rgb, 1, cv2.LINE_AA)
    return np.concatenate([top, body, bottom], axis=0)


def side_by_side(runs: list[tuple[str, list[np.ndarray], dict[str, Any]]], size_px: int = 256,
                 frame_s: float = FRAME_S) -> list[np.ndarray]:
    """Tile the runs' frames left to right, frame by frame; a finished run holds its last frame.
    ``frame_s`` is the time between frames (s), for the clock under each panel."""
    if not runs:
        raise ValueError("side_by_side: no runs")
    for name, frames, _ in runs:
        if not frames:
            raise ValueError(f"side_by_side: run {name!r} has no frames")
    n = max(len(frames) for _, frames, _ in runs)
    out = []
    for i in range(n):
        tiles = []
        for name, frames, rec in runs:
            done = i >= len(frames) - 1
            step = min(i, len(frames) - 1)
            if done:
                status, rgb = f"{rec['outcome']} at {step * frame_s:.1f} s", OUTCOME_RGB[rec["outcome"]]
            else:
                status, rgb = f"t = {step * frame_s:.1f} s", (0, 0, 0)
            tiles.append(panel(frames[step], name, status, rgb, size_px))
            tiles.append(np.full((tiles[-1].shape[0], 4, 3), 255, np.uint8))  # a gap between panels
        out.append(np.concatenate(tiles[:-1], axis=1))
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--agents", nargs="+", required=True, help="agent names or paths (agents.available())")
    ap.add_argument("--labels", nargs="+", default=None, help="panel titles, one per agent (default: the names)")
    ap.add_argument("--seed", type=int, default=1000, help="episode seed (test seeds are 1000-1499)")
    ap.add_argument("--miss-rate", type=float, default=0.3)
    ap.add_argument("--miss-mode", default="iid", choices=MISS_MODES)
    ap.add_argument("--scenario", default="crossing", choices=sorted(SCENARIOS))
    ap.add_argument("--size-px", type=int, default=256, help="side of each panel (px)")
    ap.add_argument("--out", default="demo.gif", help=".gif or .mp4")
    a = ap.parse_args(argv)
    if not 0.0 <= a.miss_rate <= 1.0:
        ap.error(f"--miss-rate {a.miss_rate}: must lie in [0, 1]")
    if a.size_px < 64:
        ap.error(f"--size-px {a.size_px}: at least 64")
    if Path(a.out).suffix not in (".gif", ".mp4"):
        ap.error(f"--out {a.out}: must end in .gif or .mp4")
    labels = a.labels or a.agents
    if len(labels) != len(a.agents):
        ap.error(f"--labels: {len(labels)} given for {len(a.agents)} agents")
    set_threads(1)
    runs = []
    for name, label in zip(a.agents, labels):
        try:
            frames, rec = record(name, a.seed, a.miss_rate, a.miss_mode, a.scenario)
        except (ValueError, FileNotFoundError) as e:  # an unknown agent or a missing file: say which
            ap.error(f"--agents {name}: {e}")
        print(f"{name}: {rec['outcome']} after {rec['steps']} steps, min gap {rec['min_gap_m']:.2f} m", flush=True)
        runs.append((label, frames, rec))
    from crowdnav_env.rendering import write_video

    path = write_video(side_by_side(runs, a.size_px, FRAME_S), a.out, fps=1.0 / FRAME_S)
    print(f"wrote {path} ({path.stat().st_size // 1024} KiB)")


if __name__ == "__main__":
    main()
