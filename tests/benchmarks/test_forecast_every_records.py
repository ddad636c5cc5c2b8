"""The forecast-every-3-steps records (docs/records/forecast_every_fp32.json, forecast_every_tuned_fp32.json,
and their repeat on seeds 1500-1999, second_seeds_fp32.json): every number that docs/navigation.md,
docs/speed.md and the README quote from them."""

import pytest

from .test_navigation_records import FORECAST_EVERY as EVERY, FORECAST_EVERY_TUNED, PLAN_POLICY, RECORDS, SECOND_SEEDS, \
    TRACKERS_FP32, TUNED_FP32, assert_pairs, assert_rates, records, records_of_set
from .test_plan_records import assert_gain


def test_the_forecast_every_records_give_the_quoted_numbers():
    from agents.compare import compare, episodes_from_records, pooled, record_key
    from scripts.collect_navigation_records import ROOT, SETS

    list_sources, out, _ = SETS["forecast_every_fp32"]
    assert ROOT / out == EVERY
    by_key = {record_key(r): r for r in records(EVERY)}
    assert {k: r["source"] for k, r in by_key.items()} == {
        f"{agent}{'' if seed is None else f'_s{seed}'}:{rate:g}": f"runs/{files[0]}"
        for agent, seed, _, by_rate in list_sources() for rate, files in by_rate.items()}
    assert not any(r["shipped"] for r in by_key.values())
    planner, agent = "forecast_mpc_crowdmac_tracks@every3", "ppo_plan_crowdmac_tracks_every3_s0"
    fused, fused_agent = f"{planner}+constant_velocity_coast", "ppo_plan_crowdmac_tracks_every3_coast_s0"
    assert_rates(by_key, {f"{planner}:0": (0.210, 0.702, 0.088), f"{planner}:0.3": (0.534, 0.412, 0.054),
                          f"{agent}:0": (0.378, 0.574, 0.048), f"{agent}:0.3": (0.614, 0.366, 0.020),
                          f"{fused}:0": (0.062, 0.764, 0.174), f"{fused}:0.3": (0.334, 0.490, 0.176),
                          f"{fused_agent}:0": (0.278, 0.454, 0.268), f"{fused_agent}:0.3": (0.478, 0.342, 0.180),
                          "ppo_plan_crowdmac_tracks_every3_coast_s1:0": (0.266, 0.636, 0.098),
                          "ppo_plan_crowdmac_tracks_every3_coast_s1:0.3": (0.432, 0.478, 0.090),
                          "ppo_plan_crowdmac_tracks_every3_coast_s2:0": (0.238, 0.684, 0.078),
                          "ppo_plan_crowdmac_tracks_every3_coast_s2:0.3": (0.454, 0.470, 0.076)})
    # (successes, collisions) only here / only there, paired by seed
    assert_pairs(EVERY, f"{planner}:0", {("forecast_mpc_crowdmac_tracks", RECORDS): ((35, 96), (90, 16))})
    assert_pairs(EVERY, f"{planner}:0.3", {("forecast_mpc_crowdmac_tracks", RECORDS): ((43, 133), (154, 44))})
    assert_pairs(EVERY, f"{agent}:0", {("ppo_plan_crowdmac_tracks_s0", PLAN_POLICY): ((106, 81), (119, 50)),
                                       (planner, EVERY): ((74, 138), (145, 61))})
    assert_pairs(EVERY, f"{agent}:0.3", {("ppo_plan_crowdmac_tracks_s0", PLAN_POLICY): ((87, 88), (157, 60)),
                                         (planner, EVERY): ((79, 102), (115, 75))})
    # the coasting tracker between the runs (docs/navigation.md, "The coasting tracker between the runs")
    every_step, coast = ("forecast_mpc_crowdmac_tracks", RECORDS), ("forecast_mpc_constant_velocity_coast", RECORDS)
    assert_pairs(EVERY, f"{fused}:0", {every_step: ((34, 64), (26, 26)), (planner, EVERY): ((80, 49), (12, 86)),
                                       coast: ((26, 84), (25, 27))})
    assert_pairs(EVERY, f"{fused}:0.3", {every_step: ((54, 105), (86, 76)), (planner, EVERY): ((110, 71), (54, 154)),
                                         coast: ((91, 116), (85, 108))})
    assert_pairs(EVERY, f"{fused_agent}:0", {("ppo_plan_crowdmac_tracks_s0", PLAN_POLICY): ((70, 105), (94, 75)),
                                             (agent, EVERY): ((68, 128), (66, 116))})
    assert_pairs(EVERY, f"{fused_agent}:0.3", {("ppo_plan_crowdmac_tracks_s0", PLAN_POLICY): ((74, 87), (116, 87)),
                                               (agent, EVERY): ((84, 96), (69, 137))})
    for seed, by_rate in {1: {"0": ((62, 69), (70, 65)), "0.3": ((74, 72), (76, 83))},
                          2: {"0": ((125, 62), (71, 97)), "0.3": ((106, 100), (117, 92))}}.items():
        for rate, want in by_rate.items():
            assert_pairs(EVERY, f"ppo_plan_crowdmac_tracks_every3_coast_s{seed}:{rate}",
                         {(f"ppo_plan_crowdmac_tracks_s{seed}", PLAN_POLICY): want})

    def against(name: str, seed: int, rate: str, *others: str) -> dict:
        """``name`` (this file) against the K = 1 agents ``others`` of the same seed (plan_policy_fp32)."""
        return compare(episodes_from_records(EVERY, f"{name}_s{seed}:{rate}"),
                       *(episodes_from_records(PLAN_POLICY, f"ppo_plan_{o}_s{seed}:{rate}") for o in others))

    # the check against the K = 1 past and oracle agents of the same seed, then pooled over seeds
    agent, fused_agent = agent.removesuffix("_s0"), fused_agent.removesuffix("_s0")
    gains = {(agent, 0): {"0": (0.5987, 0.7344, (9, 291)), "0.3": (0.3670, 0.4541, (7, 185))},
             (fused_agent, 0): {"0": (0.7049, 0.8646, (7, 339)), "0.3": (0.5072, 0.6276, (6, 252))},
             (fused_agent, 1): {"0": (0.7252, 0.9046, (4, 355)), "0.3": (0.5556, 0.6959, (6, 276))},
             (fused_agent, 2): {"0": (0.7419, 0.8444, (5, 347)), "0.3": (0.5231, 0.5971, (10, 259))}}
    for (name, seed), by_rate in gains.items():
        for rate, want in by_rate.items():
            assert_gain(against(name, seed, rate, "past", "oracle"), want, max_p=1e-40)
    for rate, want, level in (("0", (0.7239, 0.8709, (16, 1041)), (235, 237)), ("0.3", (0.5287, 0.6391, (22, 787)), (309, 262))):
        assert_gain(pooled([against(fused_agent, s, rate, "past", "oracle") for s in (0, 1, 2)]), want, max_p=1e-40)
        k1 = pooled([against(fused_agent, s, rate, "crowdmac_tracks") for s in (0, 1, 2)])
        assert (k1["collisions"]["a_only"], k1["collisions"]["b_only"]) == level
    assert by_key[f"{planner}:0.3"]["collision_rate_ci"] == pytest.approx([0.4902, 0.5773], abs=5e-5)


