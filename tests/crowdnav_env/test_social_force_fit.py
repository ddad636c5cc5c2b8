import numpy as np
import pytest

from benchmarks.experiments.social_force_error import desired_error, record_crossing
from crowdnav_env.density import WorldGrid
from crowdnav_env.env import CrowdNavEnv
from crowdnav_env.forecasters import resolve_forecaster
from crowdnav_env.scenarios import PED_RADIUS_M
from crowdnav_env.social_force import ANISOTROPY, PED_REPULSION_MPS2, PED_REPULSION_RANGE_M
from crowdnav_env.online_tracker import OnlineTrackerForecaster
from crowdnav_env.social_force_fit import SocialForceFitForecaster, SocialForceFitOnlineForecaster, social_accelerations
from crowdnav_env.social_force_forecast import SocialForceForecaster


def test_social_accelerations_are_the_repulsion_law():
    alone = social_accelerations(np.array([[0.0, 0.0], [5.0, 0.0]]), np.array([[1.0, 0.0], [0.0, 0.0]]))
    np.testing.assert_allclose(alone, 0.0, atol=1e-9)  # 5 m apart: past the 3 m cut-off
    d = 0.9
    acc = social_accelerations(np.array([[0.0, 0.0], [d, 0.0]]), np.array([[1.0, 0.0], [1.0, 0.0]]))
    mag = PED_REPULSION_MPS2 * np.exp((2 * PED_RADIUS_M - d) / PED_REPULSION_RANGE_M)
    # the first walks towards the second (full weight), the second has the first behind it (ANISOTROPY)
    np.testing.assert_allclose(acc, [[-mag, 0.0], [ANISOTROPY * mag, 0.0]], rtol=1e-9, atol=1e-9)


def test_inferred_desired_velocity_recovers_the_simulators_goal_and_speed():
    grid, fit = WorldGrid(), SocialForceFitForecaster()
    angle_fit, angle_mean, speed_fit, speed_mean = [], [], [], []
    for seed in range(3):
        sim, pos, goal, act = record_crossing(seed, frames=30)
        t = 20
        frames = [grid.world_to_px(pos[k][act[k]]) for k in range(t - 7, t + 1)]
        tp, tv, _ = fit.tracks(frames)
        w_px, has = fit.inferred_desired(frames, tp, tv)
        mean_px = fit.desired_velocities(frames, tp, tv)
        ids = np.flatnonzero(act[t])  # the first tracks are the last frame's people, in order
        keep = [r for r, i in enumerate(ids) if all(act[k][i] for k in range(t - 7, t + 1))
                and np.allclose(goal[t - 7][i], goal[t][i]) and np.hypot(*(goal[t][i] - pos[t][i])) > 1.0]
        assert has[keep].all()  # seen in all 8 frames: every triple is there
        to_goal = goal[t][ids[keep]] - pos[t][ids[keep]]
        want = sim.v_pref[ids[keep]]
        for est, angles, speeds in ((w_px, angle_fit, speed_fit), (mean_px, angle_mean, speed_mean)):
            angle_deg, speed_err = desired_error(est[keep], to_goal, want, grid)
            angles.append(angle_deg)
            speeds.append(speed_err)
    angle_fit, angle_mean = np.concatenate(angle_fit), np.concatenate(angle_mean)
    speed_fit, speed_mean = np.concatenate(speed_fit), np.concatenate(speed_mean)
    assert len(angle_fit) > 20
    # measured 0.9 deg and 0.011 m/s, against 4.7 deg and 0.083 m/s for the mean velocity
    assert angle_fit.mean() < 1.5 and speed_fit.mean() < 0.02  # degrees, m/s
    assert angle_fit.mean() < 0.3 * angle_mean.mean() and speed_fit.mean() < 0.3 * speed_mean.mean()


