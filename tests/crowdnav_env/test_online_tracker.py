import numpy as np
import pytest

from crowdnav_env.baselines import ConstantVelocityForecaster
from crowdnav_env.env import CrowdNavEnv
from crowdnav_env.forecasters import resolve_forecaster, run_forecast
from crowdnav_env.online_tracker import OnlineTrackerForecaster

from .test_baselines import _walker


def _near(pos, p):
    return int(np.argmin(np.hypot(*(pos - p).T)))


def test_two_walkers_seen_in_every_frame_give_their_positions_and_velocities():
    pts, maps = _walker(v_px=(1.0, 0.5), second=(60.0, 60.0))
    tr = OnlineTrackerForecaster()
    pos, vel, mass = tr.tracks(pts)
    assert len(pos) == 2 and mass.tolist() == [1.0, 1.0]
    np.testing.assert_allclose(pos[_near(pos, pts[-1][0])], pts[-1][0], atol=1e-9)
    np.testing.assert_allclose(vel[_near(pos, pts[-1][0])], [1.0, 0.5], atol=1e-9)
    np.testing.assert_allclose(vel[_near(pos, pts[-1][1])], [-1.0, -0.5], atol=1e-9)
    # the forecast maps are the straight-line ones, by either route
    np.testing.assert_allclose(tr.from_points(pts, 80, 80), ConstantVelocityForecaster().from_points(pts, 80, 80),
                               atol=1e-6)
    assert np.abs(tr(maps)[0] - tr.from_points(pts, 80, 80)).sum() < 0.3 * 12


@pytest.mark.parametrize("missed_frames", [1, 3])
def test_a_person_missed_in_the_last_frames_coasts_to_where_they_are_now_once(missed_frames):
    pts, _ = _walker(v_px=(2.0, 0.5), second=(60.0, 60.0))
    seen = [p.copy() for p in pts]
    for k in range(1, missed_frames + 1):
        seen[-k] = seen[-k][1:]
    pos, vel, _ = OnlineTrackerForecaster(coast_frames=3).tracks(seen)
    assert len(pos) == 2  # coasted, not doubled
    i = _near(pos, pts[-1][0])
    np.testing.assert_allclose(pos[i], pts[-1][0], atol=1e-9)
    np.testing.assert_allclose(vel[i], [2.0, 0.5], atol=1e-9)


def test_a_track_unseen_for_longer_than_it_may_coast_is_dropped():
    pts, _ = _walker(v_px=(2.0, 0.5), second=(60.0, 60.0))
    for k in range(1, 5):
        pts[-k] = pts[-k][1:]
    assert len(OnlineTrackerForecaster(coast_frames=3).tracks(pts)[0]) == 1
    assert len(OnlineTrackerForecaster(coast_frames=4).tracks(pts)[0]) == 2


def test_a_person_missed_for_a_frame_is_picked_up_again_beside_a_bystander():
    # the walker (2.5 px/frame) is missed in frame -2 while a bystander stands 3.5 px from where the
    # walker is last seen: the walker's track, moved on through the missed frame, takes its detection
    pts, _ = _walker(v_px=(2.5, 0.0))
    bystander = pts[-1][0] + np.array([-1.0, 3.4])
    pts = [np.vstack([p, bystander]) for p in pts]
    pts[-2] = bystander[None]
    pos, vel, _ = OnlineTrackerForecaster().tracks(pts)
    assert len(pos) == 2
    np.testing.assert_allclose(vel[_near(pos, pts[-1][0])], [2.5, 0.0], atol=1e-9)
    np.testing.assert_allclose(vel[_near(pos, bystander)], [0.0, 0.0], atol=1e-9)


def test_a_confirmed_track_claims_a_detection_before_a_newcomer_closer_to_it():
    # frame 7's detection is 2 px from the walker's prediction (0.8 of its gate) and 1 px from someone
    # first seen in frame 6 (0.22 of theirs): the walker's known velocity wins, the newcomer goes unmatched
    pts = [np.array([[20.0 + 2 * k, 40.0]]) for k in range(7)]
    pts[6] = np.vstack([pts[6], [[34.0, 43.0]]])
    pts.append(np.array([[34.0, 42.0]]))
    pos, vel, _ = OnlineTrackerForecaster().tracks(pts)
    assert len(pos) == 1  # the newcomer, missed in the last frame and seen once, is not reported
    np.testing.assert_allclose(pos[0], [34.0, 42.0])
    np.testing.assert_allclose(vel[0], [2.0, 2.0])  # from the walker's detection in frame 6


