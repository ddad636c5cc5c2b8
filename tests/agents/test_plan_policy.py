import json

import numpy as np
import pytest
import torch

import agents
from agents.observation import ObsConfig, adapt_single, robot_features
from agents.plan_policy import PlanFeatures, channel_times_s, n_plans, plan_obs, plan_velocities
from agents.planners import make_planner
from agents.train import main as train_main
from crowdnav_env import CrowdNavEnv


def _episode_states(n_steps=8, seed=3):
    """Raw obs (with the true future) along an oracle-planner drive."""
    env = CrowdNavEnv(forecaster="oracle")
    mpc = make_planner("forecast_mpc_oracle")
    obs, _ = env.reset(seed=seed)
    out = []
    for _ in range(n_steps):
        out.append(obs)
        obs, _, term, trunc, _ = env.step(mpc.predict(obs))
        if term or trunc:
            break
    return out, mpc


def test_features_read_the_maps_as_the_planner_does_inside_the_crop():
    cfg = ObsConfig(mode="forecast")
    features = PlanFeatures(cfg)
    states, mpc = _episode_states()
    exact = np.arange(3, 24, 4)  # samples at 0.8, 1.6, ... s: the forecast frames the policy sees
    compared = 0
    for obs in states:
        po = adapt_single(obs, cfg)
        f = features(torch.as_tensor(po["maps"][None]), torch.as_tensor(po["robot"][None]))[0].numpy()
        robot = obs["robot"].astype(np.float64)
        pos = robot[4:6]
        plans, v1 = mpc._plans(pos, pos + robot[:2])
        rho = mpc._sample(np.concatenate([obs["density"][-1][None], obs["forecast"]]), plans)
        inside = np.abs(plans - pos).max(axis=2) < 2.8  # well inside the 3.2 m half-width of the crop
        inside &= np.abs(plans).max(axis=2) < 7.8  # and the map (the planner reads the edge beyond it, the crop 0)
        sel = inside[:, exact]
        np.testing.assert_allclose(f[:, exact][sel], rho[:, exact][sel], atol=1e-4)
        compared += sel.sum()
        # goal distance at the horizon end, and the first velocity of each plan
        end = np.hypot(*(plans[:, -1] - (pos + robot[:2])).T)
        np.testing.assert_allclose(f[:, 24], end / 10.0, atol=1e-4)
        np.testing.assert_allclose(plan_velocities(np.repeat(po["robot"][None], len(v1), 0), np.arange(len(v1))),
                                   v1 * np.where((mpc._ang == 0) & (np.hypot(*robot[:2]) < 0.4),
                                                 np.hypot(*robot[:2]) / 0.4, 1.0)[:, None], atol=1e-5)
    assert compared > 1000
    assert np.max(f[:, :24]) > 0.05  # someone was in view: the comparison was not of zeros


def test_with_every_forecast_frame_all_24_samples_equal_the_planners():
    """Between the frames the policy sees, a sample reads the larger of the maps before and after it,
    as the planner does: with all 12 forecast frames every sample time is the planner's."""
    cfg = ObsConfig(mode="forecast", forecast_frames=tuple(range(12)))
    features = PlanFeatures(cfg)
    states, mpc = _episode_states(6)
    for obs in states:
        po = adapt_single(obs, cfg)
        f = features(torch.as_tensor(po["maps"][None]), torch.as_tensor(po["robot"][None]))[0].numpy()
        robot = obs["robot"].astype(np.float64)
        pos, goal = robot[4:6], robot[4:6] + robot[:2]
        plans, v1 = mpc._plans(pos, goal)
        rho = mpc._sample(np.concatenate([obs["density"][-1][None], obs["forecast"]]), plans)
        inside = (np.abs(plans - pos).max(axis=2) < 2.8) & (np.abs(plans).max(axis=2) < 7.8)
        np.testing.assert_allclose(f[:, :24][inside], rho[inside], atol=1e-4)
        gap = np.hypot(plans[..., 0] - goal[0], plans[..., 1] - goal[1])
        np.testing.assert_allclose(f[:, 25], gap.mean(axis=1) / 10.0, atol=1e-4)  # mean goal distance
        np.testing.assert_allclose(f[:, 27], np.hypot(*(v1 - robot[2:4]).T), atol=1e-4)  # change of velocity


