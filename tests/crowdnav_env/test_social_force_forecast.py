import numpy as np
import pytest

from crowdnav_env.baselines import CoastingCVForecaster
from crowdnav_env.social_force_forecast import SocialForceForecaster
from tests.crowdnav_env.test_baselines import _walker


def test_social_force_moves_a_lone_walker_as_constant_velocity_does():
    pts, _ = _walker(v_px=(1.0, 0.5), second=(75.0, 20.0))  # the second walker is > 3 m away throughout
    np.testing.assert_allclose(SocialForceForecaster().from_points(pts, 80, 80),
                               CoastingCVForecaster().from_points(pts, 80, 80), atol=1e-5)


def test_social_force_lets_two_people_walking_at_each_other_pass():
    # 1.5 px/frame = 0.75 m/s each, head on, 0.3 px (6 cm) apart sideways: constant velocity puts
    # them on top of each other 6 frames ahead, the social force makes them step aside.
    pts = [np.array([[20.0 + 1.5 * t, 40.0], [59.0 - 1.5 * t, 40.3]]) for t in range(8)]
    sf = SocialForceForecaster()
    pos, vel, _ = sf.tracks(pts)
    future = sf.future_positions(pos, vel)  # (12, 2, 2) px
    gaps_sf = np.hypot(*(future[:, 0] - future[:, 1]).T)
    gaps_cv = np.hypot(*((pos[0] - pos[1]) + np.arange(1, 13)[:, None] * (vel[0] - vel[1])).T)
    assert gaps_cv.min() < 0.5 and gaps_sf.min() > 2.0  # px: 0.1 m against 0.4 m
    assert np.abs(future[:, :, 1] - 40.15).max() > 1.0  # they stepped sideways by more than 0.2 m


def test_social_force_keeps_standing_people_still_and_caps_speed():
    sf = SocialForceForecaster()
    still = sf.future_positions(np.array([[30.0, 30.0], [31.0, 30.0]]), np.zeros((2, 2)))
    np.testing.assert_allclose(still, np.broadcast_to([[30.0, 30.0], [31.0, 30.0]], (12, 2, 2)))
    fast = sf.future_positions(np.array([[10.0, 40.0]]), np.array([[10.0, 0.0]]))  # 5 m/s: a bad fit
    steps_px = np.diff(np.concatenate([[[10.0, 40.0]], fast[:, 0]]), axis=0)[:, 0]
    # the simulator's cap, 1.3 x the preferred speed of at most 1.8 m/s, and then relaxing to 1.8 m/s
    assert steps_px.max() <= 1.3 * 1.8 * 0.4 / 0.2 + 1e-9 and steps_px[-1] == pytest.approx(1.8 * 0.4 / 0.2, rel=0.01)


def test_social_force_heads_where_a_person_was_going_not_where_they_step_aside_to():
    # east at 1 px/frame for 6 frames, then two frames stepping north-east (avoiding someone)
    steps = [np.array([1.0, 0.0])] * 5 + [np.array([1.0, -1.0])] * 2
    walk = np.cumsum([np.array([10.0, 40.0])] + steps, axis=0)
    pts = [p[None] for p in walk]
    sf = SocialForceForecaster()
    pos, vel, _ = sf.tracks(pts)
    assert vel[0, 1] < -0.5  # the tracker's fit: mostly the last frames, heading north-east
    np.testing.assert_allclose(sf.desired_velocities(pts, pos, vel), [(walk[-1] - walk[0]) / 7], atol=1e-9)
    future = sf.future_positions(pos, vel, sf.desired_velocities(pts, pos, vel))
    drift = (future[-1, 0] - future[5, 0]) / 6  # px/frame over the last 2.4 s
    heading = (walk[-1] - walk[0]) / np.hypot(*(walk[-1] - walk[0]))
    np.testing.assert_allclose(drift / np.hypot(*drift), heading, atol=0.02)  # back on course, not north-east
    # followed back through missed frames (a coasting track): the same mean velocity
    gappy = [p.copy() for p in pts]
    gappy[-5] = gappy[-6] = np.zeros((0, 2))  # two frames missed on the straight part
    np.testing.assert_allclose(sf.desired_velocities(gappy, pos, vel), [(walk[-1] - walk[0]) / 7], atol=1e-9)
    # nobody earlier within link_px (someone new): the tracker's velocity stays
    np.testing.assert_allclose(sf.desired_velocities([np.zeros((0, 2))] * 7 + pts[-1:], pos, vel), vel)


def test_social_force_rollout_is_the_simulators_crowd_model():
    """From the simulator's true state and goals, the forecast's rollout follows the simulation
    exactly until pymunk resolves a contact (which the forecast leaves out)."""
    from crowdnav_env.scenarios import PED_RADIUS_M, SCENARIOS
    from crowdnav_env.simulation import SUBSTEP_S, SUBSTEPS_PER_FRAME, CrowdSimulation
    from crowdnav_env.social_force import rollout_positions

    sim = CrowdSimulation(SCENARIOS["crossing"](), 20, np.random.default_rng(3), np.array([6.5, -6.5]),
                          np.array([-6.5, 6.5]))
    for _ in range(5):
        sim.step_frame()
    out = np.empty((4, 20, 2))
    rollout_positions(sim.pos.copy(), sim.vel.copy(), sim.goal.copy(), sim.v_pref.copy(), sim.walls, PED_RADIUS_M,
                      SUBSTEP_S, SUBSTEPS_PER_FRAME, out)
    for k in range(4):
        np.testing.assert_allclose(sim.step_frame()[-1], out[k], atol=1e-6)


@pytest.mark.parametrize("bad", [{"metres_per_px": 0.0}, {"max_speed_mps": 0.0}, {"still_mps": -0.1}, {"link_px": 0.0}])
def test_social_force_rejects_bad_settings(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        SocialForceForecaster(**bad)


def test_social_force_rejects_bad_tracker_settings():
    with pytest.raises(ValueError, match="coast_frames"):
        SocialForceForecaster(coast_frames=-1)
