"""DAgger initialisation: labels come from the teacher, the fit moves the policy toward them."""

import json

import numpy as np
import pytest
import torch

from agents.imitation import (DaggerConfig, _teacher_obs, check_teacher, collect, dagger_env_forecaster, fit,
                              plan_agreement)
from agents.observation import ObsConfig
from agents.planners import make_planner
from agents.train import main as train_main
from crowdnav_env import CrowdNavEnv


def test_collect_labels_every_state_with_the_teacher():
    env = CrowdNavEnv(miss_rate=0.3)
    teacher = make_planner("forecast_mpc_oracle")
    cfg = ObsConfig(mode="past")
    calls = []

    def student(o):
        calls.append(1)
        return np.zeros(2, np.float32)  # a student that never moves

    rng = np.random.default_rng(0)
    obs, act, ret, outcomes = collect(student, cfg, env, teacher, [2000], 1.0, rng, 0.99, progress=False)
    n = len(act)
    assert obs["maps"].shape == (n, 4, 32, 32) and obs["robot"].shape == (n, 7) and ret.shape == (n,)
    assert len(calls) == n and sum(outcomes.values()) == 1
    assert np.abs(act).max() > 0.1  # the teacher wants to move even though the student stands still
    # round 0 (teacher only) on the same seed reaches the goal without collision
    _, act0, _, out0 = collect(student, cfg, env, teacher, [2000], 0.0, rng, 0.99, progress=False)
    assert out0["collision"] == 0 and len(calls) == n


def test_fit_reduces_the_imitation_loss(tmp_path):
    from stable_baselines3 import PPO

    from agents.policies import CrowdCNN
    from agents.vec import make_vec_env

    cfg = ObsConfig(mode="past")
    venv = make_vec_env(cfg, 1, 0, subprocess=False)
    model = PPO("MultiInputPolicy", venv, n_steps=64, policy_kwargs=dict(features_extractor_class=CrowdCNN),
                device="cpu", seed=0)
    rng = np.random.default_rng(1)
    obs = {"robot": rng.normal(size=(64, 7)).astype(np.float32),
           "maps": rng.random((64, 4, 32, 32)).astype(np.float32)}
    act = np.tanh(obs["robot"][:, :2]).astype(np.float32)
    ret = rng.normal(size=64).astype(np.float32)
    gen = torch.Generator().manual_seed(0)
    first = fit(model.policy, obs, act, ret, DaggerConfig(epochs=1), gen)
    last = fit(model.policy, obs, act, ret, DaggerConfig(epochs=30), gen)
    assert last < 0.5 * first
    venv.close()


def test_train_cli_with_dagger(tmp_path):
    out = tmp_path / "dag"
    train_main(["--obs", "past", "--miss-rate", "0.3", "--timesteps", "128", "--n-envs", "1", "--out", str(out),
                "--n-steps", "64", "--batch-size", "64", "--n-epochs", "1", "--eval-freq", "64",
                "--eval-episodes", "1", "--dagger-rounds", "2", "--dagger-episodes", "1", "--no-progress"])
    log = [json.loads(x) for x in (out / "dagger.jsonl").read_text().splitlines()]
    assert [r["round"] for r in log] == [0, 1] and log[1]["samples"] > log[0]["samples"]
    evals = [json.loads(x) for x in (out / "evaluations.jsonl").read_text().splitlines()]
    assert evals[0]["timesteps"] == 0  # the imitated policy is validated before PPO starts
    assert (out / "best.zip").exists() and (out / "final.zip").exists()


def test_plan_labels_are_the_teachers_chosen_plan():
    from agents.plan_policy import PlanFeatures, n_plans, plan_velocities

    env = CrowdNavEnv(forecaster="oracle", miss_rate=0.3)
    teacher = make_planner("forecast_mpc_oracle")
    cfg = ObsConfig(mode="forecast")
    features = PlanFeatures(cfg)
    executed = []

    def student(o):  # one fixed plan (165 degrees off the goal, full speed), whatever the teacher says
        a = plan_velocities(o["robot"][None], np.array([n_plans() - 2]))[0]
        executed.append(a)
        return a

    rng = np.random.default_rng(0)
    obs, labels, ret, outcomes = collect(student, cfg, env, teacher, [2001], 1.0, rng, 0.99, progress=False,
                                         plans=features)
    n = len(labels)
    assert labels.dtype == np.int64 and obs["plans"].shape == (n, n_plans(), 31) and ret.shape == (n,)
    assert labels.min() >= 0 and labels.max() < n_plans() and len(set(labels.tolist())) > 1
    assert len(executed) == n and sum(outcomes.values()) == 1
    np.testing.assert_allclose(teacher._last, executed[-1])  # its smoothness reference: what was driven
    # the label is predict()'s own choice: the index drives the robot as the teacher's action does
    t2 = make_planner("forecast_mpc_oracle")
    o, _ = env.reset(seed=2001)
    k, act = t2.choose({**o, "forecast": env.true_future()})
    t3 = make_planner("forecast_mpc_oracle")
    np.testing.assert_array_equal(act, t3.predict({**o, "forecast": env.true_future()}))
    robot = obs["robot"][:1]
    np.testing.assert_allclose(plan_velocities(robot, np.array([k]))[0], act, atol=1e-5)


