import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.observation import ObsConfig, adapt_single
from agents.vec import make_vec_env
from crowdnav_env import CrowdNavEnv


def assert_first_env_sees_what_env_shows(venv, env, cfg, steps, after_step=None):
    """The vector env's first env, reset and stepped beside ``env`` (seed 2000, the same actions),
    gives the policy what :func:`adapt_single` makes of ``env``'s observations, step by step;
    ``after_step(raw, action)`` sees each new raw observation."""
    actions = np.array([[-0.7, 0.7], [0.3, 0.2]])
    vobs = venv.reset()
    raw, _ = env.reset(seed=2000)
    for step in range(steps):
        single = adapt_single(raw, cfg)
        for k in single:
            np.testing.assert_allclose(vobs[k][0], single[k], atol=1e-6, err_msg=f"{k} step {step}")
        vobs, *_ = venv.step(actions)
        raw, *_ = env.step(actions[0])
        if after_step is not None:
            after_step(raw, actions[0])


def step_twins(venv, twin, act):
    """One step of two vector envs that must agree, their observations and terminal observations
    compared; returns how many episodes ended."""
    (a, _, dones, infos), (b, _, _, twin_infos) = venv.step(act), twin.step(act)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    for done, info, ref in zip(dones, infos, twin_infos):
        if done:
            for k in info["terminal_observation"]:
                np.testing.assert_array_equal(info["terminal_observation"][k], ref["terminal_observation"][k])
    return int(dones.sum())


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


@pytest.mark.parametrize("mode,forecaster", [("forecast", "oracle"), ("forecast", "persistence"),
                                             ("past", None), ("state", None)])
def test_vector_obs_equal_single_env_adapter(mode, forecaster):
    """Training (split adapter) and evaluation (adapt_single on raw obs) see the same input."""
    cfg = ObsConfig(mode=mode)
    venv = make_vec_env(cfg, 2, seed=2000, forecaster=forecaster, subprocess=False, miss_rate=0.3)
    env = CrowdNavEnv(forecaster=forecaster, miss_rate=0.3)
    vobs = venv.reset()
    raw, _ = env.reset(seed=2000)
    actions = np.array([[-0.7, 0.7], [0.3, 0.2]])
    for step in range(4):
        single = adapt_single(raw, cfg)
        assert set(single) == set(vobs)
        for k in single:
            np.testing.assert_allclose(vobs[k][0], single[k], atol=1e-6, err_msg=f"{k} step {step}")
        vobs, *_ = venv.step(actions)
        raw, *_ = env.step(actions[0])
    if forecaster == "oracle":
        assert venv.forecaster is None  # filled inside the envs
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


@pytest.mark.parametrize("subprocess,prefill", [(False, False), (True, False), (False, True)])
def test_crowd_pool_replays_its_crowds_and_memo_answers_revisits_exactly(subprocess, prefill):
    """The memo path (digests from the envs, maps fetched only on a miss) gives exactly the
    observations of a plain forecaster fed every sample's maps, terminal obs included; after a
    prefill with a standing robot, a robot heading for the goal finds every map already known."""
    from agents.vec import prefill_pool
    from crowdnav_env.forecasters import MemoForecaster, PersistenceForecaster

    cfg = ObsConfig(mode="forecast")
    memo = MemoForecaster(PersistenceForecaster())
    kw = dict(pool=2, pool_base=5000, miss_rate=0.3)
    pooled = make_vec_env(cfg, 2, seed=2000, forecaster=memo, subprocess=subprocess, **kw)
    reference = make_vec_env(cfg, 2, seed=2000, forecaster="persistence", subprocess=False, **kw)
    assert "digest" in pooled.venv.observation_space.spaces and "density" not in pooled.venv.observation_space.spaces
    if prefill:
        stats = prefill_pool(memo, pooled.pool_seeds, dict(miss_rate=0.3), batch=7)  # crowds 5000, 5001
        assert stats["skipped"] is None and stats["samples"] == memo.misses == 2 * 76
    a, b = pooled.reset(), reference.reset()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    seeds = set(pooled.get_attr("episode_seed"))
    ends = 0
    for _ in range(120):  # straight at the goal: episodes end and restart from the pool
        ends += step_twins(pooled, reference, np.tile([[-1.0, 1.0]], (2, 1)))
        seeds |= set(pooled.get_attr("episode_seed"))
    assert ends > 0 and seeds == {5000, 5001}
    assert memo.hits > 0 and memo.misses <= 2 * 76  # two crowds: one forecast per (crowd, step) at most
    assert pooled.maps_fetched == (0 if prefill else memo.misses)  # maps crossed the pipes for the misses only
    if prefill:
        assert memo.misses == 2 * 76
    pooled.close()
    reference.close()
    with pytest.raises(ValueError, match="pool"):
        make_vec_env(cfg, 1, seed=2000, subprocess=False, pool=-1)


