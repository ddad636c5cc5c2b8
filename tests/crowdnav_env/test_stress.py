import numpy as np
import pytest

from crowdnav_env import SCENARIOS, CrowdNavEnv


def _stress(total_steps):
    import psutil

    proc = psutil.Process()
    rng = np.random.default_rng(0)
    envs = [CrowdNavEnv(scenario=s, miss_rate=0.2, miss_mode=m)
            for s in sorted(SCENARIOS) for m in ("iid", "track", "occlusion")]
    for k, e in enumerate(envs):
        e.reset(seed=k)
    rss = []
    per_env = total_steps // len(envs)
    for chunk in range(10):
        for e in envs:
            for _ in range(per_env // 10):
                obs, r, term, trunc, info = e.step(rng.uniform(-1, 1, 2))
                assert np.isfinite(r) and np.isfinite(obs["robot"]).all()
                if term or trunc:
                    assert np.isfinite(obs["density"]).all()
                    e.reset()
        rss.append(proc.memory_info().rss)
    assert rss[-1] - rss[2] < 30e6  # memory flat after warm-up


def test_random_actions_short():
    _stress(6_000)


@pytest.mark.slow
def test_random_actions_100k():
    _stress(100_000)
