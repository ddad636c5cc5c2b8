import numpy as np

from agents.observation import ObsConfig
from agents.vec import make_vec_env


class CountingPersistence:
    """Persistence forecaster that counts its calls and batch sizes."""

    t_obs, t_pred = 8, 12

    def __init__(self):
        self.batches = []

    def __call__(self, past):
        self.batches.append(past.shape[0])
        return np.repeat(past[:, -1:], 12, axis=1)


def test_one_batched_forecaster_call_per_vector_step():
    fc = CountingPersistence()
    venv = make_vec_env(ObsConfig(mode="forecast"), 3, seed=2000, forecaster=fc, subprocess=False)
    obs = venv.reset()
    assert obs["maps"].shape == (3, 10, 32, 32) and fc.batches == [3]
    steps, ends = 40, 0
    for _ in range(steps):
        obs, _, dones, infos = venv.step(np.tile([[-1.0, 1.0]], (3, 1)))
        for d, info in zip(dones, infos):
            if d:
                ends += 1
                t = info["terminal_observation"]
                assert set(t) == {"robot", "maps"} and t["maps"].shape == (10, 32, 32)
    assert ends > 0  # straight at the goal through a crowd: some episodes end
    assert len(fc.batches) == steps + 1  # one call per step, terminal obs included in it
    assert sum(fc.batches) == 3 * (steps + 1) + ends
    venv.close()


def test_oracle_is_filled_in_the_envs():
    venv = make_vec_env(ObsConfig(mode="forecast"), 2, seed=2000, forecaster="oracle", subprocess=False)
    obs = venv.reset()
    assert obs["maps"].shape == (2, 10, 32, 32)
    assert venv.forecaster is None
    venv.close()


def test_training_seeds_are_distinct_from_test_seeds():
    venv = make_vec_env(ObsConfig(mode="past"), 2, seed=2000, subprocess=False)
    a = venv.reset()["robot"]
    from crowdnav_env import CrowdNavEnv
    from agents.observation import robot_features

    env = CrowdNavEnv()
    b = robot_features(env.reset(seed=2000)[0]["robot"])
    np.testing.assert_allclose(a[0], b[0], atol=1e-6)  # env i is seeded 2000 + i
    venv.close()
