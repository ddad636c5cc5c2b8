"""docs/records/social_force_online*.json: the online tracker's tracks moved by the fitted social force,
against the recorded planners on the same seeds (docs/navigation.md, "The online tracker's tracks moved
by the social force")."""

import pytest

from agents.compare import compare, episodes_from_records, pooled
from agents.evaluate import mcnemar_exact

from .test_navigation_records import (DAGGER_ONLINE, DAGGER_ONLINE_SECOND, DAGGER_ONLINE_SWAP, ONLINE_TRACKER,
                                      ONLINE_TRACKER_TRACK, ONLINE_TUNED, PLAN_DAGGER, RECORDS, SOCIAL_FORCE_FIT,
                                      SOCIAL_FORCE_ONLINE, records, records_of_set)
from .test_online_tracker_records import _check

SHARED = "forecast_mpc_social_force_fit_online"
TUNED = "forecast_mpc_social_force_fit_online_tuned"
ONLINE = "forecast_mpc_constant_velocity_online"
# (this planner, other planner, its records file, miss rate):
#     ((successes this only, other only), (collisions ...), collision p)
QUOTED = {
    (TUNED, f"{ONLINE}_tuned", ONLINE_TUNED, "0"): ((22, 7), (4, 19), 0.0026),
    (TUNED, f"{ONLINE}_tuned", ONLINE_TUNED, "0.3"): ((56, 33), (30, 56), 0.0067),
    (TUNED, "forecast_mpc_oracle", RECORDS, "0"): ((12, 5), (5, 4), 1.0),
    (TUNED, "forecast_mpc_oracle", RECORDS, "0.3"): ((10, 60), (60, 5), 4.9e-13),
    (TUNED, "forecast_mpc_social_force_fit_tuned", SOCIAL_FORCE_FIT, "0"): ((22, 2), (2, 16), 0.0013),
    (TUNED, "forecast_mpc_social_force_fit_tuned", SOCIAL_FORCE_FIT, "0.3"): ((149, 25), (26, 118), 3.4e-15),
    (TUNED, ONLINE, ONLINE_TRACKER, "0.5"): ((79, 69), (71, 76), 0.74),
    (SHARED, ONLINE, ONLINE_TRACKER, "0"): ((28, 14), (6, 12), 0.24),
    (SHARED, ONLINE, ONLINE_TRACKER, "0.3"): ((61, 47), (34, 63), 0.0042),
    (SHARED, ONLINE, ONLINE_TRACKER, "0.5"): ((60, 76), (77, 64), 0.31),
    (TUNED, SHARED, None, "0"): ((22, 3), (2, 6), 0.29),
}


def _pair(a: str, path_a, b: str, path_b, rate: str) -> dict:
    return compare(episodes_from_records(path_a, f"{a}:{rate}"), episodes_from_records(path_b, f"{b}:{rate}"))


def _pooled(path, mine: str, other_path, other: str, rate: str) -> dict:
    """``mine`` against ``other`` (names with ``{s}`` for the training seed), pooled over seeds 0-2."""
    return pooled([_pair(mine.format(s=seed), path, other.format(s=seed), other_path, rate) for seed in (0, 1, 2)])


