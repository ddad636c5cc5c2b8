"""docs/records/online_tracker*.json: the tracker run forward through the window, against the recorded
planners on the same test seeds (docs/navigation.md, "A tracker that keeps its tracks")."""

import pytest

import agents
from agents.compare import compare, episodes_from_records

from .test_navigation_records import (FORECAST_EVERY_TUNED, ONLINE_HEAD, ONLINE_TRACKER, RECORDS, SOCIAL_FORCE_FIT,
                                      TRACK_MISSES, TRACKERS_FP32, TUNED_FP32, DROPOUTS_TRACK, assert_rates,
                                      records_of_set)

ONLINE = "forecast_mpc_constant_velocity_online"
EVERY3 = "forecast_mpc_crowdmac_tracks_tuned@every3+constant_velocity_coast"
# (other planner, its records file, miss rate): ((successes online only, other only), (collisions ...), collision p)
QUOTED_IID = {
    ("forecast_mpc_crowdmac_tracks", TUNED_FP32, "0"): ((70, 23), (13, 29), 0.020),
    ("forecast_mpc_crowdmac_tracks_tuned", TUNED_FP32, "0"): ((53, 33), (12, 42), 5.2e-5),
    ("forecast_mpc_constant_velocity_coast", TRACKERS_FP32, "0"): ((42, 23), (12, 30), 0.0079),
    ("forecast_mpc_social_force_fit", SOCIAL_FORCE_FIT, "0"): ((19, 26), (11, 13), 0.84),
    ("forecast_mpc_social_force_fit_tuned", SOCIAL_FORCE_FIT, "0"): ((18, 31), (12, 16), 0.57),
    ("forecast_mpc_oracle", RECORDS, "0"): ((10, 36), (15, 4), 0.019),
    ("forecast_mpc_crowdmac_tracks", TUNED_FP32, "0.3"): ((147, 46), (49, 117), 1.3e-7),
    ("forecast_mpc_crowdmac_tracks_tuned", TUNED_FP32, "0.3"): ((123, 52), (46, 122), 3.9e-9),
    ("forecast_mpc_constant_velocity_coast", TRACKERS_FP32, "0.3"): ((165, 38), (41, 142), 3.1e-14),
    ("forecast_mpc_constant_velocity_coast_tuned", TRACKERS_FP32, "0.3"): ((133, 48), (44, 133), 1.4e-11),
    ("forecast_mpc_social_force_fit", SOCIAL_FORCE_FIT, "0.3"): ((146, 47), (51, 106), 1.4e-5),
    ("forecast_mpc_social_force_fit_tuned", SOCIAL_FORCE_FIT, "0.3"): ((134, 47), (47, 110), 5.3e-7),
    (EVERY3, FORECAST_EVERY_TUNED, "0.3"): ((135, 49), (52, 105), 2.8e-5),
    ("forecast_mpc_oracle", RECORDS, "0.3"): ((10, 97), (89, 5), 5.9e-21),
    ("reactive", RECORDS, "0.3"): ((354, 9), (8, 364), 1.8e-96),
}
QUOTED_TRACK = {
    ("forecast_mpc_crowdmac_tracks", TRACK_MISSES): ((142, 58), (60, 138), 3.0e-8),
    ("forecast_mpc_constant_velocity_coast", TRACK_MISSES): ((118, 46), (49, 109), 2.0e-6),
    ("forecast_mpc_crowdmac_tracks_dropouts", DROPOUTS_TRACK): ((134, 59), (67, 129), 1.1e-5),
    ("forecast_mpc_oracle", TRACK_MISSES): ((3, 225), (235, 2), 2.6e-67),
}


HEAD = "forecast_mpc_crowdmac_tracks_online"
QUOTED_HEAD = {
    (ONLINE, ONLINE_TRACKER, "0"): ((27, 47), (10, 15), 0.42),
    (ONLINE, ONLINE_TRACKER, "0.3"): ((54, 86), (62, 58), 0.78),
    ("forecast_mpc_crowdmac_tracks", TUNED_FP32, "0"): ((56, 29), (7, 28), 5.1e-4),
    ("forecast_mpc_crowdmac_tracks", TUNED_FP32, "0.3"): ((115, 46), (46, 110), 3.2e-7),
    ("forecast_mpc_social_force_fit", SOCIAL_FORCE_FIT, "0.3"): ((134, 67), (55, 106), 7.1e-5),
}


