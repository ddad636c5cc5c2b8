"""docs/records/cnn_plans.json: the CNN choosing among the sampling MPC's plans (``--policy cnn_plans``),
taught the oracle planner's pick or its scores of every plan (docs/navigation.md, "The CNN choosing among
the plans"; agents/README.md)."""

import pytest

from agents.compare import compare, episodes_from_records

from .test_navigation_records import RECORDS, records, records_of_set

SOFT, PICK, SOFT_PPO = "dagger_soft_cnn_plans_{}", "dagger_ppo_cnn_plans_{}", "dagger_soft_ppo_cnn_plans_{}"
# (agent, training seed) -> (collision, success, timeout) at miss 0 and at 0.3, as docs/navigation.md quotes them
QUOTED = {
    (SOFT.format("past"), 0): ((0.882, 0.086, 0.032), (0.920, 0.068, 0.012)),
    (SOFT.format("crowdmac_tracks"), 0): ((0.698, 0.288, 0.014), (0.726, 0.258, 0.016)),
    (SOFT.format("oracle"), 0): ((0.442, 0.546, 0.012), (0.356, 0.624, 0.020)),
    (PICK.format("past"), 0): ((0.904, 0.096, 0.0), (0.916, 0.084, 0.0)),
    (PICK.format("crowdmac_tracks"), 0): ((0.788, 0.212, 0.0), (0.790, 0.208, 0.002)),
    (PICK.format("oracle"), 0): ((0.664, 0.336, 0.0), (0.666, 0.334, 0.0)),
    (SOFT_PPO.format("past"), 0): ((0.836, 0.036, 0.128), (0.916, 0.042, 0.042)),
    (SOFT_PPO.format("oracle"), 0): ((0.468, 0.506, 0.026), (0.430, 0.524, 0.046)),
    (SOFT.format("past"), 1): ((0.874, 0.100, 0.026), (0.896, 0.080, 0.024)),
    (SOFT.format("crowdmac_tracks"), 1): ((0.670, 0.318, 0.012), (0.710, 0.276, 0.014)),
    (SOFT.format("oracle"), 1): ((0.368, 0.626, 0.006), (0.362, 0.632, 0.006)),
}
# (a, b, b's records file: None for this set, "nav" for the shipped CNN agents', rate) -> collisions a only, b only,
# McNemar p
QUOTED_PAIRS = {
    ("dagger_soft_cnn_plans_crowdmac_tracks_s1", "dagger_soft_cnn_plans_past_s1", None, "0"): (38, 140, 6.3e-15),
    ("dagger_soft_cnn_plans_crowdmac_tracks_s1", "dagger_soft_cnn_plans_past_s1", None, "0.3"): (38, 131, 3.6e-13),
    ("dagger_soft_cnn_plans_past_s0", "dagger_ppo_cnn_plans_past_s0", None, "0"): (37, 48, 0.28),
    ("dagger_soft_cnn_plans_crowdmac_tracks_s0", "dagger_ppo_cnn_plans_crowdmac_tracks_s0", None, "0"): (62, 107, 0.00067),
    ("dagger_soft_cnn_plans_oracle_s0", "dagger_ppo_cnn_plans_oracle_s0", None, "0"): (55, 166, 3.9e-14),
    ("dagger_soft_cnn_plans_crowdmac_tracks_s0", "dagger_soft_cnn_plans_past_s0", None, "0"): (32, 124, 5.5e-14),
    ("dagger_ppo_cnn_plans_crowdmac_tracks_s0", "dagger_ppo_cnn_plans_past_s0", None, "0"): (32, 90, 1.4e-07),
    ("dagger_soft_cnn_plans_crowdmac_tracks_s0", "ppo_past_s0", "nav", "0"): (85, 104, 0.19),
    ("dagger_soft_cnn_plans_crowdmac_tracks_s0", "ppo_crowdmac_tracks_s0", "nav", "0"): (111, 88, 0.12),
    ("dagger_soft_cnn_plans_oracle_s0", "ppo_oracle_s0", "nav", "0"): (101, 137, 0.023),
    ("dagger_soft_ppo_cnn_plans_past_s0", "dagger_soft_cnn_plans_past_s0", None, "0"): (47, 70, 0.042),
    ("dagger_soft_ppo_cnn_plans_oracle_s0", "dagger_soft_cnn_plans_oracle_s0", None, "0"): (103, 90, 0.39),
    ("dagger_soft_cnn_plans_past_s0", "dagger_ppo_cnn_plans_past_s0", None, "0.3"): (37, 35, 0.91),
    ("dagger_soft_cnn_plans_crowdmac_tracks_s0", "dagger_ppo_cnn_plans_crowdmac_tracks_s0", None, "0.3"): (69, 101, 0.017),
    ("dagger_soft_cnn_plans_oracle_s0", "dagger_ppo_cnn_plans_oracle_s0", None, "0.3"): (35, 190, 5.7e-27),
    ("dagger_soft_cnn_plans_crowdmac_tracks_s0", "dagger_soft_cnn_plans_past_s0", None, "0.3"): (27, 124, 4.7e-16),
    ("dagger_ppo_cnn_plans_crowdmac_tracks_s0", "dagger_ppo_cnn_plans_past_s0", None, "0.3"): (21, 84, 4.2e-10),
    ("dagger_soft_cnn_plans_crowdmac_tracks_s0", "ppo_past_s0", "nav", "0.3"): (57, 107, 0.00012),
    ("dagger_soft_cnn_plans_crowdmac_tracks_s0", "ppo_crowdmac_tracks_s0", "nav", "0.3"): (100, 85, 0.3),
    ("dagger_soft_cnn_plans_oracle_s0", "ppo_oracle_s0", "nav", "0.3"): (96, 159, 9.6e-05),
    ("dagger_soft_ppo_cnn_plans_past_s0", "dagger_soft_cnn_plans_past_s0", None, "0.3"): (34, 36, 0.9),
    ("dagger_soft_ppo_cnn_plans_oracle_s0", "dagger_soft_cnn_plans_oracle_s0", None, "0.3"): (105, 68, 0.006),
}