def test_the_social_force_on_the_online_tracks_gives_the_quoted_rates_and_paired_tests():
    path, recs = records_of_set("social_force_online")
    want = {(SHARED, 0.0): (0.018, 0.946, 0.036), (SHARED, 0.3): (0.120, 0.822, 0.058),
            (SHARED, 0.5): (0.504, 0.478, 0.018), (TUNED, 0.0): (0.010, 0.984, 0.006),
            (TUNED, 0.3): (0.120, 0.868, 0.012), (TUNED, 0.5): (0.468, 0.530, 0.002)}
    assert set(recs) == set(want)
    for key, rates in want.items():
        r = recs[key]
        assert (r["collision_rate"], r["success_rate"], r["timeout_rate"]) == pytest.approx(rates), key
    for (me, other, other_path, rate), want in QUOTED.items():
        _check(path, rate, other, other_path or path, want, agent=me)
    # at miss 0 it arrives as often as the oracle planner (98.4% against 97.0%), and more often than the online tracker
    for other, other_path, p in (("forecast_mpc_oracle", RECORDS, 0.14), (f"{ONLINE}_tuned", ONLINE_TUNED, 0.0081)):
        assert _pair(TUNED, path, other, other_path, "0")["successes"]["p_value"] == pytest.approx(p, rel=0.06), other
    # against the tracking ceiling's rows of the online tracker's tuned planner: at 0.5 and under dropouts
    # (fewer, not significantly), and its perfect-association row at 0.3 (level)
    import json

    ceiling = json.loads(path.with_name("tracking_ceiling.json").read_text())
    for (mode, rate, variant), (a_only, b_only, p) in {("iid", 0.5, "online"): (57, 80, 0.06),
                                                       ("track", 0.3, "online"): (50, 64, 0.22),
                                                       ("iid", 0.3, "ids"): (39, 36, 0.82)}.items():
        run = next(r for r in ceiling if (r["planner"], r["seeds"], r["miss_mode"], r["miss_rate"])
                   == (f"{ONLINE}_tuned", "1000-1499", mode, rate))
        theirs = [o == "c" for o in run["variants"][variant]["outcomes"]]
        recs_here = records(path if mode == "iid" else path.with_name("social_force_online_track.json"))
        mine = next(r for r in recs_here if r["agent"] == TUNED and r["miss_rate"] == rate)["outcomes"]
        test = mcnemar_exact([o == "C" for o in mine], theirs)
        assert (test["a_only"], test["b_only"]) == (a_only, b_only), (mode, rate, variant)
        assert test["p_value"] == pytest.approx(p, rel=0.1), (mode, rate, variant)
    # at 0.3 its collisions are level with the imitation-then-PPO agents on the online tracker (each seed)
    for seed, (c_a, c_b) in {0: (39, 48), 1: (44, 61), 2: (44, 61)}.items():
        res = _pair(TUNED, path, f"dagger_ppo_plan_constant_velocity_online_s{seed}", DAGGER_ONLINE, "0.3")
        assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == (c_a, c_b)
        assert res["collisions"]["p_value"] > 0.05, seed


def test_under_dropouts_and_on_the_second_seed_set():
    path, recs = records_of_set("social_force_online_track")
    assert all(r["miss_mode"] == "track" for r in recs.values())
    assert {a: round(r["collision_rate"], 3) for (a, _), r in recs.items()} == {SHARED: 0.436, TUNED: 0.442}
    for me, (c_a, c_b, p) in {SHARED: (56, 76, 0.098), TUNED: (56, 73, 0.16)}.items():
        res = _pair(me, path, ONLINE, ONLINE_TRACKER_TRACK, "0.3")
        assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == (c_a, c_b)
        assert res["collisions"]["p_value"] == pytest.approx(p, rel=0.06)
    path, recs = records_of_set("social_force_online_second")
    assert all(r["first_seed"] == 1500 for r in recs.values())
    assert {a: round(r["collision_rate"], 3) for (a, _), r in recs.items()} == {SHARED: 0.096, TUNED: 0.098}
    for me, other, (c_a, c_b, p) in ((TUNED, f"{ONLINE}_tuned", (21, 40, 0.02)), (SHARED, ONLINE, (30, 43, 0.16))):
        res = _pair(me, path, other, DAGGER_ONLINE_SECOND, "0.3")
        assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == (c_a, c_b)
        assert res["collisions"]["p_value"] == pytest.approx(p, rel=0.06)


SWAPPED = "dagger_ppo_plan_constant_velocity_online@social_force_fit_online"