def test_the_tuned_fused_planner_records_give_the_quoted_numbers():
    """The tracks planner every 3 steps with the coasting tracker between, at the caution agents.tune
    picked for it (docs/navigation.md, "... at its own caution")."""
    path, recs = records_of_set("forecast_every_tuned_fp32")
    assert path == FORECAST_EVERY_TUNED and not any(r["shipped"] for r in recs.values())
    name = "forecast_mpc_crowdmac_tracks_tuned@every3+constant_velocity_coast"
    every_step_fused = "forecast_mpc_crowdmac_tracks_max_coast_tuned"
    assert_rates({f"{a}:{rate:g}": r for (a, rate), r in recs.items()},
                 {f"{name}:0": (0.086, 0.856, 0.058), f"{name}:0.3": (0.284, 0.622, 0.094),
                  f"{every_step_fused}:0": (0.080, 0.874, 0.046), f"{every_step_fused}:0.3": (0.354, 0.556, 0.090)})
    fused_shared = ("forecast_mpc_crowdmac_tracks@every3+constant_velocity_coast", EVERY)
    tuned_every_step = ("forecast_mpc_crowdmac_tracks_tuned", TUNED_FP32)
    coast, coast_tuned = ("forecast_mpc_constant_velocity_coast", RECORDS), ("forecast_mpc_constant_velocity_coast_tuned", TRACKERS_FP32)
    # ((successes), (collisions)) only this one / only the other, paired by seed
    assert_pairs(path, f"{name}:0", {("forecast_mpc_crowdmac_tracks", RECORDS): ((57, 41), (36, 24)),
                                     tuned_every_step: ((32, 43), (29, 31)), fused_shared: ((74, 28), (33, 21)),
                                     coast: ((35, 47), (36, 26)), coast_tuned: ((34, 54), (33, 37))})
    assert_pairs(path, f"{name}:0.3", {("forecast_mpc_crowdmac_tracks", RECORDS): ((78, 63), (62, 77)),
                                       tuned_every_step: ((59, 74), (57, 80)), fused_shared: ((105, 39), (60, 85)),
                                       coast: ((112, 71), (61, 109)), coast_tuned: ((86, 87), (64, 100))})
    assert recs[(name, 0.3)]["collision_rate_ci"] == pytest.approx([0.2462, 0.3251], abs=5e-5)
    # the same two forecasts fused at every step, at their own caution (the ablation)
    assert_pairs(path, f"{every_step_fused}:0", {(name, path): ((46, 37), (30, 33)), tuned_every_step: ((43, 45), (33, 38))})
    assert_pairs(path, f"{every_step_fused}:0.3", {(name, path): ((58, 91), (91, 56)), tuned_every_step: ((56, 104), (84, 72)),
                                                   coast_tuned: ((63, 97), (83, 84))})


