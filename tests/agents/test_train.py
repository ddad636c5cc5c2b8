import json

import numpy as np
import pytest

import agents
from agents.evaluate import evaluate
from agents.train import main as train_main, parse_args
from crowdnav_env import CrowdNavEnv


def _train(out, obs="forecast", forecaster="persistence", timesteps=256, extra=(), progress=False):
    train_main(["--obs", obs, "--forecaster", forecaster, "--miss-rate", "0.3", "--timesteps", str(timesteps),
                "--n-envs", "2", "--seed", "0", "--out", str(out), "--n-steps", "64", "--batch-size", "64",
                "--n-epochs", "1", "--eval-freq", "128", "--eval-episodes", "2", "--checkpoint-freq", "128",
                *(() if progress else ("--no-progress",)), *extra])


def test_train_cli_end_to_end_reload_and_resume(tmp_path, monkeypatch):
    out = tmp_path / "run"
    _train(out)
    for f in ("final.zip", "final.json", "checkpoint.zip", "best.zip", "best.json", "evaluations.jsonl"):
        assert (out / f).exists(), f
    assert list((out / "tb").rglob("events.out.tfevents*"))
    meta = json.loads((out / "final.json").read_text())
    assert meta["obs"]["mode"] == "forecast" and meta["forecaster"] == "persistence"
    assert meta["command"].startswith("python -m agents.train --obs forecast")
    assert meta["num_timesteps"] >= 256

    agent = agents.load(str(out / "final.zip"))
    again = agents.load(str(out / "final.zip"))
    env = CrowdNavEnv(forecaster=agent.forecaster, miss_rate=0.3)
    obs, _ = env.reset(seed=5)
    for _ in range(5):
        a, b = agent.predict(obs), again.predict(obs)
        np.testing.assert_array_equal(a, b)  # reloaded agent predicts identically
        obs, *_ = env.step(a)
    # the in-memory model and the saved one agree too
    from agents.policy_agent import PolicyAgent
    from stable_baselines3 import PPO

    live = PolicyAgent(PPO.load(str(out / "checkpoint.zip")), agent.cfg, "persistence")
    np.testing.assert_array_equal(live.predict(obs), agent.predict(obs))

    rec = evaluate(str(out / "final.zip"), 2, 0.0, seeds=[1000, 1001], progress=False)
    assert rec["episodes"] == 2

    import agents.train as train_mod

    calls = []
    seed_fn = train_mod.training_seed
    monkeypatch.setattr(train_mod, "training_seed", lambda *a: calls.append(a) or seed_fn(*a))
    (out / "checkpoint.json").unlink()  # a checkpoint copied without its sidecar still resumes
    _train(out, timesteps=384)  # resume from the checkpoint, on new training crowds
    assert json.loads((out / "final.json").read_text())["num_timesteps"] >= 384
    assert calls == [(0,), (0, meta["num_timesteps"])]


@pytest.mark.parametrize("prefill, every", [(False, 1), (True, 1), (True, 3)])
def test_crowd_pool_training_remembers_forecasts(tmp_path, prefill, every):
    extra = ("--crowd-pool", "2", "--no-subprocess") + (("--prefill-pool", "--prefill-threads", "1") if prefill else ())
    if every > 1:  # the forecaster's steps and the between forecaster's, both up front
        extra += ("--forecast-every", str(every), "--forecast-between", "constant_velocity_coast")
    _train(tmp_path / "pool", timesteps=512, extra=extra)
    memo = json.loads((tmp_path / "pool" / "final.json").read_text())["forecast_memo"]
    # 2 crowds x <= 76 steps, plus the 2 validation episodes (repeated at every check)
    assert memo["hits"] > memo["misses"] > 0
    if prefill:  # every step of both crowds forecast up front: training never asked the envs for maps
        assert memo["prefill"]["samples"] == 2 * 76 and memo["maps_fetched"] == 0
    else:
        assert memo["prefill"] is None and 0 < memo["maps_fetched"] <= memo["misses"]  # the envs sent digests
    if every > 1:  # the steps between the forecaster's runs went to the between forecaster's memo
        assert memo["between"]["misses"] == 2 * (76 - len(range(0, 76, every))) and memo["between"]["hits"] > 0
    else:
        assert "between" not in memo
    with pytest.raises(SystemExit, match="crowd-pool"):
        parse_args(["--crowd-pool", "1001"])


