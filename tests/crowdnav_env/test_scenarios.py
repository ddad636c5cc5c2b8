import numpy as np
import pytest

from crowdnav_env import SCENARIOS, CrowdNavEnv
from crowdnav_env.clips import simulate_frames
from crowdnav_env.scenarios import make_scenario


def _frames(name, n=60, seed=0):
    return simulate_frames(name, n, seed)


def test_registry_lists_the_design_scenarios():
    assert set(SCENARIOS) == {"circle_crossing", "square_crossing", "crossing", "corridor", "bottleneck",
                              "plaza", "eth_ucy"}
    with pytest.raises(ValueError, match="valid choices"):
        make_scenario("nope")


@pytest.mark.parametrize("name", sorted(set(SCENARIOS) - {"eth_ucy"}))
def test_pedestrians_walk_at_a_realistic_speed_and_never_overlap(name):
    frames = _frames(name)
    speeds = []
    for a, b in zip(frames[:-1], frames[1:]):
        if a.shape == b.shape:
            d = np.hypot(*(b - a).T) / 0.4
            speeds += list(d[d < 3.0])  # ignore respawn jumps
        if a.shape[0] > 1:
            dist = np.hypot(*(a[:, None] - a[None]).transpose(2, 0, 1))
            dist[np.diag_indices_from(dist)] = np.inf
            assert dist.min() > 2 * 0.3 - 0.1  # pymunk resolves contacts (bodies are slightly soft)
    assert 0.6 < np.median(speeds) < 1.6


def test_crossing_keeps_its_two_flows_going():
    frames = _frames("crossing", 200)
    assert min(len(f) for f in frames[50:]) >= 16  # continuous respawn keeps ~20 in the arena


def test_circle_crossing_starts_on_the_circle():
    from crowdnav_env.simulation import CrowdSimulation

    sc = make_scenario("circle_crossing")
    sim = CrowdSimulation(sc, 10, np.random.default_rng(0), *sc.robot_start_goal(None))
    r = np.hypot(*sim.pos.T)
    assert np.all((r > 3.0) & (r < 5.0))
    np.testing.assert_allclose(sim.goal, -sim.pos)  # antipodal goals


def test_corridor_pedestrians_stay_between_the_walls():
    for f in _frames("corridor", 100):
        assert np.all(np.abs(f[:, 1]) < 2.5)


def test_bottleneck_flow_goes_through_the_door():
    frames = _frames("bottleneck", 150)
    crossed = 0
    for a, b in zip(frames[:-1], frames[1:]):
        if a.shape == b.shape:
            through = (a[:, 0] < 0) & (b[:, 0] >= 0)
            assert np.all(np.abs(b[through, 1]) < 1.0)
            crossed += through.sum()
    assert crossed > 5


def test_plaza_people_keep_moving():
    frames = _frames("plaza", 100)
    assert np.abs(frames[-1] - frames[-10]).mean() > 1.0


def test_eth_ucy_replay_follows_the_recording():
    from crowdnav_env.replay import load_recording

    rec = load_recording("zara1")
    env = CrowdNavEnv(scenario="eth_ucy", replay_scene="zara1")
    env.reset(seed=0)
    t0 = env._crowd.t
    env.step(np.zeros(2))
    ids, xy = rec[env._crowd.t]
    got = np.sort(env._crowd.pos[env._crowd.active], axis=0)
    np.testing.assert_allclose(got, np.sort(xy, axis=0), atol=1e-6)
    assert env._crowd.t == t0 + 1


@pytest.mark.parametrize("name", ["crossing", "eth_ucy"])
def test_simulated_tracks_name_each_position_by_its_pedestrian(name):
    from crowdnav_env.clips import simulate_tracks

    frames, ids = simulate_tracks(name, 30, 3)
    assert all(np.array_equal(a, b) for a, b in zip(frames, simulate_frames(name, 30, 3)))
    steps = []
    for t in range(len(frames) - 1):
        assert len(ids[t]) == len(frames[t]) and len(set(ids[t])) == len(ids[t])
        common, i, j = np.intersect1d(ids[t], ids[t + 1], return_indices=True)
        steps += list(np.hypot(*(frames[t + 1][j] - frames[t][i]).T))
    # the same identity one frame later is the same person walking (a respawn jumps; they are rare)
    assert np.median(steps) < 1.0 and np.mean(np.asarray(steps) < 1.2) > 0.95
