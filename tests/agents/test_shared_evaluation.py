import json
from dataclasses import replace

import numpy as np
import pytest

import agents
from agents.evaluate import evaluate
from agents.planners import FORECAST_TUNED, SamplingMPC, StraightPlanner
from agents.shared_evaluation import evaluate_sharing_forecasts
from crowdnav_env.baselines import ConstantVelocityForecaster
from crowdnav_env.forecasters import MemoForecaster, PersistenceForecaster


class CountingPersistence(PersistenceForecaster):
    """Persistence that counts the samples it is asked to forecast."""

    def __init__(self):
        self.samples = 0

    def __call__(self, past):
        self.samples += len(past)
        return super().__call__(past)


def two_planners(forecaster):
    """Two planners that read ``forecaster`` and drive differently (so their episodes differ)."""
    return [SamplingMPC(FORECAST_TUNED, forecaster=forecaster, name="mpc_a"),
            SamplingMPC(replace(FORECAST_TUNED, speeds=(0.5,), threshold=0.9), forecaster=forecaster, name="mpc_b")]


def test_shared_forecasts_give_each_agent_its_own_episodes_and_are_computed_once():
    seeds = [1000, 1001, 1002]
    alone_fc = CountingPersistence()
    alone = [evaluate(a, episodes=3, miss_rate=0.3, seeds=seeds, progress=False, return_episodes=True)
             for a in two_planners(alone_fc)]
    shared_fc = CountingPersistence()
    shared = evaluate_sharing_forecasts(two_planners(shared_fc), episodes=3, miss_rate=0.3, seeds=seeds,
                                        progress=False)
    assert json.dumps(shared) == json.dumps(alone)  # records and episodes, bit for bit
    assert [rec["agent"] for rec, _ in shared] == ["mpc_a", "mpc_b"]
    assert alone[0][1] != alone[1][1]  # the two agents really drove differently
    # the shorter of each seed's two episodes was forecast once, not twice
    steps = np.array([[e["steps"] for e in eps] for _, eps in alone])  # (agents, seeds)
    assert shared_fc.samples == steps.max(0).sum() + len(seeds)  # + each reset's forecast
    assert alone_fc.samples == steps.sum() + 2 * len(seeds)


def test_shared_forecasts_from_points_and_of_several_forecasters_match_too():
    """A forecaster that reads the detector's points (constant velocity) is shared exactly as well,
    and agents on different forecasters can be evaluated in one call."""
    seeds = [1003, 1004]
    agents_of = lambda: two_planners("constant_velocity") + two_planners("persistence")[:1]  # noqa: E731
    alone = [evaluate(a, episodes=2, miss_rate=0.3, seeds=seeds, progress=False, return_episodes=True)
             for a in agents_of()]
    shared = evaluate_sharing_forecasts(agents_of(), episodes=2, miss_rate=0.3, seeds=seeds, progress=False)
    assert json.dumps(shared) == json.dumps(alone)


def test_each_seed_is_forgotten_after_it_is_played(monkeypatch):
    forgotten = []
    monkeypatch.setattr(MemoForecaster, "forget", lambda self: forgotten.append(self.bytes))
    evaluate_sharing_forecasts(two_planners("constant_velocity") + two_planners("persistence")[:1], episodes=2,
                               miss_rate=0.3, seeds=[1000, 1001], progress=False)
    assert len(forgotten) == 2 * 2 and all(b > 0 for b in forgotten)  # per seed, per forecaster, each holding answers


def test_crowdmac_variants_share_exactly():
    """Plain and refined CrowdMAC planners on one base model: the episodes each gets alone."""
    crowdmac = pytest.importorskip("crowdmac")
    if not (crowdmac.weights_path("sim").exists() and crowdmac.refiner_path("sim").exists()):
        pytest.skip("no shipped CrowdMAC sim weights or refiner")
    names = ["forecast_mpc", "forecast_mpc_crowdmac_refined"]
    alone = [evaluate(n, episodes=1, miss_rate=0.3, seeds=[1002], progress=False, return_episodes=True)
             for n in names]
    assert json.dumps(evaluate_sharing_forecasts(names, episodes=1, miss_rate=0.3, seeds=[1002], progress=False)) \
        == json.dumps(alone)