def test_a_chosen_plan_is_driven_as_the_planner_drives_it_near_the_goal_too():
    mpc = make_planner("forecast_mpc_oracle")
    rng = np.random.default_rng(0)
    for near in (False, True):
        goal_rel = rng.normal(size=2)
        goal_rel *= (0.25 if near else 5.0) / np.hypot(*goal_rel)
        robot_raw = np.concatenate([goal_rel, [0.3, -0.2], [1.0, 2.0], [0.0, 0.0]])
        feat = robot_features(robot_raw[None])
        for k in (0, 100, 114, 216):  # a turn, a slower heading, straight at the goal at full speed, stop
            cost = np.zeros(n_plans())
            cost[k] = -1.0  # the planner's argmin forced to plan k
            mpc.reset()
            mpc.costs = lambda obs, c=cost: (c, mpc._plans(robot_raw[4:6], robot_raw[4:6] + robot_raw[:2])[1])
            want = mpc.predict({"robot": robot_raw})
            np.testing.assert_allclose(plan_velocities(feat, np.array([k]))[0], want, atol=1e-5)
    assert mpc._ang[114] == 0.0 and mpc._speed[114] == 1.0  # the plan the near-goal case slows down


def test_the_geometry_refuses_what_it_does_not_model():
    with pytest.raises(ValueError, match="v_max 1 m/s"):
        PlanFeatures(ObsConfig(mode="past", v_max_mps=1.5))


def test_past_policy_holds_the_current_map_still():
    cfg = ObsConfig(mode="past")
    features = PlanFeatures(cfg)
    assert np.all(channel_times_s(cfg) <= 0)
    (obs, *_), _ = _episode_states(1)
    po = adapt_single(obs, cfg)
    maps = torch.as_tensor(po["maps"][None])
    f = features(maps, torch.as_tensor(po["robot"][None]))[0]
    only_now = maps.clone()
    only_now[:, :3] = 0  # the older past frames are never read
    torch.testing.assert_close(features(only_now, torch.as_tensor(po["robot"][None]))[0], f)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="reads maps"):
        PlanFeatures(ObsConfig(mode="state"))
    with pytest.raises(ValueError, match="past frame 7"):
        PlanFeatures(ObsConfig(mode="past", past_frames=(1, 3, 5)))
    with pytest.raises(ValueError, match="out of range"):
        plan_velocities(np.zeros((1, 7)), np.array([n_plans()]))
    with pytest.raises(SystemExit, match="policy plans needs"):
        train_main(["--obs", "state", "--policy", "plans", "--out", "unused"])
    with pytest.raises(SystemExit, match="policy cnn_plans needs"):
        train_main(["--obs", "past", "--policy", "cnn_plans", "--algo", "sac", "--out", "unused"])
    with pytest.raises(SystemExit, match="valid: cnn, plans, cnn_plans"):
        train_main(["--obs", "past", "--policy", "mlp", "--out", "unused"])


def test_plan_policy_trains_reloads_and_predicts_identically(tmp_path):
    out = tmp_path / "plans"
    train_main(["--obs", "forecast", "--forecaster", "oracle", "--policy", "plans", "--miss-rate", "0.3",
                "--timesteps", "256", "--n-envs", "2", "--seed", "0", "--out", str(out), "--n-steps", "64",
                "--batch-size", "64", "--n-epochs", "1", "--eval-freq", "128", "--eval-episodes", "2",
                "--checkpoint-freq", "128", "--no-progress"])
    meta = json.loads((out / "final.json").read_text())
    assert meta["policy"] == "plans" and "--policy plans" in meta["command"]
    a, b = agents.load(str(out / "final.zip")), agents.load(str(out / "final.zip"))
    assert a.forecaster == "oracle" and a.plans is not None
    env = CrowdNavEnv(forecaster="oracle", miss_rate=0.3)
    obs, _ = env.reset(seed=5)
    speeds = set()
    for _ in range(5):
        act = a.predict(obs)
        np.testing.assert_array_equal(act, b.predict(obs))
        assert act.shape == (2,) and np.all(np.abs(act) <= 1.0 + 1e-6)
        speeds.add(round(float(np.hypot(*act)), 3))
        obs, *_ = env.step(act)
    # the actions are the candidates' first velocities: speeds from the MPC's set (or slowed at the goal)
    assert speeds <= {0.0, 0.35, 0.7, 1.0}
    # the policy sees per-plan features, the same ones at evaluation as in training
    po = adapt_single(obs, a.cfg)
    feats = plan_obs({k: v[None] for k, v in po.items()}, a.plans)
    assert feats["plans"].shape == (1, n_plans(), 31)


