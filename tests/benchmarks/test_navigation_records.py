"""docs/records/navigation_500.json (the README's 500-episode records) and what reads it."""

import json
from pathlib import Path

import pytest

from agents.compare import compare, episodes_from_records, main as compare_main
from crowdnav_env.simulation import FRAME_S

RECORDS = Path(__file__).resolve().parents[2] / "docs/records/navigation_500.json"
KEYS = {"agent", "miss_mode", "miss_rate", "episodes", "success_rate", "collision_rate", "timeout_rate",
        "nav_time_s", "path_length_m", "min_distance_m", "discomfort_freq"}


def records():
    return json.loads(RECORDS.read_text())["records"]


def test_every_record_agrees_with_its_own_episodes():
    recs = records()
    assert len({(r["agent"], r["training_seed"], r["miss_rate"]) for r in recs}) == len(recs)
    for r in recs:
        assert KEYS <= set(r) and r["episodes"] == len(r["outcomes"]) == len(r["steps"]) == 500
        for code, key in (("S", "success_rate"), ("C", "collision_rate"), ("T", "timeout_rate")):
            assert r["outcomes"].count(code) / 500 == pytest.approx(r[key], abs=1e-12), (r["agent"], key)
            lo, hi = r[f"{key}_ci"]
            assert lo <= r[key] <= hi
        arrived = [n for c, n in zip(r["outcomes"], r["steps"]) if c == "S"]
        if arrived:
            assert sum(arrived) / len(arrived) * FRAME_S == pytest.approx(r["nav_time_s"], rel=1e-9)


def test_compare_reads_the_records(capsys):
    a = episodes_from_records(RECORDS, "ppo_crowdmac_tracks_s0:0.3")
    b = episodes_from_records(RECORDS, "ppo_past_s0:0.3")
    assert [e["seed"] for e in a] == list(range(1000, 1500))
    res = compare(a, b)
    want = {r["agent"]: r for r in records() if r["training_seed"] == 0 and r["miss_rate"] == 0.3}
    assert res["a"]["collision_rate"] == pytest.approx(want["ppo_crowdmac_tracks"]["collision_rate"])
    assert res["b"]["collision_rate"] == pytest.approx(want["ppo_past"]["collision_rate"])
    out = compare_main(["--records", str(RECORDS), "ppo_crowdmac_tracks_s0:0.3", "ppo_past_s0:0.3",
                        "forecast_mpc_crowdmac_tracks:0.3", "forecast_mpc_constant_velocity_coast:0.3"])
    assert out["pooled"] is not None and "ppo_past_s0:0.3" in capsys.readouterr().out
    with pytest.raises(ValueError, match="no record 'ppo_past_s7:0.3'; there are"):
        episodes_from_records(RECORDS, "ppo_past_s7:0.3")
    with pytest.raises(ValueError, match="expected AGENT"):
        episodes_from_records(RECORDS, "ppo_past_s0")


def test_the_figure_is_drawn(tmp_path):
    from benchmarks.plot_navigation_records import agent_order, main

    order = agent_order(records())
    assert order[0] == "forecast_mpc_oracle" and order.index("straight") < order.index("ppo_past")
    main(["--records", str(RECORDS), "--out", str(tmp_path / "n.png")])
    assert (tmp_path / "n.png").stat().st_size > 10_000


def test_compare_cli_names_a_missing_entry(capsys):
    with pytest.raises(SystemExit):
        compare_main(["--records", str(RECORDS), "ppo_past_s0:0.3", "ppo_nothing:0.3"])
    assert "no record 'ppo_nothing:0.3'" in capsys.readouterr().err