def test_shared_evaluation_refuses_what_it_cannot_share():
    with pytest.raises(ValueError, match="no agents"):
        evaluate_sharing_forecasts([], episodes=1)
    with pytest.raises(ValueError, match="reads no forecaster"):
        evaluate_sharing_forecasts([two_planners("persistence")[0], StraightPlanner()], episodes=1)
    with pytest.raises(ValueError, match="simulator"):
        evaluate_sharing_forecasts(two_planners("oracle"), episodes=1)
    with pytest.raises(ValueError, match="only 2 seeds"):
        evaluate_sharing_forecasts(two_planners("persistence"), episodes=3, seeds=[1, 2])


def test_memo_forget_drops_answers_but_keeps_counts():
    memo = MemoForecaster(ConstantVelocityForecaster())
    past = np.random.default_rng(0).random((2, 8, 80, 80), dtype=np.float32)
    points = [[np.zeros((0, 2))] * 8] * 2
    first = memo.forecast_with_points(past, points)
    memo.forget()
    assert memo.bytes == 0 and memo.misses == 2
    np.testing.assert_array_equal(memo.forecast_with_points(past, points), first)
    assert memo.misses == 4 and memo.hits == 0


def test_forecaster_of_reads_definitions_without_loading():
    assert agents.forecaster_of("straight") is None
    assert agents.forecaster_of("forecast_mpc") == "crowdmac"
    assert agents.forecaster_of("forecast_mpc_constant_velocity") == "constant_velocity"
    for name in agents.shipped():
        assert agents.forecaster_of(name) == agents.load(name).forecaster
    with pytest.raises(ValueError, match="unknown agent"):
        agents.forecaster_of("no_such_agent")


def test_evaluate_cli_with_several_agents_writes_one_file_each(tmp_path, capsys):
    from agents.evaluate import main

    names = ["forecast_mpc_persistence", "forecast_mpc_constant_velocity"]
    common = ["--episodes", "2", "--seeds", "1000-1001", "--miss-rate", "0.3", "--no-progress"]
    recs = main(["--agent", *names, *common, "--json", str(tmp_path / "{agent}.json"),
                 "--per-episode", str(tmp_path / "{agent}.episodes.json")])
    assert [r["agent"] for r in recs] == names
    for name, rec in zip(names, recs):
        alone = main(["--agent", name, *common, "--per-episode", str(tmp_path / "alone.json")])
        assert (tmp_path / f"{name}.json").read_text() == json.dumps(rec, indent=2) == json.dumps(alone, indent=2)
        assert (tmp_path / f"{name}.episodes.json").read_text() == (tmp_path / "alone.json").read_text()
    # two processes, each a run of the seeds with the agents sharing forecasts: the same records
    assert json.dumps(main(["--agent", *names, *common, "--workers", "2"])) == json.dumps(recs)
    for bad in (["--json", str(tmp_path / "all.json")], ["--workers", "0"], ["--forecaster", "oracle"]):
        with pytest.raises(SystemExit):
            main(["--agent", *names, *common, *bad])
    assert "{agent}" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # two saved agents named alike would overwrite each other's files
        main(["--agent", "a/best.zip", "b/best.zip", *common, "--json", str(tmp_path / "{agent}.json")])
    assert "same {agent} file" in capsys.readouterr().err
    mixed = main(["--agent", "straight", names[0], "forecast_mpc_oracle", *common])  # those that cannot share run alone
    assert [r["agent"] for r in mixed] == ["straight", names[0], "forecast_mpc_oracle"]
    assert json.dumps(mixed[1]) == json.dumps(recs[0])


def test_agents_with_their_own_forecast_rate_get_their_own_env_and_their_own_episodes():
    """An agent trained to forecast every 3 steps with the tracker between (forecast_every /
    forecast_between on the agent, as PolicyAgent reads them from its sidecar) shares nothing with
    one that forecasts every step, and gets what evaluate() gives it alone."""
    def planners():
        every, fused = two_planners("persistence")
        fused.forecast_every, fused.forecast_between = 3, "constant_velocity_coast"
        return [every, fused]

    seeds = [1000, 1001]
    alone = [evaluate(a, episodes=2, miss_rate=0.3, seeds=seeds, progress=False, return_episodes=True)
             for a in planners()]
    shared = evaluate_sharing_forecasts(planners(), episodes=2, miss_rate=0.3, seeds=seeds, progress=False)
    assert json.dumps(shared) == json.dumps(alone)
