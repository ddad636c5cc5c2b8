import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import crowdnav_env
from crowdnav_env import MISS_MODES, SCENARIOS, CrowdNavEnv


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_gymnasium_and_sb3_checkers_pass(scenario):
    check_env(CrowdNavEnv(scenario=scenario, forecaster="persistence"), skip_render_check=True)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")  # needs torch; the env does not
    sb3.check_env(CrowdNavEnv(scenario=scenario), warn=False)


def test_make_without_import_and_spaces():
    env = gym.make("crowdnav_env:CrowdNav-v0")
    obs, info = env.reset(seed=3)
    assert obs["robot"].shape == (8,) and obs["density"].shape == (8, 80, 80)
    assert obs["density"].dtype == np.float32 and "forecast" not in obs
    assert set(info) == {"is_success", "collision", "timeout", "min_distance", "num_pedestrians", "num_detected"}
    # warm-up: 8 real past maps, all different (the crowd moves)
    assert all(np.abs(obs["density"][k] - obs["density"][k + 1]).sum() > 0.1 for k in range(7))


def _rollout(seed, steps=200, **kw):
    env = CrowdNavEnv(**kw)
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [(obs, 0.0, info)]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2))
        out.append((obs, r, info))
        if term or trunc:
            obs, info = env.reset()
            out.append((obs, 0.0, info))
    return out


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
@pytest.mark.parametrize("mode", MISS_MODES)
def test_same_seed_same_episode(scenario, mode):
    kw = dict(scenario=scenario, miss_mode=mode, miss_rate=0.3, position_noise=0.05, false_positive_rate=0.5)
    a, b = _rollout(7, **kw), _rollout(7, **kw)
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b):
        assert ra == rb and ia == ib
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
    c = _rollout(8, steps=5, **kw)
    assert not np.array_equal(a[1][0]["density"], c[1][0]["density"])


@pytest.mark.parametrize("mode", MISS_MODES)
def test_maps_do_not_depend_on_the_invisible_robot(mode):
    """What paired evaluation and remembered forecasts (MemoForecaster, crowd pools) rely on; occlusion
    is the exception, because what is occluded depends on where the robot stands."""
    runs = []
    for actions in (np.zeros((30, 2)), np.random.default_rng(1).uniform(-1, 1, (30, 2))):
        env = CrowdNavEnv(miss_rate=0.3, miss_mode=mode, position_noise=0.05, false_positive_rate=0.5)
        obs, _ = env.reset(seed=7)
        maps = [obs["density"][-1]]
        for a in actions:
            obs, _, term, trunc, _ = env.step(a.astype(np.float32))
            maps.append(obs["density"][-1])
            if term or trunc:
                break
        runs.append(maps)
    same = all(np.array_equal(a, b) for a, b in zip(*runs))
    assert same == (mode != "occlusion") and min(map(len, runs)) > 10


def test_empirical_miss_rate_and_map_mass():
    env = CrowdNavEnv(miss_rate=0.3)
    env.reset(seed=0)
    present = detected = 0
    for i in range(2000):
        obs, _, term, trunc, info = env.step(np.zeros(2))
        present += info["num_pedestrians"]
        detected += info["num_detected"]
        assert obs["density"][-1].sum() == pytest.approx(info["num_detected"], rel=0.01, abs=1e-3)
        if term or trunc:
            env.reset()
    assert 1 - detected / present == pytest.approx(0.3, abs=0.02)


def test_reset_options_change_perception_per_episode():
    env = CrowdNavEnv()
    _, info = env.reset(seed=0, options={"miss_rate": 1.0})
    assert info["num_detected"] == 0
    _, info = env.reset(seed=0, options={"miss_rate": 0.0})
    assert info["num_detected"] == info["num_pedestrians"] > 0
    with pytest.raises(ValueError, match="miss_rate"):
        env.reset(options={"miss_rate": 2.0})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"bogus": 1})


@pytest.mark.parametrize("action", [[np.nan, 0.0], [0.0, np.inf], [1.0, -np.inf]])
def test_non_finite_actions_raise(action):
    env = CrowdNavEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN or infinite"):
        env.step(np.array(action))