def test_every_cnn_plans_record_is_listed_and_gives_the_quoted_rates():
    path, _ = records_of_set("cnn_plans")  # (checks each record's source for one seed of each agent)
    from scripts.collect_navigation_records import CNN_PLANS_AGENTS

    recs = {(r["agent"], r["training_seed"], r["miss_rate"]): r for r in records(path)}
    assert set(recs) == {(a, s, rate) for a, seeds in CNN_PLANS_AGENTS.items() for s in seeds for rate in (0.0, 0.3)}
    assert set(QUOTED) == {(a, s) for a, s, _ in recs} and not any(r["shipped"] for r in recs.values())
    for (agent, seed), by_rate in QUOTED.items():
        for rate, want in zip((0.0, 0.3), by_rate):
            r = recs[(agent, seed, rate)]
            assert r["source"] == f"runs/s45/test/{agent}_s{seed}_m{rate:g}.json"
            assert (r["collision_rate"], r["success_rate"], r["timeout_rate"]) == pytest.approx(want), (agent, seed, rate)


def test_the_quoted_paired_tests():
    path, _ = records_of_set("cnn_plans")
    for (a, b, b_file, rate), (a_only, b_only, p) in QUOTED_PAIRS.items():
        b_path = RECORDS if b_file == "nav" else path
        res = compare(episodes_from_records(path, f"{a}:{rate}"), episodes_from_records(b_path, f"{b}:{rate}"))
        c = res["collisions"]
        assert (c["a_only"], c["b_only"]) == (a_only, b_only), (a, b, rate)
        assert c["p_value"] == pytest.approx(p, rel=0.1), (a, b, rate)
    # the check of issue 5 on this CNN: about a fifth fewer collisions from the forecast, short of 30% and of half the gap
    for seed in (0, 1):
        for rate in ("0", "0.3"):
            res = compare(*(episodes_from_records(path, f"{SOFT.format(fc)}_s{seed}:{rate}")
                            for fc in ("crowdmac_tracks", "past", "oracle")))
            assert 0.2 < res["collision_reduction"] < 0.3 and 0.3 < res["gap_closed"] < 0.5, (seed, rate)