def _check(path, rate: str, other: str, other_path, want, agent: str = ONLINE) -> None:
    res = compare(episodes_from_records(path, f"{agent}:{rate}"), episodes_from_records(other_path, f"{other}:{rate}"))
    (s_a, s_b), (c_a, c_b), p = want
    assert (res["successes"]["a_only"], res["successes"]["b_only"]) == (s_a, s_b), (other, rate)
    assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == (c_a, c_b), (other, rate)
    assert res["collisions"]["p_value"] == pytest.approx(p, rel=0.06), (other, rate)


def _check_set(name: str, agent: str, rates: dict, quoted: dict):
    """Collector set ``name``: exactly ``agent``'s records at the quoted (collision, success, timeout)
    rates, and each quoted pair against it; returns the set's file."""
    path, recs = records_of_set(name)
    assert all(r["shipped"] for r in recs.values())  # planners: nothing to train
    assert_rates({f"{a}:{rate:g}": r for (a, rate), r in recs.items()}, {f"{agent}:{k}": v for k, v in rates.items()})
    for (other, other_path, rate), want in quoted.items():
        _check(path, rate, other, other_path, want, agent=agent)
    return path


def test_the_online_tracker_gives_the_quoted_rates_and_paired_tests():
    _check_set("online_tracker", ONLINE, {"0": (0.030, 0.918, 0.052), "0.3": (0.178, 0.794, 0.028),
                                          "0.5": (0.478, 0.510, 0.012)}, QUOTED_IID)


def test_the_online_tracker_under_persistent_dropouts():
    path = _check_set("online_tracker_track", ONLINE, {"0.3": (0.476, 0.524, 0.0)},
                      {(other, other_path, "0.3"): want for (other, other_path), want in QUOTED_TRACK.items()})
    assert all(r["miss_mode"] == "track" for r in records_of_set("online_tracker_track")[1].values())
    assert path.name == "online_tracker_track.json"


def test_crowdmac_beside_the_online_tracker_adds_caution_not_safety():
    """The tracks head fine-tuned beside the online tracker: level collisions, fewer arrivals."""
    path = _check_set("online_head_fp32", HEAD, {"0": (0.020, 0.878, 0.102), "0.3": (0.186, 0.730, 0.084)}, QUOTED_HEAD)
    res = compare(episodes_from_records(path, f"{HEAD}:0.3"), episodes_from_records(ONLINE_TRACKER, f"{ONLINE}:0.3"))
    assert res["successes"]["p_value"] == pytest.approx(0.0086, rel=0.06)


TUNED = "forecast_mpc_constant_velocity_online_tuned"
QUOTED_TUNED = {
    (ONLINE, ONLINE_TRACKER, "0"): ((31, 13), (15, 10), 0.42),
    (ONLINE, ONLINE_TRACKER, "0.3"): ((49, 35), (37, 40), 0.82),
    ("forecast_mpc_social_force_fit_tuned", SOCIAL_FORCE_FIT, "0"): ((22, 17), (17, 16), 1.0),
    ("forecast_mpc_social_force_fit_tuned", SOCIAL_FORCE_FIT, "0.3"): ((143, 42), (46, 112), 1.6e-7),
    ("forecast_mpc_crowdmac_tracks_tuned", TUNED_FP32, "0.3"): ((134, 49), (50, 129), 3.1e-9),
    ("forecast_mpc_constant_velocity_coast_tuned", TRACKERS_FP32, "0.3"): ((137, 38), (39, 131), 7.9e-13),
    (HEAD, ONLINE_HEAD, "0.3"): ((97, 51), (59, 66), 0.59),
    ("forecast_mpc_oracle", RECORDS, "0"): ((15, 23), (20, 4), 0.0015),
}


def test_the_online_tracker_with_its_own_caution_arrives_as_often_as_the_oracle_planner():
    path = _check_set("online_tracker_tuned", TUNED, {"0": (0.040, 0.954, 0.006), "0.3": (0.172, 0.822, 0.006)},
                      QUOTED_TUNED)
    # the quoted success tests: against the shared setting at 0, and against the oracle planner at 0
    for other, other_path, p in ((ONLINE, ONLINE_TRACKER, 0.0096), ("forecast_mpc_oracle", RECORDS, 0.26)):
        res = compare(episodes_from_records(path, f"{TUNED}:0"), episodes_from_records(other_path, f"{other}:0"))
        assert res["successes"]["p_value"] == pytest.approx(p, rel=0.06), other