def test_the_imitation_then_ppo_agents_collide_less_on_these_forecasts_than_on_their_own():
    """Trained on the online tracker's straight lines, run on this forecast instead (--forecaster)."""
    path, _ = records_of_set("dagger_online_swap")
    assert not any(r["shipped"] for r in records(path))  # an evaluation of the shipped files, not new agents
    assert all(r["evaluated_as"].endswith("[social_force_fit_online]") for r in records(path))  # run on it
    want = {(0, 0.0): (0.022, 0.938, 0.040), (0, 0.3): (0.114, 0.828, 0.058), (1, 0.0): (0.020, 0.950, 0.030),
            (1, 0.3): (0.086, 0.884, 0.030), (2, 0.0): (0.030, 0.890, 0.080), (2, 0.3): (0.112, 0.820, 0.068)}
    got = {(r["training_seed"], r["miss_rate"]): (r["collision_rate"], r["success_rate"], r["timeout_rate"])
           for r in records(path)}
    assert set(got) == set(want)
    for key, rates in want.items():
        assert got[key] == pytest.approx(rates), key
    # pooled over the seeds: (collisions this only, other only, p) against the same agents on their own forecasts,
    # and against the planner on this forecast (the collisions level at 0.3)
    own = ("dagger_ppo_plan_constant_velocity_online_s{s}", DAGGER_ONLINE)
    planner = (TUNED, SOCIAL_FORCE_ONLINE)
    quoted = {("0", own): (30, 73, 2.7e-5), ("0.3", own): (84, 151, 1.5e-5), ("0.3", planner): (109, 133, 0.14),
              ("0", planner): (34, 13, 0.0031)}
    for (rate, (other, other_path)), (a_only, b_only, p) in quoted.items():
        pl = _pooled(path, f"{SWAPPED}_s{{s}}", other_path, other, rate)
        assert (pl["collisions"]["a_only"], pl["collisions"]["b_only"]) == (a_only, b_only), (rate, other)
        assert pl["collisions"]["p_value"] == pytest.approx(p, rel=0.1), (rate, other)
        if (rate, other) == ("0.3", TUNED):  # as often, but it arrives less often than the planner
            assert (pl["successes"]["a_only"], pl["successes"]["b_only"]) == (131, 167)
            assert pl["successes"]["p_value"] == pytest.approx(0.042, rel=0.1)


TRAINED = "dagger_ppo_plan_social_force_fit_online"
# seed: (collision, success, timeout) at miss 0 and 0.3
QUOTED_TRAINED = {0: ((0.038, 0.958, 0.004), (0.094, 0.898, 0.008)), 1: ((0.042, 0.930, 0.028), (0.110, 0.862, 0.028)),
                  2: ((0.026, 0.962, 0.012), (0.132, 0.852, 0.016))}
# (other agent of the same seed or planner, its file, rate): pooled (collisions this only, other only, p)
QUOTED_TRAINED_POOLED = {
    ("dagger_ppo_plan_constant_velocity_online_s{s}", DAGGER_ONLINE, "0.3"): (119, 174, 0.0016),
    ("dagger_ppo_plan_constant_velocity_online_s{s}", DAGGER_ONLINE, "0"): (47, 73, 0.022),
    ("dagger_ppo_plan_oracle_s{s}", PLAN_DAGGER, "0"): (48, 49, 1.0),
    ("dagger_ppo_plan_oracle_s{s}", PLAN_DAGGER, "0.3"): (159, 54, 3.4e-13),
    (f"{SWAPPED}_s{{s}}", DAGGER_ONLINE_SWAP, "0.3"): (119, 107, 0.46),
    (TUNED, SOCIAL_FORCE_ONLINE, "0.3"): (131, 143, 0.51),
    (TUNED, SOCIAL_FORCE_ONLINE, "0"): (52, 14, 2.8e-6),
}


def test_imitation_then_ppo_on_this_forecast_arrives_in_90_percent_at_miss_0():
    import agents

    path, _ = records_of_set("dagger_social_force_online")
    assert set(agents.seeds_of(TRAINED)) == {f"{TRAINED}_s{seed}" for seed in QUOTED_TRAINED}
    recs = records(path)
    assert all(r["shipped"] and r["evaluated_as"] == f"{TRAINED}_s{r['training_seed']}" for r in recs)
    for seed, by_rate in QUOTED_TRAINED.items():
        for rate, rates in zip((0.0, 0.3), by_rate):
            r = next(x for x in recs if x["training_seed"] == seed and x["miss_rate"] == rate)
            assert (r["collision_rate"], r["success_rate"], r["timeout_rate"]) == pytest.approx(rates), (seed, rate)
    assert min(QUOTED_TRAINED[s][0][1] for s in QUOTED_TRAINED) > 0.90
    for (other, other_path, rate), (a_only, b_only, p) in QUOTED_TRAINED_POOLED.items():
        pl = _pooled(path, f"{TRAINED}_s{{s}}", other_path, other, rate)["collisions"]
        assert (pl["a_only"], pl["b_only"]) == (a_only, b_only), (other, rate)
        assert pl["p_value"] == pytest.approx(p, rel=0.1), (other, rate)
