import numpy as np
import pytest

from crowdnav_env.density import WorldGrid, rasterize_px, rasterize_px_frames


def test_unit_mass_per_person_inside_map_even_at_the_border():
    pts = np.array([[40.0, 40.0], [0.5, 0.5], [79.9, 10.0], [85.0, 3.0], [-1.0, 5.0]])
    m = rasterize_px(pts)
    assert m.shape == (80, 80) and m.dtype == np.float32
    assert m.sum() == pytest.approx(3.0, rel=1e-4)  # the last two are outside


def test_peak_sits_on_the_point_and_sigma_is_three_pixels():
    m = rasterize_px(np.array([[20.5, 30.5]]))
    r, c = np.unravel_index(np.argmax(m), m.shape)
    assert (r, c) == (30, 20)
    assert m[30, 20] / m[30, 23] == pytest.approx(np.exp(0.5), rel=1e-3)  # 3 px = 1 sigma


def test_weights_and_frames():
    pts = np.array([[10.0, 10.0], [50.0, 50.0]])
    assert rasterize_px(pts, weights=np.array([2.0, 0.5])).sum() == pytest.approx(2.5, rel=1e-4)
    frames = rasterize_px_frames([pts, pts[:1], np.zeros((0, 2))])
    assert frames.shape == (3, 80, 80)
    np.testing.assert_allclose(frames.sum(axis=(1, 2)), [2, 1, 0], atol=1e-4)


def test_non_square_pixel_maps():
    m = rasterize_px(np.array([[70.0, 50.0]]), height=60, width=80)
    assert m.shape == (60, 80) and m.sum() == pytest.approx(1.0, rel=1e-4)


def test_nan_points_raise():
    with pytest.raises(ValueError, match="NaN"):
        rasterize_px(np.array([[np.nan, 1.0]]))


def test_world_grid_round_trip_and_orientation():
    g = WorldGrid()
    assert g.resolution_m == pytest.approx(0.2)
    xy = np.array([[-8.0, 8.0], [0.0, 0.0], [3.3, -7.1]])
    np.testing.assert_allclose(g.px_to_world(g.world_to_px(xy)), xy)
    np.testing.assert_allclose(g.world_to_px(np.array([-8.0, 8.0])), [0.0, 0.0])  # top-left corner
    top = g.rasterize(np.array([[0.0, 7.0]]))
    assert np.argmax(top.sum(axis=1)) < 40  # y up -> small row