@pytest.mark.parametrize("pool", [0, 2])
def test_a_detection_forecaster_gets_the_points_in_training(pool):
    """With or without a pool, agents.train hands constant velocity the detections (no warning);
    without a pool through a memo that keeps nothing."""
    import warnings

    from agents.train import build
    from crowdnav_env.forecasters import MemoForecaster

    args = parse_args(["--forecaster", "constant_velocity", "--n-envs", "1", "--no-subprocess", "--crowd-pool", str(pool)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        venv, _, val_fc = build(args)
    train_fc = venv.forecaster
    assert isinstance(train_fc, MemoForecaster) and train_fc.needs_points and isinstance(val_fc, MemoForecaster)
    assert (train_fc is val_fc) == (pool > 0)
    venv.reset()
    for _ in range(3):
        venv.step(np.array([[0.5, 0.5]]))
    assert venv.maps_fetched == 4 and train_fc.misses == 4 and train_fc.bytes == (4 * 12 * 80 * 80 * 4 if pool else 0)
    venv.close()


def test_training_seed_fresh_and_resumed():
    from agents.train import training_seed

    assert [training_seed(s) for s in (0, 1)] == [2000, 3000]
    resumed = {training_seed(s, t) for s in (0, 1) for t in (5000, 10000, 15000)}
    assert len(resumed) == 6 and min(resumed) >= 10_000  # distinct, and never a validation/test seed
    assert training_seed(0, 5000) == training_seed(0, 5000)


def test_train_past_obs_dummy_vec(tmp_path):
    # with the default progress bar, which needs the agents extra's `rich` (a fresh install once lacked it)
    _train(tmp_path / "past", obs="past", extra=("--no-subprocess",), progress=True)
    assert agents.load(str(tmp_path / "past" / "final.zip")).forecaster is None


def test_help_has_docstrings(capsys):
    with pytest.raises(SystemExit):
        parse_args(["--help"])
    text = capsys.readouterr().out
    assert "what the policy sees" in text and "--miss-rate" in text and "--no-progress" in text


def test_ship_copies_best_and_load_resolves_seeds(tmp_path, monkeypatch):
    import agents.ship as ship

    trained = tmp_path / "trained"
    monkeypatch.setattr(agents, "TRAINED_DIR", trained)
    monkeypatch.setattr(ship, "TRAINED_DIR", trained)
    ship.main(["--agents", "ppo_past", "--seeds", "0", "--timesteps", "256", "--runs", str(tmp_path / "runs")])
    assert (trained / "ppo_past_s0.zip").exists() and (trained / "ppo_past_s0.json").exists()
    assert agents.seeds_of("ppo_past") == ["ppo_past_s0"] and agents.shipped() == ["ppo_past_s0"]
    agent = agents.load("ppo_past")
    assert agent.name == "ppo_past" and agent.forecaster is None


def test_ship_trains_a_dagger_agent_without_ppo_steps(tmp_path, monkeypatch):
    import agents.ship as ship

    trained = tmp_path / "trained"
    monkeypatch.setattr(agents, "TRAINED_DIR", trained)
    monkeypatch.setattr(ship, "TRAINED_DIR", trained)
    assert ship.policy_of("dagger_plan_oracle") == "plans" and ship.dagger_args("ppo_plan_oracle", 8, 80) == []
    ship.main(["--agents", "dagger_plan_oracle", "--seeds", "0", "--dagger-rounds", "1", "--dagger-episodes", "1",
               "--eval-episodes", "1", "--runs", str(tmp_path / "runs")])
    meta = json.loads((trained / "dagger_plan_oracle_s0.json").read_text())
    assert meta["num_timesteps"] == 0 and meta["policy"] == "plans" and len(meta["dagger"]) == 1
    assert "--dagger-rounds 1" in meta["command"] and "--timesteps 0" in meta["command"]
    assert agents.load("dagger_plan_oracle").plans is not None


def test_ship_trains_dagger_then_ppo_from_the_dagger_checkpoint(tmp_path, monkeypatch):
    import agents.ship as ship

    trained = tmp_path / "trained"
    monkeypatch.setattr(agents, "TRAINED_DIR", trained)
    monkeypatch.setattr(ship, "TRAINED_DIR", trained)
    assert ship.imitation_stage("dagger_ppo_plan_oracle") == "dagger_plan_oracle" and ship.imitation_stage("ppo_past") is None
    assert ship.dagger_args("dagger_ppo_plan_oracle", 8, 80) == [] and ship.policy_of("dagger_ppo_plan_past") == "plans"
    assert ship.imitation_stage("dagger_own_ppo_plan_past") == "dagger_own_plan_past"
    assert ship.dagger_args("dagger_own_plan_past", 8, 80)[-2:] == ["--dagger-teacher", "forecast_mpc_persistence"]
    assert ship.teacher_of("dagger_own_plan_crowdmac_tracks") == "forecast_mpc_crowdmac_tracks"
    assert ship.teacher_of("dagger_plan_crowdmac_tracks") == "forecast_mpc_oracle"
    assert ship.imitation_stage("dagger_soft_ppo_cnn_plans_past") == "dagger_soft_cnn_plans_past"
    soft = ship.dagger_args("dagger_soft_cnn_plans_past", 8, 80)
    assert soft[-2:] == ["--dagger-temperature", str(ship.SOFT_TEMPERATURE_M)] and "forecast_mpc_oracle" in soft
    assert "--dagger-temperature" not in ship.dagger_args("dagger_cnn_plans_past", 8, 80)
    assert ship.policy_of("dagger_soft_ppo_cnn_plans_oracle") == "cnn_plans"
    runs = tmp_path / "runs"
    ship.main(["--agents", "dagger_ppo_plan_oracle", "--seeds", "0", "--dagger-rounds", "1", "--dagger-episodes", "1",
               "--timesteps", "256", "--eval-freq", "0", "--runs", str(runs)])
    first = json.loads((runs / "dagger_plan_oracle_s0" / "final.json").read_text())
    assert first["num_timesteps"] == 0 and len(first["dagger"]) == 1  # the DAgger stage, no PPO
    meta = json.loads((trained / "dagger_ppo_plan_oracle_s0.json").read_text())
    assert meta["num_timesteps"] >= 256 and meta["dagger"] == first["dagger"]
    assert meta["init_from"] == str(runs / "dagger_plan_oracle_s0" / "checkpoint.zip")
    assert "--init-from" in meta["command"] and "--dagger-rounds 0" in meta["command"]


def test_init_from_starts_from_the_agent_and_checks_it(tmp_path):
    import torch
    from stable_baselines3 import PPO

    first = tmp_path / "first"
    _train(first, obs="past", extra=("--no-subprocess",))
    side = json.loads((first / "final.json").read_text())
    (first / "final.json").write_text(json.dumps({**side, "dagger": [{"round": 0}]}))
    start = PPO.load(str(first / "final.zip"))
    second = tmp_path / "second"
    _train(second, obs="past", timesteps=start.num_timesteps,  # nothing left to train: the start agent itself
           extra=("--no-subprocess", "--init-from", str(first / "final.zip")))
    meta = json.loads((second / "final.json").read_text())
    assert meta["init_from"] == str(first / "final.zip") and meta["dagger"] == [{"round": 0}]
    assert meta["num_timesteps"] == start.num_timesteps
    got = PPO.load(str(second / "final.zip")).policy.state_dict()
    for key, value in start.policy.state_dict().items():
        assert torch.equal(got[key], value), key
    _train(second, obs="past", timesteps=meta["num_timesteps"] + 128,
           extra=("--no-subprocess", "--init-from", str(first / "final.zip")))  # a resume keeps both
    again = json.loads((second / "final.json").read_text())
    assert again["num_timesteps"] > start.num_timesteps and again["init_from"] == meta["init_from"] and again["dagger"] == [{"round": 0}]
    with pytest.raises(SystemExit, match="its obs is"):
        _train(tmp_path / "third", obs="forecast", extra=("--no-subprocess", "--init-from", str(first / "final.zip")))
    with pytest.raises(SystemExit, match="need a saved agent"):
        _train(tmp_path / "fourth", obs="past", extra=("--init-from", str(tmp_path / "missing.zip")))
    with pytest.raises(SystemExit, match="choose one start"):
        parse_args(["--init-from", str(first / "final.zip"), "--dagger-rounds", "2"])


def test_command_line_reproduces_the_arguments_booleans_included():
    import shlex

    from agents.train import command_line

    args = parse_args(["--obs", "past", "--timesteps", "300", "--crowd-pool", "4", "--prefill-pool", "--no-progress"])
    cmd = command_line(args)
    assert "--prefill-pool" in cmd and "--no-progress" in cmd and "--subprocess" not in cmd  # defaults stay out
    assert parse_args(shlex.split(cmd)[3:]) == args  # the recorded command parses back to the same run
    assert "--init-from" not in cmd
    started = parse_args(["--obs", "past", "--init-from", "runs/a b/checkpoint.zip"])
    assert "--init-from 'runs/a b/checkpoint.zip'" in command_line(started)
    assert parse_args(shlex.split(command_line(started))[3:]) == started


def test_forecast_every_trains_on_a_pool_and_evaluates_with_the_same_rate(tmp_path):
    """--forecast-every 3 on a pool, the coasting tracker fused in between: fewer forecasts than
    steps, the sidecar keeps the rate, and the evaluator (and a PolicyAgent loaded from it) runs the
    env's forecasters at that rate."""
    from agents.evaluate import forecast_between_of, forecast_every_of

    out = tmp_path / "every3"
    _train(out, forecaster="constant_velocity", timesteps=256,
           extra=("--crowd-pool", "2", "--no-subprocess", "--forecast-every", "3", "--eval-freq", "0",
                  "--forecast-between", "constant_velocity_coast"))
    meta = json.loads((out / "final.json").read_text())
    assert meta["forecast_every"] == 3 and "--forecast-every 3" in meta["command"]
    assert meta["forecast_between"] == "constant_velocity_coast"
    assert meta["forecast_memo"]["misses"] <= 2 * 26  # steps 0, 3, ..., 75 of two crowds
    agent = agents.load(str(out / "final.zip"))
    assert forecast_every_of(agent) == 3 and forecast_every_of(agent, 1) == 1
    assert forecast_between_of(agent) == "constant_velocity_coast"
    rec = evaluate(agent, 1, 0.3, seeds=[1000], progress=False)
    assert rec["agent"] == agent.name
    assert evaluate(agent, 1, 0.3, seeds=[1000], progress=False, forecast_every=1)["agent"].endswith("@every1")
    for bad in ("0", "13"):
        with pytest.raises(SystemExit, match="forecast-every"):
            parse_args(["--forecast-every", bad])
    assert parse_args(["--forecast-every", "2", "--crowd-pool", "2", "--prefill-pool"]).prefill_pool  # the K-th steps
    for bad in (["--forecast-every", "1"], ["--forecast-every", "3", "--obs", "past"]):
        with pytest.raises(SystemExit, match="forecast-between"):
            parse_args([*bad, "--forecast-between", "constant_velocity_coast"])
    with pytest.raises(SystemExit, match="only forecast obs"):
        parse_args(["--forecast-every", "3", "--obs", "past"])
    for name in ("nope", "oracle"):
        with pytest.raises(SystemExit, match="valid"):
            parse_args(["--obs", "forecast", "--forecaster", "persistence", "--forecast-every", "3",
                        "--forecast-between", name])