@pytest.mark.parametrize("kw, needle", [
    ({"scenario": "moon"}, "valid choices"), ({"bogus": 1}, "unknown keyword"),
    ({"miss_rate": -0.1}, "miss_rate"), ({"miss_mode": "random"}, "valid choices"),
    ({"num_pedestrians": -3}, "num_pedestrians"), ({"forecaster": "crystal_ball"}, "valid choices"),
    ({"render_mode": "ansi"}, "render_mode"), ({"false_positive_rate": np.nan}, "false_positive_rate"),
    ({"forecast_every": 0}, "forecast_every"), ({"forecast_every": 2.5}, "forecast_every"),
    ({"forecast_between": "constant_velocity_coast"}, "forecast_between"),
    ({"forecaster": "persistence", "forecast_every": 2, "forecast_between": "oracle"}, "forecast_between"),
    ({"forecaster": "persistence", "forecast_between": "persistence"}, "forecast_between"),
    ({"robot_visible": "yes"}, "robot_visible"), ({"scenario": "eth_ucy", "num_pedestrians": 4}, "num_pedestrians"),
])
def test_bad_arguments_fail_at_make_time(kw, needle):
    with pytest.raises(ValueError, match=needle):
        gym.make("CrowdNav-v0", **kw)


def test_wrong_action_shape_raises():
    env = CrowdNavEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))


def test_true_future_is_what_then_happens():
    env = CrowdNavEnv(miss_rate=0.5)
    env.reset(seed=1)
    future = env.true_future(12)
    assert future.shape == (12, 80, 80)
    for k in range(12):
        env.step(np.array([0.2, 0.1]))
        np.testing.assert_allclose(env.true_density()[-1], future[k], atol=1e-6)


def test_oracle_and_persistence_forecasts_in_observation():
    env = CrowdNavEnv(forecaster="oracle")
    obs, _ = env.reset(seed=0)
    assert obs["forecast"].shape == (12, 80, 80)
    env2 = CrowdNavEnv(forecaster="persistence", miss_rate=0.3)
    obs, _ = env2.reset(seed=0)
    np.testing.assert_array_equal(obs["forecast"][5], obs["density"][-1])


def test_custom_forecaster_object_is_accepted_and_checked():
    class Zero:
        t_obs, t_pred = 8, 12

        def __call__(self, past):
            return np.zeros((past.shape[0], 12, 80, 80), np.float32)

    obs, _ = CrowdNavEnv(forecaster=Zero()).reset(seed=0)
    assert obs["forecast"].sum() == 0

    class Wrong:
        t_obs, t_pred = 4, 12

        def __call__(self, past):
            return past

    with pytest.raises(ValueError, match="t_obs"):
        CrowdNavEnv(forecaster=Wrong())


def test_visible_robot_pushes_pedestrians_and_oracle_still_works():
    env = CrowdNavEnv(robot_visible=True, forecaster="oracle", scenario="circle_crossing")
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        obs, _, term, trunc, _ = env.step(np.array([0.0, 1.0]))
        if term or trunc:
            break
    assert obs["forecast"].shape == (12, 80, 80) and np.isfinite(obs["forecast"]).all()


def test_reaching_the_goal_is_success_and_terminates():
    env = CrowdNavEnv(scenario="circle_crossing", num_pedestrians=0)
    obs, _ = env.reset(seed=0)
    for _ in range(75):
        g = obs["robot"][:2]
        obs, r, term, trunc, info = env.step(g / max(np.hypot(*g), 1e-6))
        if term or trunc:
            break
    assert info["is_success"] and term and not trunc and r == 1.0


def test_standing_still_in_a_crowd_ends_in_timeout_or_collision():
    env = CrowdNavEnv(scenario="crossing")
    env.reset(seed=0)
    for i in range(80):
        _, r, term, trunc, info = env.step(np.zeros(2))
        if term or trunc:
            break
    assert (info["collision"] and term and r == -0.25) or (info["timeout"] and trunc and i == 74)


def test_unicycle_turns_and_moves():
    env = CrowdNavEnv(kinematics="unicycle", num_pedestrians=0)
    obs, _ = env.reset(seed=0)
    h0 = np.arctan2(obs["robot"][7], obs["robot"][6])
    obs, *_ = env.step(np.array([1.0, 1.0]))
    h1 = np.arctan2(obs["robot"][7], obs["robot"][6])
    assert (h1 - h0) % (2 * np.pi) == pytest.approx(np.pi / 2 * 0.4, abs=1e-5)
    assert np.hypot(*obs["robot"][2:4]) > 0.9