@pytest.mark.parametrize("every", [2, 3])
def test_prefill_every_k_steps_fills_each_memo_with_its_own_steps(every):
    """forecast_every=K with a forecaster between: the prefill forecasts steps 0, K, 2K, ... with
    the main memo and the others with the between memo, so training on the pool fetches no maps and
    shows exactly what a plain (unremembered) route shows, terminal obs included (at K = 2 the
    truncation step, 75, is one between the forecaster's runs)."""
    from agents.vec import prefill_pool
    from crowdnav_env.baselines import ConstantVelocityForecaster
    from crowdnav_env.forecasters import MemoForecaster

    cfg = ObsConfig(mode="forecast")
    memo = MemoForecaster(ConstantVelocityForecaster())
    kw = dict(pool=2, pool_base=5000, miss_rate=0.3, forecast_every=every)
    pooled = make_vec_env(cfg, 2, seed=2000, forecaster=memo, subprocess=False,
                          forecast_between="constant_velocity_coast", **kw)
    reference = make_vec_env(cfg, 2, seed=2000, forecaster="constant_velocity", subprocess=False,
                             forecast_between="constant_velocity_coast", **kw)
    assert isinstance(pooled.between, MemoForecaster)
    env_kw = dict(miss_rate=0.3, forecast_every=every, forecast_between="constant_velocity_coast")
    stats = prefill_pool(memo, pooled.pool_seeds, env_kw, batch=7, between=pooled.between)
    due = len(range(0, 76, every))  # 76 obs per crowd (reset + 75 steps) at steps 0, K, 2K, ...
    assert stats["skipped"] is None and stats["samples"] == 2 * 76
    assert memo.misses == 2 * due and pooled.between.misses == 2 * (76 - due)
    a, b = pooled.reset(), reference.reset()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    ends = 0
    for step in range(200):
        act = np.tile([[-1.0, 1.0]], (2, 1)) if step < 100 else np.zeros((2, 2))  # then stand still: time-outs
        ends += step_twins(pooled, reference, act)
    assert ends > 0 and pooled.maps_fetched == 0
    assert memo.misses == 2 * due and pooled.between.misses == 2 * (76 - due)  # nothing new to forecast
    pooled.close()
    reference.close()
    with pytest.raises(ValueError, match="forecast_every > 1"):
        prefill_pool(memo, [5000], dict(miss_rate=0.3), between=pooled.between)


def test_prefill_skips_what_it_cannot_know_or_keep():
    from agents.vec import prefill_pool
    from crowdnav_env.forecasters import MemoForecaster, PersistenceForecaster

    memo = MemoForecaster(PersistenceForecaster())
    assert "robot" in prefill_pool(memo, [5000], dict(miss_rate=0.3, miss_mode="occlusion"))["skipped"]
    assert "robot" in prefill_pool(memo, [5000], dict(robot_visible=True))["skipped"]
    small = MemoForecaster(PersistenceForecaster(), max_bytes=10 * 12 * 80 * 80 * 4)
    assert "--forecast-memo-gb" in prefill_pool(small, [5000], {})["skipped"]
    assert memo.misses == small.misses == 0


def test_forecast_threads_apply_to_the_forecast_call_only():
    torch = pytest.importorskip("torch")
    from agents.vec import torch_threads

    before = torch.get_num_threads()
    with torch_threads(before + 1):
        assert torch.get_num_threads() == before + 1
    assert torch.get_num_threads() == before
    with torch_threads(0):  # 0: leave the setting alone
        assert torch.get_num_threads() == before

    class ThreadsSeen(CountingPersistence):
        def __call__(self, past):
            self.threads = torch.get_num_threads()
            return super().__call__(past)

    fc = ThreadsSeen()
    venv = make_vec_env(ObsConfig(mode="forecast"), 2, seed=2000, forecaster=fc, subprocess=False,
                        forecast_threads=before + 1)
    venv.reset()
    assert fc.threads == before + 1 and torch.get_num_threads() == before
    venv.close()
    from crowdnav_env.forecasters import MemoForecaster

    inner = ThreadsSeen()  # the memo path (maps fetched on request) too
    venv = make_vec_env(ObsConfig(mode="forecast"), 2, seed=2000, forecaster=MemoForecaster(inner),
                        subprocess=False, forecast_threads=before + 1)
    venv.reset()
    assert venv.maps_fetched == 2 and inner.threads == before + 1 and torch.get_num_threads() == before
    venv.close()
    with pytest.raises(ValueError, match="forecast_threads"):
        make_vec_env(ObsConfig(mode="forecast"), 1, seed=2000, forecaster=fc, subprocess=False, forecast_threads=-1)


