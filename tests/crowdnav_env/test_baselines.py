import numpy as np
import pytest

from crowdnav_env.baselines import (CoastingCVForecaster, ConstantVelocityForecaster, FlowForecaster, find_people,
                                    forward_splat)
from crowdnav_env.density import rasterize_px
from crowdnav_env.forecasters import MeanForecaster, PersistenceForecaster, resolve_forecaster


def _walker(v_px=(1.0, 0.5), start=(20.0, 30.0), frames=8, second=None):
    pts = []
    for t in range(frames):
        p = [np.array(start) + t * np.array(v_px)]
        if second is not None:
            p.append(np.array(second) - t * np.array(v_px))
        pts.append(np.array(p))
    return pts, np.stack([rasterize_px(p) for p in pts])[None]


def _centroid(m):
    vv, uu = np.mgrid[0:m.shape[0], 0:m.shape[1]]
    return np.array([(uu * m).sum() / m.sum() + 0.5, (vv * m).sum() / m.sum() + 0.5])


def test_forward_splat_identity_and_mass():
    m = rasterize_px(np.array([[40.0, 40.0]]))
    np.testing.assert_allclose(forward_splat(m, np.zeros((80, 80, 2))), m, atol=1e-6)
    moved = forward_splat(m, np.full((80, 80, 2), 2.5))
    assert moved.sum() == pytest.approx(m.sum(), rel=1e-4)
    np.testing.assert_allclose(_centroid(moved), [42.5, 42.5], atol=0.05)


def test_flow_moves_a_walker_the_right_way():
    _, maps = _walker(v_px=(1.5, 0.0))
    out = FlowForecaster()(maps)
    assert out.shape == (1, 12, 80, 80)
    c0, c6 = _centroid(maps[0, -1]), _centroid(out[0, 5])
    assert c6[0] - c0[0] > 3.0 and abs(c6[1] - c0[1]) < 1.5
    assert out[0, 5].sum() == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize("route", ["maps", "points"])
def test_constant_velocity_extrapolates(route):
    pts, maps = _walker(v_px=(1.0, 0.5), second=(60.0, 60.0))
    cv = ConstantVelocityForecaster()
    out = cv(maps)[0] if route == "maps" else cv.from_points(pts, 80, 80)
    expect = rasterize_px(np.array([pts[-1][0] + 12 * np.array([1.0, 0.5]), pts[-1][1] - 12 * np.array([1.0, 0.5])]))
    assert np.abs(out[-1] - expect).sum() < (0.3 if route == "maps" else 1e-3)


def test_find_people_counts_two_people_standing_together():
    pos, mass = find_people(rasterize_px(np.array([[30.0, 30.0], [30.5, 30.0], [60.0, 20.0]])))
    assert len(pos) == 2 and sorted(mass.tolist()) == [1.0, 2.0]


@pytest.mark.parametrize("name", ["persistence", "mean", "flow", "constant_velocity", "constant_velocity_coast",
                                  "social_force", "social_force_fit", "social_force_fit_online"])
def test_baselines_follow_the_protocol_and_reject_bad_input(name):
    f = resolve_forecaster(name)
    past = np.random.default_rng(0).random((2, 8, 80, 80)).astype(np.float32) * 0.01
    out = f(past)
    assert out.shape == (2, 12, 80, 80) and out.dtype == np.float32 and (out >= 0).all()
    with pytest.raises(ValueError, match="shape"):
        f(past[:, :5])
    bad = past.copy()
    bad[0, 0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        f(bad)
    with pytest.raises(ValueError, match="floating"):
        f(past.astype(np.int32))


def test_mean_and_persistence_values():
    past = np.arange(8, dtype=np.float32)[None, :, None, None] * np.ones((1, 8, 4, 4), np.float32)
    assert PersistenceForecaster()(past)[0, 3, 0, 0] == 7.0
    assert MeanForecaster()(past)[0, 3, 0, 0] == 3.5


def test_constant_velocity_bridges_a_missed_frame():
    pts, _ = _walker(v_px=(1.0, 0.0))
    pts[-2] = np.zeros((0, 2))  # missed in the frame before the last
    vel = ConstantVelocityForecaster().velocities(pts)
    np.testing.assert_allclose(vel, [[1.0, 0.0]], atol=1e-9)


def test_constant_velocity_is_not_fooled_by_a_neighbour_when_its_person_was_missed():
    # The walker is missed in frame -2; a bystander stands 3.5 px (0.7 m) from the walker's last position.
    # Nearest neighbour would link the walker to the bystander (velocity ~0); the hypothesis that
    # explains the older frames wins instead.
    pts, _ = _walker(v_px=(2.5, 0.0))
    bystander = pts[-1][0] + np.array([-1.0, 3.4])
    pts = [np.vstack([p, bystander]) for p in pts]
    pts[-2] = bystander[None]
    vel = ConstantVelocityForecaster().velocities(pts)
    np.testing.assert_allclose(vel[0], [2.5, 0.0], atol=1e-9)
    np.testing.assert_allclose(vel[1], [0.0, 0.0], atol=1e-9)


def test_coasting_keeps_a_person_missed_in_the_last_frames_and_only_then():
    pts, _ = _walker(v_px=(1.0, 0.5), second=(60.0, 60.0))
    cc = CoastingCVForecaster(coast_frames=3)
    full_pos, full_vel, _ = cc.tracks(pts)
    assert len(full_pos) == 2  # nobody missed: nothing coasts, no duplicates
    for missed_frames in (1, 3):
        seen = [p.copy() for p in pts]
        for k in range(1, missed_frames + 1):
            seen[-k] = seen[-k][1:]  # the first walker vanishes from the last frames
        pos, vel, _ = cc.tracks(seen)
        assert len(pos) == 2
        i = int(np.argmin(np.hypot(*(pos - full_pos[0]).T)))
        np.testing.assert_allclose(pos[i], full_pos[0], atol=1e-9)  # coasted to where it is now
        np.testing.assert_allclose(vel[i], [1.0, 0.5], atol=1e-9)
        out = cc.from_points(seen, 80, 80)
        np.testing.assert_allclose(out, cc.from_points(pts, 80, 80), atol=1e-5)
    gone = [p.copy() for p in pts]
    for k in range(1, 5):
        gone[-k] = gone[-k][1:]  # missed for 4 frames: longer than coast_frames
    assert len(cc.tracks(gone)[0]) == 1
    assert len(ConstantVelocityForecaster().velocities([p.copy() for p in pts[:-1]] + [pts[-1][1:]])) == 1


def test_coasting_rejects_bad_settings():
    with pytest.raises(ValueError, match="coast_frames"):
        CoastingCVForecaster(coast_frames=-1)