def test_vector_envs_run():
    venv = gym.make_vec("CrowdNav-v0", num_envs=4)
    obs, _ = venv.reset(seed=0)
    assert obs["density"].shape == (4, 8, 80, 80)
    for _ in range(3):
        obs, *_ = venv.step(venv.action_space.sample())
    venv.close()
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    sb = make_vec_env(CrowdNavEnv, n_envs=2, vec_env_cls=SubprocVecEnv, env_kwargs={"miss_rate": 0.2})
    sb.reset()
    obs, reward, done, info = sb.step(np.zeros((2, 2), np.float32))
    assert obs["density"].shape == (2, 8, 80, 80) and reward.shape == (2,)
    sb.close()


def test_vector_forecast_is_one_batched_call():
    calls = []

    class Counting:
        t_obs, t_pred = 8, 12

        def __call__(self, past):
            calls.append(past.shape[0])
            return np.repeat(past[:, -1:], 12, axis=1)

    venv = gym.make_vec("CrowdNav-v0", num_envs=3, forecaster=Counting())
    obs, _ = venv.reset(seed=0)
    venv.step(venv.action_space.sample())
    assert calls == [3, 3] and obs["forecast"].shape == (3, 12, 80, 80)


def test_env_needs_no_torch(tmp_path):
    import subprocess
    import sys

    (tmp_path / "torch.py").write_text("raise ModuleNotFoundError('torch blocked', name='torch')\n")
    code = ("import gymnasium as gym, numpy as np, crowdnav_env, sys\n"
            "env = gym.make('CrowdNav-v0', forecaster='flow', miss_rate=0.2)\n"
            "env.reset(seed=0); env.step(np.zeros(2)); assert 'torch' not in sys.modules or sys.modules['torch'] is None\n")
    env = {"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"}
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_env_feeds_constant_velocity_the_detections():
    from crowdnav_env.baselines import ConstantVelocityForecaster

    env = CrowdNavEnv(forecaster="constant_velocity")
    obs, _ = env.reset(seed=0)
    pts = [env.grid.world_to_px(p) for p in env.detections()]
    np.testing.assert_allclose(obs["forecast"], ConstantVelocityForecaster().from_points(pts, 80, 80))
    assert obs["forecast"][0].sum() == pytest.approx(obs["density"][-1].sum(), rel=0.02)


def test_detection_ids_name_the_pedestrian_behind_each_detection():
    env = CrowdNavEnv(miss_rate=0.3, false_positive_rate=1.5)
    for read in (env.detections, env.detection_ids, env.true_positions):
        with pytest.raises(RuntimeError, match="reset"):
            read()
    env.reset(seed=3)
    for _ in range(4):
        env.step(np.zeros(2))
    pos, active = env.true_positions()
    ids, dets = env.detection_ids(), env.detections()
    assert len(ids) == len(dets) == 8
    assert any((i == -1).any() for i in ids) and any(len(i) < active.sum() for i in ids)
    last = ids[-1]
    assert len(last) == len(dets[-1]) and active[last[last >= 0]].all()
    np.testing.assert_allclose(dets[-1][last >= 0], pos[last[last >= 0]])


def test_reset_options_last_one_episode():
    env = CrowdNavEnv()
    env.reset(seed=0, options={"miss_rate": 1.0})
    _, info = env.reset(seed=0)
    assert info["num_detected"] == info["num_pedestrians"]


@pytest.mark.parametrize("kw", [{"time_limit_s": 0}, {"robot_radius_m": -1}, {"v_max_mps": np.nan},
                                {"miss_rate": True}, {"progress_reward_per_m": np.inf}])
