"""The ppo part of benchmarks/speed.py: what it trains and how it turns rates into overheads."""

import pytest

pytest.importorskip("stable_baselines3")

import benchmarks.speed_forecast as speed_forecast
from benchmarks.speed_forecast import ppo_part


def test_plan_policy_throughput_runs_both_obs_modes(tmp_path):
    rates = speed_forecast.throughput(("past", "forecast"), forecaster="persistence", timesteps=256, n_envs=2,
                                 out=str(tmp_path), policy="plans")
    assert set(rates) == {"past", "forecast"}
    assert all(r > 0 for r in rates.values())


def test_ppo_part_rows_and_overheads(monkeypatch):
    calls = []
    past_rates = {"cnn": iter([400.0]), "plans": iter([200.0, 300.0])}

    def fake(modes, forecaster="persistence", crowd_pool=0, prefill_pool=False, policy="cnn", **kw):
        (mode,) = modes
        calls.append((policy, mode, forecaster if mode == "forecast" else None, crowd_pool, prefill_pool))
        if mode == "past":
            return {mode: next(past_rates[policy])}
        return {mode: 100.0 if policy == "cnn" else (20.0 if crowd_pool == 0 else 160.0)}

    monkeypatch.setattr(speed_forecast, "throughput", fake)
    res = ppo_part(forecasters=("crowdmac",), pools=(2,), plan_forecaster="crowdmac_tracks", plan_pools=(0, 4),
                   plan_repeats=2)
    assert calls == [("cnn", "past", None, 0, False), ("cnn", "forecast", "crowdmac", 0, False),
                     ("cnn", "forecast", "crowdmac", 2, False), ("cnn", "forecast", "crowdmac", 2, True),
                     ("plans", "past", None, 0, False), ("plans", "forecast", "crowdmac_tracks", 0, False),
                     ("plans", "forecast", "crowdmac_tracks", 4, False),  # round 2: past, then the pool only
                     ("plans", "past", None, 0, False), ("plans", "forecast", "crowdmac_tracks", 4, False)]
    assert res["past_steps_per_s"] == 400.0 and res["plans_past_steps_per_s"] == [200.0, 300.0]
    assert res["crowdmac"]["overhead"] == pytest.approx(3.0)  # 400 / 100 - 1
    pool = res["plans_crowdmac_tracks_pool4"]
    assert pool["overhead"] == pytest.approx([0.25, 0.875])  # each round's past over its own pooled run
    assert pool["overhead_median"] == pytest.approx(0.5625) and pool["policy"] == "plans"
    assert res["plans_crowdmac_tracks"]["overhead"] == pytest.approx([9.0])  # 200 / 20 - 1, first round only


def test_plan_rows_time_each_forecast_rate_on_the_pools(monkeypatch):
    calls = []

    def fake(modes, forecaster="persistence", crowd_pool=0, policy="cnn", forecast_every=1, **kw):
        (mode,) = modes
        calls.append((mode, crowd_pool, forecast_every))
        return {mode: 200.0 if mode == "past" else 100.0 * forecast_every}

    monkeypatch.setattr(speed_forecast, "throughput", fake)
    res = speed_forecast.plan_rows(4096, 2, "crowdmac_tracks", (0, 4), repeats=2, forecast_every=(1, 3))
    assert calls == [("past", 0, 1), ("forecast", 0, 1), ("forecast", 4, 1), ("forecast", 4, 3),
                     ("past", 0, 1), ("forecast", 4, 1), ("forecast", 4, 3)]  # new crowds: once, every step
    every3 = res["plans_crowdmac_tracks_pool4_every3"]
    assert every3["forecast_every"] == 3 and every3["overhead_median"] == pytest.approx(200 / 300 - 1)
    assert res["plans_crowdmac_tracks_pool4"]["overhead_median"] == pytest.approx(1.0)

    calls.clear()  # with a cheaper forecaster between runs: each K > 1 once more with it
    res = speed_forecast.plan_rows(4096, 2, "crowdmac_tracks", (4,), repeats=1, forecast_every=(1, 3),
                                   between="constant_velocity_coast")
    assert calls == [("past", 0, 1), ("forecast", 4, 1), ("forecast", 4, 3), ("forecast", 4, 3)]
    fused = res["plans_crowdmac_tracks_pool4_every3+constant_velocity_coast"]
    assert fused["forecast_between"] == "constant_velocity_coast" and res["plans_crowdmac_tracks_pool4_every3"]["forecast_between"] is None


def test_plan_rows_time_each_pool_prefilled_too(monkeypatch):
    calls = []

    def fake(modes, crowd_pool=0, forecast_every=1, prefill_pool=False, prefill_threads=None, **kw):
        (mode,) = modes
        calls.append((mode, crowd_pool, prefill_pool, prefill_threads))
        return {mode: 200.0 if mode == "past" else (160.0 if prefill_pool else 100.0)}

    monkeypatch.setattr(speed_forecast, "throughput", fake)
    res = speed_forecast.plan_rows(4096, 2, "crowdmac_tracks", (0, 4), repeats=1, prefill=True, prefill_threads=1)
    assert calls == [("past", 0, False, None), ("forecast", 0, False, None), ("forecast", 4, False, None),
                     ("forecast", 4, True, 1)]  # new crowds are never prefilled
    filled = res["plans_crowdmac_tracks_pool4_prefilled"]
    assert filled["prefill"] and filled["overhead_median"] == pytest.approx(0.25)
    assert not res["plans_crowdmac_tracks_pool4"]["prefill"]

    calls.clear()  # every pooled run once more prefilled: each K, with and without the between forecaster
    res = speed_forecast.plan_rows(4096, 2, "crowdmac_tracks", (4,), repeats=1, forecast_every=(1, 3),
                                   between="constant_velocity_coast", prefill=True, prefill_threads=2)
    assert [c[2:] for c in calls] == [(False, None)] * 4 + [(True, 2)] * 3
    assert res["plans_crowdmac_tracks_pool4_every3+constant_velocity_coast_prefilled"]["forecast_every"] == 3


def test_speed_cli_refuses_plan_options_that_would_time_nothing():
    from benchmarks.speed import main

    for bad in (["--plan-forecast-every", "13"], ["--plan-forecast-between", "constant_velocity_coast"],
                ["--plan-prefill", "--plan-pools", "0"]):
        with pytest.raises(SystemExit):
            main(["--part", "ppo", *bad])


def test_speed_cli_times_the_plan_policy_on_the_forecaster_named(monkeypatch):
    from benchmarks.speed import main

    seen = {}
    monkeypatch.setattr(speed_forecast, "ppo_part", lambda **kw: seen.update(kw) or {})
    main(["--part", "ppo", "--ppo-policy", "plans", "--plan-forecaster", "constant_velocity_online"])
    assert seen["plan_forecaster"] == "constant_velocity_online" and seen["policies"] == ("plans",)
    with pytest.raises(SystemExit):
        main(["--part", "ppo", "--plan-forecaster", "no_such_forecaster"])
