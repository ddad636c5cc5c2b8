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