def test_shipped_plan_agents_train_with_the_plan_policy():
    from agents.ship import SHIPPED, policy_of

    plan_agents = [n for n in SHIPPED if policy_of(n) == "plans"]
    assert sorted(plan_agents) == ["dagger_own_plan_crowdmac_tracks", "dagger_own_plan_past",
                                   "dagger_own_ppo_plan_crowdmac_tracks", "dagger_own_ppo_plan_past",
                                   "dagger_plan_constant_velocity_online",
                                   "dagger_plan_crowdmac_tracks", "dagger_plan_oracle", "dagger_plan_past",
                                   "dagger_plan_social_force_fit_online",
                                   "dagger_ppo_plan_constant_velocity_online",
                                   "dagger_ppo_plan_crowdmac_tracks", "dagger_ppo_plan_oracle", "dagger_ppo_plan_past",
                                   "dagger_ppo_plan_social_force_fit_online",
                                   "ppo_plan_constant_velocity_online",
                                   "ppo_plan_crowdmac_tracks", "ppo_plan_oracle", "ppo_plan_past"]
    assert policy_of("ppo_past") == "cnn" and policy_of("dagger_ppo_cnn_plans_past") == "cnn_plans"
    from benchmarks.robustness_navigation import (DAGGER_COMPARISON, DAGGER_OWN_COMPARISON, DAGGER_OWN_PPO_COMPARISON,
                                                  DAGGER_PPO_COMPARISON, ONLINE_COMPARISONS, PLAN_COMPARISON,
                                                  POLICY_SEEDS_COMPARED)

    assert set().union(PLAN_COMPARISON, DAGGER_COMPARISON, DAGGER_PPO_COMPARISON, DAGGER_OWN_COMPARISON,
                       DAGGER_OWN_PPO_COMPARISON, *ONLINE_COMPARISONS) == set(plan_agents)
    assert set(plan_agents) <= set(POLICY_SEEDS_COMPARED)
    for stem in agents.shipped():  # PolicyAgent.load reads the policy kind from the sidecar
        if stem.startswith(("ppo_plan_", "dagger_plan_", "dagger_ppo_plan_")):
            meta = json.loads((agents.TRAINED_DIR / f"{stem}.json").read_text())
            assert meta["policy"] == "plans" and "--policy plans" in meta["command"]
            assert agents.load(stem).plans is not None
            if stem.startswith("dagger_ppo_"):  # PPO on from a DAgger student: its log and start travel along
                assert len(meta["dagger"]) == 8 and meta["init_from"].endswith("checkpoint.zip")
                assert meta["num_timesteps"] > 0 and "--dagger-rounds 0" in meta["command"]


def test_cnn_over_plans_imitates_trains_reloads_and_predicts_identically(tmp_path):
    out = tmp_path / "cnnplans"
    train_main(["--obs", "past", "--policy", "cnn_plans", "--miss-rate", "0.3", "--timesteps", "128", "--n-envs", "1",
                "--out", str(out), "--n-steps", "64", "--batch-size", "64", "--n-epochs", "1", "--eval-freq", "64",
                "--eval-episodes", "1", "--dagger-rounds", "2", "--dagger-episodes", "1", "--no-progress"])
    meta = json.loads((out / "final.json").read_text())
    assert meta["policy"] == "cnn_plans" and "--policy cnn_plans" in meta["command"] and meta["num_timesteps"] >= 128
    log = [json.loads(x) for x in (out / "dagger.jsonl").read_text().splitlines()]
    assert [r["round"] for r in log] == [0, 1] and log[0]["executed_collision"] == 0
    assert all(0.0 <= r["agree_plan"] <= r["agree_velocity"] <= 1.0 for r in log)
    a, b = agents.load(str(out / "final.zip")), agents.load(str(out / "final.zip"))
    assert a.plans is None and a.plan_actions  # the CNN reads the crops, its actions are plan indices
    assert a.model.policy.action_space.n == n_plans()
    env = CrowdNavEnv(miss_rate=0.3)
    obs, _ = env.reset(seed=5)
    speeds = set()
    for _ in range(5):
        act = a.predict(obs)
        np.testing.assert_array_equal(act, b.predict(obs))
        speeds.add(round(float(np.hypot(*act)), 3))
        obs, *_ = env.step(act)
    assert speeds <= {0.0, 0.35, 0.7, 1.0}  # the candidates' first velocities (or slowed at the goal)


def test_plan_index_wrapper_sends_the_plans_first_velocity():
    from agents.plan_policy import PlanIndexVecWrapper, PlanVecWrapper
    from agents.vec import make_vec_env

    cfg = ObsConfig(mode="past")
    venv = PlanIndexVecWrapper(make_vec_env(cfg, 1, 7, subprocess=False))
    obs = venv.reset()
    assert set(obs) == {"maps", "robot"} and venv.action_space.n == n_plans()
    sent = []
    inner_step = venv.venv.step_async
    venv.venv.step_async = lambda a: (sent.append(np.array(a)), inner_step(a))[1]
    venv.step(np.array([5]))
    np.testing.assert_array_equal(sent[0], plan_velocities(obs["robot"], np.array([5])))
    with pytest.raises(ValueError, match="out of range"):
        venv.step(np.array([n_plans()]))
    venv.close()
    features = PlanVecWrapper(make_vec_env(cfg, 1, 7, subprocess=False), cfg)
    assert features.reset()["plans"].shape == (1, n_plans(), 31)
    features.close()
