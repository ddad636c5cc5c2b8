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
    rates = {("cnn", "past"): 400.0, ("plans", "past"): 200.0}

    def fake(modes, forecaster="persistence", crowd_pool=0, prefill_pool=False, policy="cnn", **kw):
        (mode,) = modes
        calls.append((policy, mode, forecaster if mode == "forecast" else None, crowd_pool, prefill_pool))
        return {mode: rates.get((policy, mode), 100.0 if policy == "cnn" else 160.0)}

    monkeypatch.setattr(speed_forecast, "throughput", fake)
    res = ppo_part(forecasters=("crowdmac",), pools=(2,), plan_forecaster="crowdmac_tracks", plan_pools=(0, 4))
    assert calls == [("cnn", "past", None, 0, False), ("cnn", "forecast", "crowdmac", 0, False),
                     ("cnn", "forecast", "crowdmac", 2, False), ("cnn", "forecast", "crowdmac", 2, True),
                     ("plans", "past", None, 0, False), ("plans", "forecast", "crowdmac_tracks", 0, False),
                     ("plans", "forecast", "crowdmac_tracks", 4, False)]
    assert res["past_steps_per_s"] == 400.0 and res["plans_past_steps_per_s"] == 200.0
    assert res["crowdmac"]["overhead"] == pytest.approx(3.0)  # 400 / 100 - 1
    assert res["plans_crowdmac_tracks_pool4"]["overhead"] == pytest.approx(0.25)  # 200 / 160 - 1
    assert res["plans_crowdmac_tracks"]["policy"] == "plans"
