import numpy as np
import pytest

from crowdnav_env import CrowdNavEnv
from crowdnav_env.rendering import record_episode, write_video


def test_render_frame_and_episode_video(tmp_path):
    env = CrowdNavEnv(render_mode="rgb_array", forecaster="oracle", miss_rate=0.3)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (640, 640, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20  # not blank
    info = record_episode(env, lambda obs: np.array([-0.5, 0.5]), tmp_path / "ep.gif", seed=0, max_steps=5)
    assert (tmp_path / "ep.gif").stat().st_size > 1000 and "collision" in info
    write_video([frame, frame], tmp_path / "ep.mp4")
    assert (tmp_path / "ep.mp4").exists()
    with pytest.raises(ValueError, match="unsupported"):
        write_video([frame], tmp_path / "ep.avi")


def test_no_render_mode_returns_none():
    env = CrowdNavEnv()
    env.reset(seed=0)
    assert env.render() is None


def test_gif_timing_and_colours(tmp_path):
    from PIL import Image

    grey = np.full((16, 16, 3), 120, np.uint8)
    frames = [grey.copy() for _ in range(20)]
    for i, f in enumerate(frames):
        f[0, i % 16] = 0  # every frame differs (Pillow merges identical neighbours into one)
    frames[-1][4:12, 4:12] = (40, 150, 60)  # a colour only the last frame has (an outcome label)
    path = write_video(frames, tmp_path / "g.gif", fps=2.5, gif_colors=16, hold_last_s=2.0)
    im = Image.open(path)
    assert im.n_frames == 20
    durations = []
    for i in range(im.n_frames):
        im.seek(i)
        durations.append(im.info["duration"])
    assert durations[:-1] == [400] * 19 and durations[-1] == 2000  # real time, then the last frame held
    im.seek(19)
    assert tuple(np.asarray(im.convert("RGB"))[8, 8]) == (40, 150, 60)
    for kwargs, match in (({"fps": 0}, "fps"), ({"gif_colors": 1}, "gif_colors")):
        with pytest.raises(ValueError, match=match):
            write_video(frames, tmp_path / "h.gif", **kwargs)
    with pytest.raises(ValueError, match="no frames"):
        write_video([], tmp_path / "e.gif")


def test_render_fps_is_real_time():
    # RecordVideo and friends read render_fps: one frame per 0.4 s env step, not a rounded 2 fps
    from crowdnav_env.env import FRAME_S

    assert FRAME_S == 0.4 and CrowdNavEnv.metadata["render_fps"] == pytest.approx(2.5)