@pytest.mark.parametrize("subprocess, remembered", [(False, True), (True, True), (False, False)])
def test_a_detection_forecaster_gets_the_points_in_training_envs(subprocess, remembered):
    """Constant velocity, remembered or given plainly (make_vec_env puts it behind a memo of 1
    byte), gets the detections through the pipes: the training obs equal the evaluation
    adapter's on CrowdNavEnv (which hands it the points), every step."""
    import warnings

    from crowdnav_env.baselines import ConstantVelocityForecaster
    from crowdnav_env.forecasters import MemoForecaster

    cfg = ObsConfig(mode="forecast")
    fc = MemoForecaster(ConstantVelocityForecaster()) if remembered else "constant_velocity"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "map peaks" warning on this route
        venv = make_vec_env(cfg, 2, seed=2000, forecaster=fc, subprocess=subprocess, miss_rate=0.3)
    env = CrowdNavEnv(forecaster="constant_velocity", miss_rate=0.3)
    assert_first_env_sees_what_env_shows(venv, env, cfg, steps=6)
    assert venv.maps_fetched == venv.forecaster.misses > 0
    if not remembered:
        assert venv.forecaster.bytes == 0  # the memo of 1 byte keeps nothing
    venv.close()


def test_a_detection_forecaster_on_maps_only_warns_it_finds_map_peaks():
    """The wrapper on envs that send whole maps (no digests) cannot give a detection forecaster the points."""
    from agents.vec import ForecastVecWrapper, SubprocAdapter

    cfg = ObsConfig(mode="forecast")
    venv = DummyVecEnv([lambda: SubprocAdapter(CrowdNavEnv(), cfg, oracle=False, send_density=True)])
    with pytest.warns(UserWarning, match="map peaks"):
        wrapped = ForecastVecWrapper(venv, cfg, "constant_velocity")
    assert wrapped.reset()["maps"].shape == (1, 10, 32, 32)
    wrapped.close()


def test_prefill_of_a_detection_forecaster_answers_training_from_the_points():
    """Prefilled from each stack's detections, the memo answers the pool's envs without asking them
    for anything, and the obs are those of CrowdNavEnv handing constant velocity its points."""
    from agents.vec import prefill_pool
    from crowdnav_env.baselines import ConstantVelocityForecaster
    from crowdnav_env.forecasters import MemoForecaster

    cfg = ObsConfig(mode="forecast")
    memo = MemoForecaster(ConstantVelocityForecaster())
    assert prefill_pool(memo, [5000], dict(miss_rate=0.3), batch=16)["samples"] == 76
    venv = make_vec_env(cfg, 1, seed=2000, forecaster=memo, subprocess=False, pool=1, pool_base=5000, miss_rate=0.3)
    env = CrowdNavEnv(forecaster="constant_velocity", miss_rate=0.3)
    vobs, (raw, _) = venv.reset(), env.reset(seed=5000)
    for step in range(5):
        single = adapt_single(raw, cfg)
        for k in single:
            np.testing.assert_allclose(vobs[k][0], single[k], atol=1e-6, err_msg=f"{k} step {step}")
        vobs, *_ = venv.step(np.array([[0.0, 0.0]]))
        raw, *_ = env.step(np.zeros(2))
    assert venv.maps_fetched == 0 and memo.misses == 76
    venv.close()


@pytest.mark.parametrize("forecaster", ["oracle", "persistence", "memo_cv"])
def test_forecast_every_k_steps_in_training_envs_equals_the_env_and_skips_the_forecaster(forecaster):
    """forecast_every=3: the vector env shows each env what CrowdNavEnv(forecast_every=3) shows
    (the last forecast moved on between runs), on all three routes (oracle in the envs, maps in
    the pipes, maps on request), and asks the forecaster only for the envs due one."""
    from crowdnav_env.baselines import ConstantVelocityForecaster
    from crowdnav_env.forecasters import MemoForecaster

    cfg = ObsConfig(mode="forecast")
    fc = MemoForecaster(ConstantVelocityForecaster()) if forecaster == "memo_cv" else forecaster
    env_fc = "constant_velocity" if forecaster == "memo_cv" else forecaster
    venv = make_vec_env(cfg, 2, seed=2000, forecaster=fc, subprocess=False, miss_rate=0.3, forecast_every=3)
    env = CrowdNavEnv(forecaster=env_fc, miss_rate=0.3, forecast_every=3)
    assert_first_env_sees_what_env_shows(venv, env, cfg, steps=8)
    if forecaster == "memo_cv":
        assert fc.misses + fc.hits == 2 * 3  # steps 0, 3, 6 of two envs
    venv.close()


