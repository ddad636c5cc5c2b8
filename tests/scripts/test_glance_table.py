"""scripts/glance_table.py: the README's table at a glance, from docs/records."""

import json

import pytest

from scripts import glance_table


def test_the_readme_holds_the_table_written_from_the_records():
    assert glance_table.main(["--check"]) == 0


def test_a_row_shows_the_range_over_training_seeds(tmp_path, monkeypatch):
    recs = [{"agent": "a", "miss_mode": "iid", "miss_rate": rate, "episodes": 500, "first_seed": 1000,
             "training_seed": seed, "shipped": True, "collision_rate": c, "success_rate": 1 - c}
            for rate in (0.0, 0.3) for seed, c in ((0, 0.1 + rate), (1, 0.25 + rate))]
    recs.append({**recs[0], "training_seed": 2, "collision_rate": 0.9, "shipped": False})  # not shipped: left out
    (tmp_path / "r.json").write_text(json.dumps({"records": recs}))
    monkeypatch.setattr(glance_table, "RECORDS", tmp_path)
    monkeypatch.setattr(glance_table, "ROWS", [("agent a", "a", "r.json")])
    assert glance_table.table().splitlines()[-1] == "| agent a | `a` | 2 | 10.0–25.0% | 40.0–55.0% | 75.0–90.0% |"
    monkeypatch.setattr(glance_table, "ROWS", [("agent b", "b", "r.json")])
    with pytest.raises(ValueError, match="no shipped 500-episode record of 'b'"):
        glance_table.table()


def test_a_seed_missing_at_one_miss_rate_or_listed_twice_is_refused(tmp_path, monkeypatch):
    base = {"agent": "a", "miss_mode": "iid", "episodes": 500, "first_seed": 1000, "shipped": True,
            "collision_rate": 0.1, "success_rate": 0.9}
    monkeypatch.setattr(glance_table, "RECORDS", tmp_path)
    monkeypatch.setattr(glance_table, "ROWS", [("agent a", "a", "r.json")])
    for recs, message in (([{**base, "miss_rate": 0.0, "training_seed": s} for s in (0, 1)]
                           + [{**base, "miss_rate": 0.3, "training_seed": 0}], "other training seeds"),
                          ([{**base, "miss_rate": r, "training_seed": 0} for r in (0.0, 0.0, 0.3)], "two records")):
        (tmp_path / "r.json").write_text(json.dumps({"records": recs}))
        with pytest.raises(ValueError, match=message):
            glance_table.table()