def test_bad_numbers_are_rejected(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        CrowdNavEnv(**kw)


def test_vector_constant_velocity_matches_single_env():
    venv = gym.make_vec("CrowdNav-v0", num_envs=2, forecaster="constant_velocity")
    obs, _ = venv.reset(seed=[5, 6])
    single, _ = CrowdNavEnv(forecaster="constant_velocity").reset(seed=5)
    np.testing.assert_allclose(obs["forecast"][0], single["forecast"], atol=1e-6)
    venv = gym.make_vec("CrowdNav-v0", num_envs=1, max_episode_steps=3)
    venv.reset(seed=0)
    for _ in range(3):
        *_, trunc, _ = venv.step(np.zeros((1, 2), np.float32))
    assert trunc[0]


def test_same_episode_whether_numba_compiles_or_loads_its_cache(tmp_path):
    """The same seed gives the same pedestrians, to the bit, in a process that compiles the env's
    numba kernels and in one that loads them from the cache. (Before the nested kernels were
    inlined, a cached caller could run its fastmath callee differently: positions 1 ulp apart.)"""
    import subprocess
    import sys

    code = ("import hashlib, numpy as np\n"
            "from crowdnav_env import CrowdNavEnv\n"
            "env, h = CrowdNavEnv(scenario='crossing', miss_rate=0.3), hashlib.md5()\n"
            "for seed in (0, 1):\n"
            "    obs, _ = env.reset(seed=seed)\n"
            "    for _ in range(30):\n"
            "        g = obs['robot'][:2]\n"
            "        obs, _, term, trunc, info = env.step(g / max(1e-6, float(np.hypot(*g))))\n"
            "        h.update(np.float64(info['min_distance']).tobytes())\n"
            "        h.update(np.concatenate(env.true_future_positions(2)).tobytes())\n"
            "        if term or trunc: break\n"
            "print(h.hexdigest())\n")
    env = {"NUMBA_CACHE_DIR": str(tmp_path), "PATH": "/usr/bin:/bin"}
    runs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
            for _ in range(2)]  # the first compiles into an empty cache, the second loads it
    assert all(r.returncode == 0 for r in runs), runs[0].stderr + runs[1].stderr
    assert any(tmp_path.rglob("*.nbi")), "the first run wrote no numba cache"
    assert runs[0].stdout == runs[1].stdout


@pytest.mark.parametrize("forecaster", ["constant_velocity", "oracle"])
def test_forecast_every_moves_the_last_forecast_on_between_runs(forecaster):
    """forecast_every=3: at steps 0, 3, 6 the forecast is the every-step env's; in between it is
    that answer moved on by the steps since, its last frame repeated. The maps are never stale."""
    from crowdnav_env.forecasters import shift_forecast

    every, each = (CrowdNavEnv(forecaster=forecaster, miss_rate=0.3, forecast_every=k) for k in (3, 1))
    o3, _ = every.reset(seed=7)
    o1, _ = each.reset(seed=7)
    fresh = o1["forecast"]
    for t in range(1, 8):
        o3, *_ = every.step(np.array([0.4, 0.2], np.float32))
        o1, *_ = each.step(np.array([0.4, 0.2], np.float32))
        np.testing.assert_array_equal(o3["density"], o1["density"])
        if t % 3 == 0:
            fresh = o1["forecast"]
        np.testing.assert_array_equal(o3["forecast"], shift_forecast(fresh, t % 3))
        if t % 3:
            assert not np.array_equal(o3["forecast"], o1["forecast"])


def test_forecast_between_fuses_a_fresh_cheap_forecast_into_the_moved_on_one():
    """forecast_between: at the steps between forecaster runs the forecast is the cell-wise larger
    of the moved-on answer and the cheaper forecaster's answer on that step's maps and detections;
    at the forecaster's own steps it is that forecaster's alone."""
    from crowdnav_env.forecasters import resolve_forecaster, run_forecast

    env = CrowdNavEnv(forecaster="persistence", miss_rate=0.3, forecast_every=3,
                      forecast_between="constant_velocity_coast")
    plain = CrowdNavEnv(forecaster="persistence", miss_rate=0.3, forecast_every=3)
    coast = resolve_forecaster("constant_velocity_coast")
    obs, _ = env.reset(seed=5)
    ref, _ = plain.reset(seed=5)
    fused_any = False
    for t in range(1, 7):
        obs, *_ = env.step(np.array([0.3, -0.2], np.float32))
        ref, *_ = plain.step(np.array([0.3, -0.2], np.float32))
        if t % 3 == 0:
            np.testing.assert_array_equal(obs["forecast"], ref["forecast"])
            continue
        cheap = run_forecast(coast, obs["density"][None], [env.detections_px()])[0]
        np.testing.assert_array_equal(obs["forecast"], np.maximum(ref["forecast"], cheap))
        fused_any |= not np.array_equal(obs["forecast"], ref["forecast"])
    assert fused_any
