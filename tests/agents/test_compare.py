import json
import math

import pytest

from agents.compare import compare, load_episodes, main, pooled


def _eps(outcomes: str, steps: int = 50) -> list[dict]:
    """'csct' -> records for seeds 0.. with collision / success / timeout outcomes."""
    names = {"c": "collision", "s": "success", "t": "timeout"}
    return [{"seed": i, "outcome": names[o], "steps": steps} for i, o in enumerate(outcomes)]


def test_compare_counts_discordant_pairs_reduction_and_gap():
    a, b, o = _eps("ccssssssst"), _eps("ccccccssst"), _eps("csssssssst")  # collisions 2, 6, 1 of 10
    res = compare(a, b, o)
    assert res["n"] == 10
    assert res["a"]["collision_rate"] == pytest.approx(0.2) and res["b"]["collision_rate"] == pytest.approx(0.6)
    assert res["collisions"]["a_only"] == 0 and res["collisions"]["b_only"] == 4
    assert res["collisions"]["p_value"] == pytest.approx(2 / 16)  # two-sided binomial(4, 0.5) at 0
    assert res["successes"]["a_only"] == 4 and res["successes"]["b_only"] == 0
    assert res["collision_reduction"] == pytest.approx(4 / 6)
    assert res["gap_closed"] == pytest.approx(0.4 / 0.5)
    assert res["a"]["nav_time_s"] == pytest.approx(50 * 0.4)


def test_compare_pairs_by_seed_not_by_position():
    a = _eps("cs")
    b = list(reversed(_eps("cs")))  # same outcomes per seed, other order
    assert compare(a, b)["collisions"]["a_only"] == 0 and compare(a, b)["collisions"]["b_only"] == 0


def test_compare_nan_where_nothing_to_close_and_refuses_unpaired_runs():
    res = compare(_eps("ss"), _eps("ss"), _eps("ss"))
    assert math.isnan(res["collision_reduction"]) and math.isnan(res["gap_closed"])
    with pytest.raises(ValueError, match="not paired"):
        compare(_eps("cs"), _eps("csc"))
    with pytest.raises(ValueError, match="oracle run is not paired"):
        compare(_eps("cs"), _eps("cs"), _eps("c"))


def test_load_episodes_names_what_is_wrong(tmp_path):
    bad = tmp_path / "bad.json"
    for text, match in (("{not json", "not JSON"), ("[]", "non-empty list"), ('[{"seed": 1}]', "lacks"),
                        ('[{"seed": 1, "outcome": "crash", "steps": 3}]', "outcome 'crash'"),
                        ('[{"seed": "1", "outcome": "success", "steps": 3}]', "seeds are integers"),
                        (json.dumps(_eps("cc")[:1] * 2), "twice")):
        bad.write_text(text)
        with pytest.raises(ValueError, match=match):
            load_episodes(bad)


def test_cli_prints_and_writes_json(tmp_path, capsys):
    paths = []
    for name, outcomes in (("a", "ccsss"), ("b", "ccccs"), ("o", "sssss")):
        p = tmp_path / f"{name}.episodes.json"
        p.write_text(json.dumps(_eps(outcomes)))
        paths.append(str(p))
    res = main([paths[0], paths[1], "--oracle", paths[2], "--json", str(tmp_path / "cmp.json")])
    out = capsys.readouterr().out
    assert "5 paired episodes" in out and "a: collision 40.0%" in out and "gap to the oracle closed" in out
    assert json.loads((tmp_path / "cmp.json").read_text())["pairs"][0]["gap_closed"] == res["pairs"][0]["gap_closed"] == 0.5
    assert res["pooled"] is None
    two = main([paths[0], paths[1], paths[0], paths[2]])  # a second pair: a against the oracle's file
    assert "pooled over 2 comparisons" in capsys.readouterr().out and two["pooled"]["n"] == 10
    with pytest.raises(SystemExit):
        main([paths[0]])  # not a pair
    with pytest.raises(SystemExit):
        main([paths[0], paths[1], "--oracle", paths[2], paths[2]])  # two oracles for one pair


def test_pooled_sums_discordant_seeds_over_comparisons():
    first = compare(_eps("ccss", steps=10), _eps("cccc"))  # 0 / 2 discordant
    second = compare(_eps("cssss"), _eps("ccccs"))  # 0 / 3
    both = pooled([first, second])
    assert both["n"] == 9 and both["collisions"]["a_only"] == 0 and both["collisions"]["b_only"] == 5
    assert both["collisions"]["p_value"] == pytest.approx(2 / 32)
    assert both["a"]["collision_rate"] == pytest.approx(3 / 9) and both["b"]["collision_rate"] == pytest.approx(8 / 9)
    assert both["collision_reduction"] == pytest.approx((8 - 3) / 8)
    assert both["a"]["nav_time_s"] == pytest.approx((2 * 10 + 4 * 50) * 0.4 / 6)  # over all 6 successes
