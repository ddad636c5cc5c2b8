import json

import numpy as np
import pytest
import torch

import agents
from agents.observation import ObsConfig, adapt_single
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
    assert sorted(plan_agents) == ["ppo_plan_crowdmac_tracks", "ppo_plan_oracle", "ppo_plan_past"]
    assert policy_of("ppo_past") == "cnn"
    from benchmarks.robustness_navigation import PLAN_COMPARISON, POLICY_SEEDS_COMPARED

    assert set(PLAN_COMPARISON) == set(plan_agents) and set(plan_agents) <= set(POLICY_SEEDS_COMPARED)