def test_plan_fit_reduces_the_cross_entropy():
    from stable_baselines3 import PPO

    from agents.plan_policy import PlanPolicy, PlanVecWrapper, n_plans
    from agents.vec import make_vec_env

    cfg = ObsConfig(mode="past")
    venv = PlanVecWrapper(make_vec_env(cfg, 1, 0, subprocess=False), cfg)
    model = PPO(PlanPolicy, venv, n_steps=64, device="cpu", seed=0)
    rng = np.random.default_rng(1)
    obs = {"plans": rng.random((64, n_plans(), 31)).astype(np.float32),
           "robot": rng.normal(size=(64, 7)).astype(np.float32)}
    obs["plans"][..., 0] *= 10.0
    labels = obs["plans"][..., 0].argmax(axis=1)  # a rule the scorer can learn: the plan with the largest feature 0
    ret = np.zeros(64, np.float32)
    gen = torch.Generator().manual_seed(0)
    before = plan_agreement(model.policy, obs, labels, batch=16)
    first = fit(model.policy, obs, labels, ret, DaggerConfig(epochs=1), gen)
    last = fit(model.policy, obs, labels, ret, DaggerConfig(epochs=200), gen)
    assert last < 0.5 * first
    after = plan_agreement(model.policy, obs, labels)
    assert before["agree_plan"] < 0.2 < 0.8 < after["agree_plan"]  # K = 217: chance is 0.5%
    assert after["agree_velocity"] >= after["agree_plan"]  # the same plan moves the robot the same way
    venv.close()


def test_train_cli_plan_policy_with_dagger(tmp_path):
    out = tmp_path / "dagplans"
    train_main(["--obs", "past", "--policy", "plans", "--miss-rate", "0.3", "--timesteps", "128", "--n-envs", "1",
                "--out", str(out), "--n-steps", "64", "--batch-size", "64", "--n-epochs", "1", "--eval-freq", "64",
                "--eval-episodes", "1", "--dagger-rounds", "2", "--dagger-episodes", "1", "--no-progress"])
    log = [json.loads(x) for x in (out / "dagger.jsonl").read_text().splitlines()]
    assert [r["round"] for r in log] == [0, 1] and log[0]["executed_collision"] == 0
    assert all(0.0 <= r["agree_plan"] <= r["agree_velocity"] <= 1.0 for r in log)
    assert json.loads((out / "final.json").read_text())["policy"] == "plans"
    assert (out / "best.zip").exists()


def test_a_teacher_on_the_students_own_input_reads_the_env_forecast():
    from crowdnav_env.forecasters import MemoForecaster, resolve_forecaster

    env = CrowdNavEnv(forecaster="persistence", miss_rate=0.3)
    own, oracle = make_planner("forecast_mpc_persistence"), make_planner("forecast_mpc_oracle")
    obs, _ = env.reset(seed=2001)
    np.testing.assert_array_equal(_teacher_obs(env, obs, own)["forecast"], obs["forecast"])
    np.testing.assert_array_equal(_teacher_obs(env, obs, oracle)["forecast"], env.true_future())
    assert not np.array_equal(obs["forecast"], env.true_future())
    # round 0 labels with the own-input teacher are its choices on the env's own observation
    _, labels, _, _ = collect(None, ObsConfig(mode="past"), env, own, [2001], 0.0, np.random.default_rng(0), 0.99,
                              progress=False)
    np.testing.assert_array_equal(labels[0], make_planner("forecast_mpc_persistence").predict(obs))
    memo = MemoForecaster(resolve_forecaster("persistence"))
    assert dagger_env_forecaster("forecast", memo, oracle) is memo.inner  # DAgger's seeds stay out of the memo
    assert dagger_env_forecaster("forecast", "oracle", own) == "oracle"
    assert dagger_env_forecaster("past", None, own) == "persistence" and dagger_env_forecaster("past", None, oracle) is None