def test_the_gates_widen_with_every_missed_frame():
    # a walker missed in frames 5 and 6 reappears 3.2 px off its prediction: beyond the 2.5 px gate of
    # one frame, within the 5 px of three
    pts = [np.array([[20.0 + 2 * k, 40.0]]) for k in range(5)] + [np.zeros((0, 2))] * 2 + [np.array([[34.0, 43.2]])]
    pos, vel, _ = OnlineTrackerForecaster().tracks(pts)
    assert len(pos) == 1
    np.testing.assert_allclose(vel[0], [2.0, 3.2 / 3], atol=1e-9)
    # someone seen once, missed once, seen 7 px away (beyond 4.5 px, within 2 x 4.5), missed again now:
    # linked, they are a confirmed track coasting on (unlinked, two one-offs, neither reported)
    once = [np.zeros((0, 2))] * 4 + [np.array([[50.0, 50.0]]), np.zeros((0, 2)), np.array([[50.0, 57.0]]),
                                     np.zeros((0, 2))]
    pos, vel, _ = OnlineTrackerForecaster().tracks(once)
    np.testing.assert_allclose(pos, [[50.0, 60.5]])
    np.testing.assert_allclose(vel, [[0.0, 3.5]], atol=1e-9)


@pytest.mark.parametrize("frames, speed", [(2, 3.25), (3, 3.0)])
def test_the_velocity_is_the_displacement_over_the_last_detections(frames, speed):
    pts = [np.array([[20.0 + 0.25 * k * k, 40.0]]) for k in range(8)]  # speeding up by 0.5 px/frame each frame
    _, vel, _ = OnlineTrackerForecaster(velocity_frames=frames).tracks(pts)
    np.testing.assert_allclose(vel, [[speed, 0.0]], atol=1e-9)


@pytest.mark.parametrize("first_seen, kept", [(3, True), (2, False)])
def test_someone_seen_once_waits_two_missed_frames_for_a_second_sighting(first_seen, kept):
    # seen in frame `first_seen` and again in frame 6 (walking 1 px/frame), missed in frame 7: linked
    # across two missed frames they are a confirmed track coasting now, across three two one-offs
    pts = [np.zeros((0, 2)) for _ in range(8)]
    pts[first_seen] = np.array([[50.0, 50.0 + first_seen - 3]])
    pts[6] = np.array([[50.0, 53.0]])
    pos, vel, _ = OnlineTrackerForecaster().tracks(pts)
    if kept:
        np.testing.assert_allclose(pos, [[50.0, 54.0]])
        np.testing.assert_allclose(vel, [[0.0, 1.0]])
    else:
        assert len(pos) == 0


def test_someone_seen_once_stands_still_now_and_is_forgotten_later():
    pts, _ = _walker(v_px=(1.0, 0.0))
    newcomer = np.array([[50.0, 50.0]])
    last = [p.copy() for p in pts]
    last[-1] = np.vstack([last[-1], newcomer])
    pos, vel, _ = OnlineTrackerForecaster().tracks(last)
    j = _near(pos, newcomer[0])
    assert len(pos) == 2 and np.allclose(pos[j], newcomer[0]) and np.allclose(vel[j], 0.0)
    early = [p.copy() for p in pts]
    early[3] = np.vstack([early[3], newcomer])  # a one-off four frames ago: not a person to plan around now
    assert len(OnlineTrackerForecaster().tracks(early)[0]) == 1


def test_masses_follow_their_tracks_and_empty_windows_give_nothing():
    pts, _ = _walker(v_px=(1.0, 0.0), second=(60.0, 60.0))
    masses = [np.array([1.0, 2.0]) for _ in pts]
    masses[-1] = np.array([3.0, 2.0])  # the first walker's last detection weighs 3 (two people merged, say)
    pos, _, mass = OnlineTrackerForecaster().tracks(pts, masses)
    assert mass[_near(pos, pts[-1][1])] == 2.0 and mass[_near(pos, pts[-1][0])] == 3.0
    with pytest.raises(ValueError, match="masses for 7 frames, points for 8"):
        OnlineTrackerForecaster().tracks(pts, masses[1:])
    empty = [np.zeros((0, 2)) for _ in range(8)]
    pos, vel, mass = OnlineTrackerForecaster().tracks(empty)
    assert pos.shape == (0, 2) and vel.shape == (0, 2) and mass.shape == (0,)
    assert not OnlineTrackerForecaster().from_points(empty, 80, 80).any()


def test_bad_settings_are_refused():
    for kw in (dict(gate_px=0), dict(new_gate_px=-1), dict(coast_frames=-1), dict(velocity_frames=1)):
        (name, value), = kw.items()
        with pytest.raises(ValueError, match=f"{name}={value} is out of range"):
            OnlineTrackerForecaster(**kw)


def test_registered_and_fed_the_detections_by_the_env():
    f = resolve_forecaster("constant_velocity_online")
    assert isinstance(f, OnlineTrackerForecaster)
    env = CrowdNavEnv(miss_rate=0.3, forecaster="constant_velocity_online")
    obs, _ = env.reset(seed=3)
    for _ in range(8):
        obs, *_ = env.step(np.zeros(2, np.float32))
    expect = run_forecast(f, obs["density"][None], [env.detections_px()])[0]
    np.testing.assert_array_equal(obs["forecast"], expect)
