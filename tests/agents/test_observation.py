import numpy as np
import pytest

from agents.observation import MAP_SCALE, EgoObservation, ObsConfig, adapt_batch, crop_maps, robot_features
from agents.policies import CrowdCNN
from crowdnav_env import CrowdNavEnv
from crowdnav_env.density import WorldGrid


def test_crop_puts_a_person_at_the_known_offset():
    grid = WorldGrid()
    robot = np.array([1.3, -2.1])
    offset = np.array([1.0, 0.6])  # person 1 m right (east), 0.6 m up (north) of the robot
    m = grid.rasterize((robot + offset)[None])
    crop = crop_maps(m[None, None], grid.world_to_px(robot[None]), 32)[0, 0]
    r, c = np.unravel_index(np.argmax(crop), crop.shape)
    # 0.2 m/px: +1 m east = +5 columns, +0.6 m north = -3 rows, from the centre pixel (16, 16)
    ru, rv = grid.world_to_px(robot)
    pu, pv = grid.world_to_px(robot + offset)
    assert (c - 16, r - 16) == (int(np.floor(pu)) - int(np.floor(ru)), int(np.floor(pv)) - int(np.floor(rv)))
    assert abs((c - 16) - 5) <= 1 and abs((r - 16) + 3) <= 1
    assert np.isclose(crop.max(), m.max())


def test_crop_pads_with_zeros_at_the_arena_edge():
    maps = np.ones((2, 3, 80, 80), dtype=np.float32)
    out = crop_maps(maps, np.array([[0.5, 0.5], [79.5, 40.0]]), 32)
    assert out.shape == (2, 3, 32, 32)
    assert out[0, :, :16, :].sum() == 0 and out[0, :, 16:, 16:].min() == 1  # top-left corner
    assert out[1, :, :, 17:].sum() == 0 and out[1, :, :, :17].min() == 1  # right edge


def test_robot_features_scaled():
    f = robot_features(np.array([[6.0, 8.0, 0.5, -1.0, 8.0, -4.0, 1.0, 0.0]]))[0]
    np.testing.assert_allclose(f, [0.6, 0.8, 1.0, 0.5, -1.0, 1.0, -0.5], rtol=1e-6)


@pytest.mark.parametrize("mode,channels", [("state", 0), ("past", 4), ("forecast", 10)])
def test_wrapper_spaces_and_cnn(mode, channels):
    import torch

    env = EgoObservation(CrowdNavEnv(forecaster="persistence" if mode == "forecast" else None), ObsConfig(mode=mode))
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    if channels:
        assert obs["maps"].shape == (channels, 32, 32)
        assert 0.3 < obs["maps"].max() < 5.0  # x50: a person's peak ~0.88
    ext = CrowdCNN(env.observation_space)
    feats = ext({k: torch.as_tensor(v)[None] for k, v in obs.items()})
    assert feats.shape == (1, ext.features_dim)


def test_adapt_batch_forecast_needs_forecast():
    obs = {"robot": np.zeros((1, 8), np.float32), "density": np.zeros((1, 8, 80, 80), np.float32)}
    with pytest.raises(KeyError, match="forecast"):
        adapt_batch(obs, ObsConfig(mode="forecast"))
    assert adapt_batch(obs, ObsConfig(mode="past"))["maps"].shape == (1, 4, 32, 32)
    assert MAP_SCALE == 50.0