def test_a_track_without_three_detections_in_a_row_keeps_the_mean_velocity():
    walk = [np.array([[10.0 + t, 40.0]]) for t in range(8)]
    gappy = [walk[k] if k in (0, 2, 4, 6, 7) else np.zeros((0, 2)) for k in range(8)]  # no triple
    fit = SocialForceFitForecaster()
    pos, vel = walk[-1].astype(float), np.array([[1.0, 0.0]])
    w, has = fit.inferred_desired(gappy, pos, vel)
    assert not has.any()
    np.testing.assert_allclose(w, fit.desired_velocities(gappy, pos, vel))
    w, has = fit.inferred_desired(walk, pos, vel)  # a steady walk: the desired velocity is the walk's
    assert has.all()
    np.testing.assert_allclose(w, [[1.0, 0.0]], atol=1e-9)
    # with the inferred speed the preferred speed, a steady walker forecast is constant velocity
    np.testing.assert_allclose(fit.move(walk, pos, vel), SocialForceForecaster().move(walk, pos, vel), atol=1e-9)


@pytest.mark.parametrize("name", ["social_force_fit", "social_force_fit_online"])
def test_social_force_fit_in_the_env_is_deterministic_and_named(name):
    assert resolve_forecaster(name).name == name
    runs = []
    for _ in range(2):
        env = CrowdNavEnv(forecaster=name, miss_rate=0.3)
        obs, _ = env.reset(seed=3)
        for _ in range(9):
            obs, *_ = env.step(np.zeros(2, np.float32))
        runs.append(obs["forecast"])
        env.close()
    assert runs[0].shape == (12, 80, 80) and np.isfinite(runs[0]).all() and runs[0].sum() > 1.0
    np.testing.assert_array_equal(runs[0], runs[1])


def test_exact_speed_takes_the_desired_speed():
    sf = SocialForceForecaster()
    pos, vel, want = np.array([[10.0, 40.0]]), np.array([[2.0, 0.0]]), np.array([[1.0, 0.0]])  # px/frame
    slow = sf.future_positions(pos, vel, want, exact_speed=True)
    fast = sf.future_positions(pos, vel, want)  # the larger of desired and current
    assert np.diff(slow[:, 0, 0])[-1] == pytest.approx(1.0, rel=0.02)
    assert np.diff(fast[:, 0, 0])[-1] == pytest.approx(2.0, rel=0.02)


def test_fit_online_moves_the_online_trackers_tracks_by_the_fitted_social_force():
    # two people walking head-on, 0.06 m off one line; the second is missed in the last frame
    frames = [np.array([[10.0 + 2 * t, 40.0], [50.0 - 2 * t, 40.3]]) for t in range(8)]  # px, 2 px/frame
    frames[-1] = frames[-1][:1]
    both, online, fit = SocialForceFitOnlineForecaster(), OnlineTrackerForecaster(), SocialForceFitForecaster()
    pos, vel, wts = both.tracks(frames)
    for mine, theirs in zip((pos, vel, wts), online.tracks(frames)):
        np.testing.assert_array_equal(mine, theirs)  # the online tracker's tracks, the missed one coasted
    np.testing.assert_allclose(pos, [[24.0, 40.0], [36.0, 40.3]])
    future = both.move(frames, pos, vel)  # (12, 2, 2) px
    np.testing.assert_array_equal(future, fit.move(frames, pos, vel))
    gap_px = lambda f: np.hypot(*(np.asarray(f)[:, 0] - np.asarray(f)[:, 1]).T).min()
    radius_px = PED_RADIUS_M / WorldGrid().resolution_m
    assert gap_px(online.move(frames, pos, vel)) < 0.5  # straight lines: through each other
    assert gap_px(future) > radius_px  # the social force: they give way (measured 1.9 px, radius 1.5)
    maps = both.from_points(frames, 80, 80)
    assert maps.shape == (12, 80, 80) and maps[0].sum() == pytest.approx(2.0, rel=1e-3)


def test_fit_online_takes_the_trackers_arguments_and_checks_them():
    one = SocialForceFitOnlineForecaster(coast_frames=1, link_px=1.5)
    assert one.coast_frames == one.fit.coast_frames == 1 and one.fit.link_px == 1.5  # the fit bridges the same gaps
    with pytest.raises(ValueError, match="gate_px"):
        SocialForceFitOnlineForecaster(gate_px=0)
    with pytest.raises(ValueError, match="link_px"):
        SocialForceFitOnlineForecaster(link_px=0)