def test_check_teacher_names_the_forecaster_that_does_not_match():
    check_teacher("forecast_mpc_crowdmac_tracks", "forecast", "crowdmac_tracks")
    check_teacher("forecast_mpc_oracle", "forecast", "crowdmac")
    check_teacher("reactive", "forecast", "crowdmac")
    check_teacher("forecast_mpc_persistence", "past", "persistence")
    with pytest.raises(ValueError, match="reads 'crowdmac_tracks' forecasts, the student's are 'crowdmac_refined'"):
        check_teacher("forecast_mpc_crowdmac_tracks", "forecast", "crowdmac_refined")
    with pytest.raises(ValueError, match="unknown forecaster 'nonsense'"):
        check_teacher("forecast_mpc_nonsense", "past", "persistence")
    with pytest.raises(ValueError, match="unknown planner 'mpc'"):
        check_teacher("mpc", "past", "persistence")
    with pytest.raises(SystemExit, match="--dagger-teacher"):
        train_main(["--obs", "forecast", "--forecaster", "persistence", "--dagger-rounds", "1",
                    "--dagger-teacher", "forecast_mpc_constant_velocity", "--timesteps", "0"])


def test_train_cli_with_an_own_input_teacher(tmp_path):
    out = tmp_path / "own"
    train_main(["--obs", "past", "--policy", "plans", "--miss-rate", "0.3", "--timesteps", "0", "--n-envs", "1",
                "--out", str(out), "--eval-freq", "0", "--dagger-rounds", "1", "--dagger-episodes", "1",
                "--dagger-teacher", "forecast_mpc_persistence", "--no-progress"])
    meta = json.loads((out / "final.json").read_text())
    assert meta["dagger"][0]["teacher"] == "forecast_mpc_persistence"
    assert "--dagger-teacher forecast_mpc_persistence" in meta["command"]


def test_soft_plan_labels_are_the_teachers_scores_with_its_pick_on_top():
    env = CrowdNavEnv(forecaster="oracle", miss_rate=0.3)
    teacher = make_planner("forecast_mpc_oracle")
    rng = np.random.default_rng(0)
    args = (None, ObsConfig(mode="past"), env, teacher, [2002], 0.0, rng, 0.99)
    _, hard, _, _ = collect(*args, progress=False, plan_labels=True)
    teacher.reset()
    _, soft, _, _ = collect(*args, progress=False, plan_labels=True, temperature=0.5)
    assert hard.dtype == np.int64 and soft.dtype == np.float32 and soft.shape == (len(hard), 217)
    np.testing.assert_allclose(soft.sum(axis=1), 1.0, rtol=1e-5)
    # the same drive: the pick is the most likely plan (or ties with it: equal plans near the goal)
    np.testing.assert_allclose(soft[np.arange(len(hard)), hard], soft.max(axis=1), rtol=1e-5)
    assert np.median((soft > 1e-3).sum(axis=1)) > 1  # and others share the mass
    _, colder, _, _ = collect(*args, progress=False, plan_labels=True, temperature=0.1)
    assert np.all(colder.max(axis=1) >= soft.max(axis=1) - 1e-6)
    with pytest.raises(ValueError, match="temperature"):
        collect(*args, progress=False, temperature=0.5)  # velocity labels have no plans to score
    with pytest.raises(SystemExit, match="--dagger-temperature"):
        train_main(["--obs", "past", "--dagger-temperature", "0.5", "--timesteps", "0", "--out", "unused"])


def test_cnn_over_plans_fits_soft_labels():
    from stable_baselines3 import PPO

    from agents.plan_policy import PlanIndexVecWrapper, n_plans
    from agents.policies import CrowdCNN
    from agents.vec import make_vec_env

    cfg = ObsConfig(mode="past")
    venv = PlanIndexVecWrapper(make_vec_env(cfg, 1, 0, subprocess=False))
    model = PPO("MultiInputPolicy", venv, n_steps=64, policy_kwargs=dict(features_extractor_class=CrowdCNN),
                device="cpu", seed=0)
    rng = np.random.default_rng(1)
    obs = {"robot": rng.normal(size=(64, 7)).astype(np.float32), "maps": np.zeros((64, 4, 32, 32), np.float32)}
    pick = rng.integers(0, 2, 64) * 100  # plan 0 or 100, as a square in the maps says
    obs["maps"][pick == 100, :, 10:20, 10:20] = 1.0
    target = np.zeros((64, n_plans()), np.float32)
    target[np.arange(64), pick], target[np.arange(64), pick + 1] = 0.7, 0.3
    gen = torch.Generator().manual_seed(0)
    before = plan_agreement(model.policy, obs, target)["agree_plan"]
    fit(model.policy, obs, target, np.zeros(64, np.float32), DaggerConfig(epochs=100), gen)
    assert before < 0.6 and plan_agreement(model.policy, obs, target)["agree_plan"] > 0.9
    venv.close()