PLAN_ONLINE = "ppo_plan_constant_velocity_online"
# seed: (collision, success, timeout) at miss 0 and 0.3; collisions this only / ppo_plan_past only / ppo_plan_crowdmac_tracks
QUOTED_PLAN = {0: ((0.190, 0.718, 0.092), (0.262, 0.672, 0.066), ((3, 379), (61, 86)), ((4, 358), (66, 145))),
               1: ((0.220, 0.700, 0.080), (0.274, 0.642, 0.084), ((2, 376), (75, 93)), ((3, 352), (57, 143))),
               2: ((0.190, 0.670, 0.140), (0.242, 0.654, 0.104), ((4, 370), (51, 101)), ((2, 357), (54, 135)))}


def test_ppo_on_the_online_trackers_forecasts_closes_most_of_the_gap_to_the_oracle():
    from .test_navigation_records import PLAN_POLICY, records

    path, recs = records_of_set("plan_online")
    assert all(r["shipped"] for r in recs.values())
    assert set(agents.seeds_of(PLAN_ONLINE)) == {f"{PLAN_ONLINE}_s{seed}" for seed in QUOTED_PLAN}
    by_cell = {}
    for seed, (m0, m3, pairs0, pairs3) in QUOTED_PLAN.items():
        for rate, rates, pairs in (("0", m0, pairs0), ("0.3", m3, pairs3)):
            r = next(x for x in records(path) if x["training_seed"] == seed and f"{x['miss_rate']:g}" == rate)
            assert (r["collision_rate"], r["success_rate"], r["timeout_rate"]) == pytest.approx(rates), (seed, rate)
            a = episodes_from_records(path, f"{PLAN_ONLINE}_s{seed}:{rate}")
            for other, want in zip(("ppo_plan_past", "ppo_plan_crowdmac_tracks"), pairs):
                res = compare(a, episodes_from_records(PLAN_POLICY, f"{other}_s{seed}:{rate}"))
                assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == want, (seed, rate, other)
                by_cell.setdefault((other, rate), []).append(res)
    from agents.compare import pooled

    # pooled over the seeds, against PPO on CrowdMAC + tracker: 23.7% / 38.7% fewer collisions
    for rate, (a_only, b_only, p, cut) in {"0": (187, 280, 2e-5, 0.237), "0.3": (177, 423, 3.4e-24, 0.387)}.items():
        res = pooled(by_cell[("ppo_plan_crowdmac_tracks", rate)])
        assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == (a_only, b_only)
        assert res["collisions"]["p_value"] == pytest.approx(p, rel=0.1)
        assert res["collision_reduction"] == pytest.approx(cut, abs=5e-4)


DAGGER_ONLINE = "dagger_ppo_plan_constant_velocity_online"
STUDENT_ONLINE = "dagger_plan_constant_velocity_online"  # its DAgger stage alone, not shipped
# seed: (collision, success, timeout) at miss 0, 0.3 and 0.5 (the student: 0 and 0.3)
QUOTED_DAGGER = {0: ((0.054, 0.888, 0.058), (0.138, 0.800, 0.062), (0.456, 0.524, 0.020)),
                 1: ((0.074, 0.886, 0.040), (0.154, 0.822, 0.024), (0.418, 0.570, 0.012)),
                 2: ((0.030, 0.880, 0.090), (0.154, 0.782, 0.064), (0.470, 0.502, 0.028))}
QUOTED_STUDENT = {0: ((0.246, 0.752, 0.002), (0.338, 0.660, 0.002)),
                  1: ((0.176, 0.824, 0.000), (0.304, 0.694, 0.002)),
                  2: ((0.202, 0.794, 0.004), (0.342, 0.650, 0.008))}
# seed 0's PPO stage continued to 80k steps (its best validation check, 60k): no better on the test seeds
LONGER_ONLINE = "dagger_ppo_plan_constant_velocity_online_80k"
QUOTED_LONGER = {0: ((0.084, 0.882, 0.034), (0.198, 0.770, 0.032))}
# collision rates under persistent dropouts (track, 0.3), seeds 0 / 1 / 2, and collisions this only / the
# planner on the same forecast only (47.6%)
QUOTED_DAGGER_TRACK = {0: (0.462, (75, 82)), 1: (0.466, (103, 108)), 2: (0.448, (69, 83))}
# collisions this only / the other only, per seed 0 / 1 / 2 at miss 0.3 (the planner's record is one run, so
# its three comparisons share its episodes and are not pooled)
QUOTED_DAGGER_PAIRS = {
    ("dagger_ppo_plan_past", True): ((16, 351), (11, 364), (15, 344)),
    ("dagger_ppo_plan_crowdmac_tracks", True): ((47, 129), (51, 160), (39, 167)),
    ("ppo_plan_constant_velocity_online", True): ((43, 105), (44, 104), (38, 82)),
    ("forecast_mpc_constant_velocity_online", False): ((41, 61), (61, 73), (52, 64)),
}