def test_the_second_seed_set_gives_the_quoted_numbers():
    """The fused every-3-steps planner, the tuned coasting tracker and the every-step planner at its
    tuned caution, again on seeds 1500-1999 (docs/navigation.md, "... on a second set of seeds"),
    then each pair pooled over both seed sets."""
    from agents.compare import compare, episodes_from_records, pooled

    path, recs = records_of_set("second_seeds_fp32")
    assert path == SECOND_SEEDS and not any(r["shipped"] for r in recs.values())
    every3 = "forecast_mpc_crowdmac_tracks_tuned@every3+constant_velocity_coast"
    coast, every1 = "forecast_mpc_constant_velocity_coast_tuned", "forecast_mpc_crowdmac_tracks_tuned"
    assert_rates({f"{a}:{rate:g}": r for (a, rate), r in recs.items()},
                 {f"{every3}:0": (0.086, 0.876, 0.038), f"{every3}:0.3": (0.304, 0.602, 0.094),
                  f"{coast}:0": (0.082, 0.910, 0.008), f"{coast}:0.3": (0.348, 0.624, 0.028),
                  f"{every1}:0": (0.070, 0.896, 0.034), f"{every1}:0.3": (0.308, 0.666, 0.026)})
    assert [e["seed"] for e in episodes_from_records(path, f"{every3}:0.3")] == list(range(1500, 2000))
    # ((successes), (collisions)) only this one / only the other, paired by seed
    assert_pairs(path, f"{every3}:0", {(coast, path): ((37, 54), (38, 36)), (every1, path): ((32, 42), (33, 25))})
    assert_pairs(path, f"{every3}:0.3", {(coast, path): ((86, 97), (71, 93)), (every1, path): ((59, 91), (76, 78))})
    assert_pairs(path, f"{every1}:0", {(coast, path): ((37, 44), (31, 37))})
    assert_pairs(path, f"{every1}:0.3", {(coast, path): ((100, 79), (73, 93))})
    # the quoted McNemar p on these seeds: (collisions, successes)
    for (a, b, rate), want in {(every3, coast, "0.3"): (0.10, 0.46), (every3, every1, "0.3"): (0.94, 0.011),
                               (every1, coast, "0.3"): (0.14, 0.14), (every3, coast, "0"): (0.91, 0.093),
                               (every3, every1, "0"): (0.36, 0.30), (every1, coast, "0"): (0.55, 0.51)}.items():
        res = compare(episodes_from_records(path, f"{a}:{rate}"), episodes_from_records(path, f"{b}:{rate}"))
        got = (res["collisions"]["p_value"], res["successes"]["p_value"])
        assert got == pytest.approx(want, rel=0.06, abs=0.005), (a, b, rate)
    on_test_seeds = {every3: FORECAST_EVERY_TUNED, coast: TRACKERS_FP32, every1: TUNED_FP32}

    def both_sets(a: str, b: str, rate: str) -> dict:
        return pooled([compare(episodes_from_records(on_test_seeds[a], f"{a}:{rate}"),
                               episodes_from_records(on_test_seeds[b], f"{b}:{rate}")),
                       compare(episodes_from_records(path, f"{a}:{rate}"), episodes_from_records(path, f"{b}:{rate}"))])

    # (collisions a only, b only, p), (successes a only, b only, p), over 1,000 seeds
    quoted = {(every3, coast, "0.3"): ((135, 193, 0.0016), (172, 184, 0.56)),
              (every3, every1, "0.3"): ((133, 158, 0.16), (118, 165, 0.0062)),
              (every1, coast, "0.3"): ((150, 183, 0.079), (193, 158, 0.069)),
              (every3, coast, "0"): ((71, 73, 0.93), (71, 108, 0.0070))}
    for (a, b, rate), want in quoted.items():
        res = both_sets(a, b, rate)
        for key, (a_only, b_only, p) in zip(("collisions", "successes"), want):
            assert (res[key]["a_only"], res[key]["b_only"]) == (a_only, b_only), (a, b, rate, key)
            assert res[key]["p_value"] == pytest.approx(p, rel=0.05), (a, b, rate, key)
    # the pooled rates quoted beside them
    assert both_sets(every3, coast, "0.3")["a"]["collision_rate"] == pytest.approx(0.294)
    assert both_sets(every3, coast, "0.3")["b"]["collision_rate"] == pytest.approx(0.352)
    assert both_sets(every1, coast, "0.3")["a"]["collision_rate"] == pytest.approx(0.319)
    assert (both_sets(every3, coast, "0")["a"]["collision_rate"], both_sets(every3, coast, "0")["b"]["collision_rate"]) \
        == pytest.approx((0.086, 0.088))
