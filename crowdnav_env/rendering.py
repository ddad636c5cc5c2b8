"""Top-down frames and episode videos a person reads at a glance.

What a frame shows: the observed density (the robot's view) as a heatmap; pedestrians as discs —
filled when detected this frame, hollow grey when missed; their trails; walls; the robot (blue,
with its heading) and its goal (green cross); the forecast, when present, as contours of the
frames 1.6 s, 3.2 s and 4.8 s ahead (darker = later).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import cv2
import numpy as np

SCALE = 8  # canvas pixels per map pixel (80 px map -> 640 px frame)
_FORECAST_FRAMES = (4, 11)  # 2.0 s and 4.8 s ahead
_FORECAST_COLOURS = ((235, 160, 50), (150, 50, 0))  # RGB, light -> dark
_PEAK_DENSITY = 1.0 / (2 * np.pi * 9.0)  # one isolated person's peak (sigma = 3 px)


def _heat(density: np.ndarray) -> np.ndarray:
    """White-to-red heatmap of one map, upscaled to the canvas."""
    a = np.clip(density / (1.5 * _PEAK_DENSITY), 0.0, 1.0)
    a = cv2.resize(a.astype(np.float32), None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_LINEAR)
    colour = np.array([220, 50, 40], dtype=np.float32)  # RGB red
    img = 255.0 * (1 - 0.85 * a[..., None]) + colour * 0.85 * a[..., None]
    return img.astype(np.uint8)


def render_frame(env) -> np.ndarray:
    """RGB ``(640, 640, 3)`` uint8 frame of a :class:`~crowdnav_env.env.CrowdNavEnv` (unwrapped)."""
    grid = env.grid

    def px(xy) -> tuple[int, int]:
        uv = grid.world_to_px(np.asarray(xy, dtype=float)) * SCALE
        return int(round(uv[0])), int(round(uv[1]))

    r_px = lambda r_m: max(2, int(round(r_m / grid.resolution_m * SCALE)))  # noqa: E731
    img = np.ascontiguousarray(_heat(env._obs_maps[-1]))
    for x1, y1, x2, y2 in env._walls:
        cv2.line(img, px((x1, y1)), px((x2, y2)), (60, 60, 60), 3, cv2.LINE_AA)
    if env._last_forecast is not None:
        for k, colour in zip(_FORECAST_FRAMES, _FORECAST_COLOURS):
            f = cv2.resize(env._last_forecast[k], None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_LINEAR)
            mask = (f > 0.5 * _PEAK_DENSITY).astype(np.uint8)
            contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(img, contours, -1, colour, 2, cv2.LINE_AA)
    history = list(env._detected)
    pos, active, det = history[-1]
    for j in np.flatnonzero(active):
        trail = [px(h[0][j]) for h in history if h[1][j] and np.hypot(*(h[0][j] - pos[j])) < 3.0]
        if len(trail) > 1:
            cv2.polylines(img, [np.array(trail, dtype=np.int32)], False, (150, 150, 150), 1, cv2.LINE_AA)
    rp = r_px(env._crowd.ped_radius_m)
    for j in np.flatnonzero(active):
        c = px(pos[j])
        if det.detected[j]:
            cv2.circle(img, c, rp, (40, 120, 40), -1, cv2.LINE_AA)
        else:
            cv2.circle(img, c, rp, (120, 120, 120), 2, cv2.LINE_AA)
    if det.num_false_positives:
        for p in det.positions_m[-det.num_false_positives:]:
            cv2.drawMarker(img, px(p), (200, 0, 200), cv2.MARKER_TILTED_CROSS, 10, 2)
    trail = np.array([px(p) for p in env.robot_trail], dtype=np.int32)
    if len(trail) > 1:
        cv2.polylines(img, [trail], False, (40, 80, 220), 2, cv2.LINE_AA)
    g = px(env.robot_goal)
    cv2.drawMarker(img, g, (0, 170, 0), cv2.MARKER_CROSS, 22, 3)
    c = px(env.robot_pos)
    cv2.circle(img, c, r_px(env.config["robot_radius_m"]), (40, 80, 220), -1, cv2.LINE_AA)
    h = env.robot_heading
    tip = px(env.robot_pos + 0.5 * np.array([np.cos(h), np.sin(h)]))
    cv2.line(img, c, tip, (255, 255, 255), 2, cv2.LINE_AA)
    info = env._info()
    n_in, n_det = info["num_pedestrians"], info["num_detected"]
    cfg = env.detection_config
    text = (f"{env.config['scenario']}  t={env.steps * 0.4:4.1f}s  detected {n_det}/{n_in}  "
            f"miss {cfg.miss_rate:.2f} ({cfg.miss_mode})")
    cv2.putText(img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (20, 20, 20), 1, cv2.LINE_AA)
    outcome = [k for k in ("collision", "is_success", "timeout") if env._outcome.get(k)]
    if outcome:
        cv2.putText(img, outcome[0].replace("is_", "").upper(), (8, 44), cv2.FONT_HERSHEY_SIMPLEX, 0.7,
                    (200, 0, 0) if outcome[0] == "collision" else (0, 130, 0), 2, cv2.LINE_AA)
    return img


def write_video(frames: list[np.ndarray], path: str | Path, fps: float = 2.5, gif_colors: int = 128,
                hold_last_s: float = 2.0) -> Path:
    """Write RGB frames to ``.gif`` (Pillow) or ``.mp4`` (OpenCV).

    A GIF's frames are all mapped onto one set of ``gif_colors`` colours, chosen from a sample of
    frames that always includes the last one (where the outcome is drawn). With the density's soft
    gradients, a palette per frame made files about twice as large (a 2-panel, 51-frame
    ``agents.demo`` at 320 px: 3.1 MB against 1.4 MB with 128 shared colours), and shared colours do
    not flicker. Pillow still stores a local table per frame, but every entry comes from the shared
    set. The GIF's last frame stays ``hold_last_s`` seconds before it loops, so the outcome can be
    read."""
    path = Path(path)
    if not frames:
        raise ValueError("write_video: no frames")
    if not fps > 0:
        raise ValueError(f"write_video: fps={fps}; must be > 0")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        from PIL import Image

        if not 2 <= gif_colors <= 256:
            raise ValueError(f"write_video: gif_colors={gif_colors}; must lie in [2, 256]")
        rgb = [np.ascontiguousarray(f[..., :3], dtype=np.uint8) for f in frames]
        picked = rgb[:: max(1, len(rgb) // 8)] + [rgb[-1]]  # 8-16 frames, the last among them
        sample = np.concatenate(picked, axis=0)  # (k * H, W, 3)
        palette = Image.fromarray(sample).quantize(colors=gif_colors, method=Image.Quantize.MEDIANCUT,
                                                   dither=Image.Dither.NONE)
        images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in rgb]
        frame_ms = round(1000.0 / fps)
        durations = [frame_ms] * (len(images) - 1) + [max(frame_ms, round(1000.0 * hold_last_s))]
        images[0].save(path, save_all=True, append_images=images[1:], duration=durations, loop=0,
                       optimize=True)
    elif path.suffix == ".mp4":
        h, w = frames[0].shape[:2]
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        for f in frames:
            writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
        writer.release()
    else:
        raise ValueError(f"unsupported video format {path.suffix!r}; valid: ['.gif', '.mp4']")
    return path


def record_episode(env, policy: Callable[[dict], np.ndarray], path: str | Path, seed: int | None = None,
                   max_steps: int | None = None) -> dict:
    """Run one episode of ``env`` (render_mode="rgb_array") under ``policy(obs) -> action``, write it."""
    obs, info = env.reset(seed=seed)
    frames = [env.render()]
    for _ in range(max_steps or 10**9):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        frames.append(env.render())
        if terminated or truncated:
            break
    write_video(frames, path, fps=env.metadata["render_fps"])  # real time: one frame per 0.4 s step
    return info