def test_forecast_every_keeps_terminal_observations_on_their_own_episode():
    """Episodes end at different steps: a terminal observation between forecasts is its ending
    episode's last answer moved on, and only the envs due a forecast are in each call."""
    fc = CountingPersistence()
    cfg = ObsConfig(mode="forecast")
    venv = make_vec_env(cfg, 3, seed=2000, forecaster=fc, subprocess=False, forecast_every=4)
    venv.reset()
    env = CrowdNavEnv(forecaster="persistence", forecast_every=4)  # env 0's twin: what its terminal obs must be
    env.reset(seed=2000)
    ages = np.zeros(3, dtype=int)  # steps into each env's episode
    ends = twin_ends = 0
    for _ in range(40):
        n_before = len(fc.batches)
        action = np.array([-1.0, 1.0])
        _, _, dones, infos = venv.step(np.tile(action, (3, 1)))
        raw, _, term, trunc, _ = env.step(action)
        assert dones[0] == (term or trunc)
        if dones[0]:
            twin_ends += 1
            want = adapt_single(raw, cfg)["maps"]  # the ending episode's last forecast, moved on
            np.testing.assert_allclose(infos[0]["terminal_observation"]["maps"], want, atol=1e-6)
            env.reset()
        ages += 1
        due = int(((ages % 4 == 0) & ~dones).sum()) + int(dones.sum())  # a new episode starts at step 0
        due += sum(1 for d, a in zip(dones, ages) if d and a % 4 == 0)  # a terminal obs that fell due
        assert sum(fc.batches[n_before:]) == due
        for i in np.flatnonzero(dones):
            ends += 1
            assert infos[i]["terminal_observation"]["maps"].shape == (10, 32, 32)
        ages[dones] = 0
    assert ends > 0 and twin_ends > 0
    venv.close()


@pytest.mark.parametrize("forecaster, between", [("persistence", "persistence"), ("memo_cv", "constant_velocity_coast"),
                                                 ("memo_persistence", "constant_velocity_coast"),
                                                 ("persistence", "constant_velocity_coast")])
def test_forecast_between_in_training_envs_equals_the_env(forecaster, between):
    """forecast_between: the cheaper forecaster fused in between runs gives each env what
    CrowdNavEnv(forecast_every=3, forecast_between=...) gives, on the maps route and on maps on
    request (where the envs then send their detections, also for a main forecaster that reads none, and
    for a plain one whose between forecaster reads them: make_vec_env routes it through a memo)."""
    from crowdnav_env.baselines import ConstantVelocityForecaster
    from crowdnav_env.forecasters import MemoForecaster, PersistenceForecaster

    cfg = ObsConfig(mode="forecast")
    fc = {"memo_cv": lambda: MemoForecaster(ConstantVelocityForecaster()),
          "memo_persistence": lambda: MemoForecaster(PersistenceForecaster())}.get(forecaster, lambda: forecaster)()
    env_fc = {"memo_cv": "constant_velocity", "memo_persistence": "persistence"}.get(forecaster, forecaster)
    venv = make_vec_env(cfg, 2, seed=2000, forecaster=fc, subprocess=False, miss_rate=0.3, forecast_every=3,
                        forecast_between=between)
    env = CrowdNavEnv(forecaster=env_fc, miss_rate=0.3, forecast_every=3, forecast_between=between)
    plain = CrowdNavEnv(forecaster=env_fc, miss_rate=0.3, forecast_every=3)
    plain.reset(seed=2000)
    fused = []  # whether each step's fused forecast differs from the plain env's

    def also_plain(raw, action):
        fused.append(not np.array_equal(raw["forecast"], plain.step(action)[0]["forecast"]))

    assert_first_env_sees_what_env_shows(venv, env, cfg, steps=8, after_step=also_plain)
    assert any(fused)  # the cheaper forecaster changed something
    venv.close()
    with pytest.raises(ValueError, match="forecast_every > 1"):
        make_vec_env(cfg, 1, seed=2000, forecaster="persistence", subprocess=False, forecast_between="persistence")


def test_oracle_every_k_steps_with_a_visible_robot_is_refused():
    """The training envs' oracle moves on the future simulated now, which only equals
    CrowdNavEnv's (the one simulated at the last forecast) while the crowd ignores the robot."""
    with pytest.raises(ValueError, match="robot_visible"):
        make_vec_env(ObsConfig(mode="forecast"), 1, seed=2000, forecaster="oracle", subprocess=False,
                     forecast_every=3, robot_visible=True)