def test_imitation_then_ppo_on_the_online_tracker_is_the_learned_agent_that_collides_least():
    from .test_navigation_records import DAGGER_ONLINE as DAGGER_ONLINE_PATH, PLAN_DAGGER, PLAN_ONLINE, records

    path, recs = records_of_set("dagger_online")
    assert path == DAGGER_ONLINE_PATH
    assert {r["agent"]: r["shipped"] for r in recs.values()} == {DAGGER_ONLINE: True, STUDENT_ONLINE: False,
                                                                 LONGER_ONLINE: False}
    assert set(agents.seeds_of(DAGGER_ONLINE)) == {f"{DAGGER_ONLINE}_s{seed}" for seed in QUOTED_DAGGER}
    for agent, quoted_by_seed in ((DAGGER_ONLINE, QUOTED_DAGGER), (STUDENT_ONLINE, QUOTED_STUDENT),
                                  (LONGER_ONLINE, QUOTED_LONGER)):
        for seed, quoted in quoted_by_seed.items():
            for rate, rates in zip(("0", "0.3", "0.5"), quoted):
                r = next(x for x in records(path)
                         if x["agent"] == agent and x["training_seed"] == seed and f"{x['miss_rate']:g}" == rate)
                assert (r["collision_rate"], r["success_rate"], r["timeout_rate"]) == pytest.approx(rates), (seed, rate)
    files = {"dagger_ppo_plan_past": PLAN_DAGGER, "dagger_ppo_plan_crowdmac_tracks": PLAN_DAGGER,
             "ppo_plan_constant_velocity_online": PLAN_ONLINE, "forecast_mpc_constant_velocity_online": ONLINE_TRACKER}
    for (other, per_seed), wants in QUOTED_DAGGER_PAIRS.items():
        for seed, want in enumerate(wants):
            res = compare(episodes_from_records(path, f"{DAGGER_ONLINE}_s{seed}:0.3"),
                          episodes_from_records(files[other], f"{other}_s{seed}:0.3" if per_seed else f"{other}:0.3"))
            assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == want, (seed, other)

    # the longer run's pick against the shipped seed 0 at 0.3: more collisions (68 / 38)
    res = compare(episodes_from_records(path, f"{LONGER_ONLINE}_s0:0.3"),
                  episodes_from_records(path, f"{DAGGER_ONLINE}_s0:0.3"))
    assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == (68, 38)
    # the students alone, seed for seed against their PPO stage: pooled (student only / PPO stage only)
    from agents.compare import pooled

    for rate, want in {"0": (283, 50), "0.3": (387, 118)}.items():
        res = pooled([compare(episodes_from_records(path, f"{STUDENT_ONLINE}_s{seed}:{rate}"),
                              episodes_from_records(path, f"{DAGGER_ONLINE}_s{seed}:{rate}")) for seed in QUOTED_DAGGER])
        assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == want, rate


def test_imitation_then_ppo_on_the_online_tracker_is_level_with_its_planner_under_dropouts():
    from .test_navigation_records import ONLINE_TRACKER_TRACK, records

    path, recs = records_of_set("dagger_online_track")
    assert all(r["shipped"] and r["miss_mode"] == "track" for r in recs.values())
    for seed, (rate, want) in QUOTED_DAGGER_TRACK.items():
        r = next(x for x in records(path) if x["training_seed"] == seed)
        assert r["collision_rate"] == pytest.approx(rate)
        res = compare(episodes_from_records(path, f"{DAGGER_ONLINE}_s{seed}:0.3"),
                      episodes_from_records(ONLINE_TRACKER_TRACK, f"{ONLINE}:0.3"))
        assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == want, seed


def test_on_a_second_seed_set_the_online_dagger_agents_are_level_with_their_planner():
    from .test_navigation_records import records

    path, recs = records_of_set("dagger_online_second")
    assert all(r["first_seed"] == 1500 and r["miss_rate"] == 0.3 for r in records(path))
    assert recs[(ONLINE, 0.3)]["collision_rate"] == pytest.approx(0.122)
    for seed, (rate, want) in {0: (0.144, (52, 41)), 1: (0.132, (54, 49)), 2: (0.118, (45, 47))}.items():
        r = next(x for x in records(path) if x["training_seed"] == seed)
        assert r["collision_rate"] == pytest.approx(rate)
        res = compare(episodes_from_records(path, f"{DAGGER_ONLINE}_s{seed}:0.3"),
                      episodes_from_records(path, f"{ONLINE}:0.3"))
        assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == want
        assert res["collisions"]["p_value"] > 0.05
