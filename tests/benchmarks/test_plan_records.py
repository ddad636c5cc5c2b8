"""The plan policy's 500-episode records (docs/records/plan_policy_fp32.json, plan_dagger_fp32.json):
every number docs/navigation.md quotes from them (split from test_navigation_records.py for size)."""

import pytest

from agents.compare import compare, episodes_from_records, pooled

from .test_navigation_records import (PLAN_DAGGER, PLAN_POLICY, RECORDS, SOCIAL_FORCE_FIT, assert_pairs,
                                      assert_rates, records)


def records_by_key(set_name: str) -> dict:
    """Collector set ``set_name``'s records keyed "AGENT_sSEED:RATE", after checking that each came
    from the file the set lists for it."""
    from agents.compare import record_key
    from scripts.collect_navigation_records import ROOT, SETS

    list_sources, out, _ = SETS[set_name]
    by_key = {record_key(r): r for r in records(ROOT / out)}
    assert {k: r["source"] for k, r in by_key.items()} == {
        f"{agent}_s{seed}:{rate:g}": f"runs/{files[0]}" for agent, seed, _, by_rate in list_sources()
        for rate, files in by_rate.items()}
    return by_key


def assert_pair_table(path, table: dict) -> None:
    """``{spec: {(other, other_path): {rate: ((successes), (collisions))}}}``: each quoted pair of ``path``."""
    for spec, others in table.items():
        for other, by_rate in others.items():
            for rate, want in by_rate.items():
                assert_pairs(path, f"{spec}:{rate}", {other: want})


def test_the_plan_policy_records_give_the_quoted_numbers():
    """docs/navigation.md, "PPO over the planner's candidate plans": the agents' rates and the paired
    tests quoted there ((successes, collisions) only here / only there, paired by seed)."""
    by_key = records_by_key("plan_policy_fp32")
    quoted = {"ppo_plan_past_s0:0.3": (0.970, 0.030, 0.0), "ppo_plan_past_s1:0.3": (0.972, 0.028, 0.0),
              "ppo_plan_crowdmac_tracks_s0:0": (0.240, 0.524, 0.236),
              "ppo_plan_crowdmac_tracks_s0:0.3": (0.420, 0.368, 0.212),
              "ppo_plan_crowdmac_tracks_s1:0": (0.256, 0.650, 0.094),
              "ppo_plan_crowdmac_tracks_s1:0.3": (0.446, 0.474, 0.080),
              "ppo_plan_crowdmac_tracks_s2:0": (0.290, 0.558, 0.152),
              "ppo_plan_crowdmac_tracks_s2:0.3": (0.404, 0.458, 0.138),
              "ppo_plan_oracle_s0:0": (0.174, 0.790, 0.036), "ppo_plan_oracle_s0:0.3": (0.186, 0.784, 0.030),
              "ppo_plan_oracle_s1:0": (0.192, 0.764, 0.044), "ppo_plan_oracle_s1:0.3": (0.196, 0.754, 0.050),
              "ppo_plan_oracle_s2:0": (0.112, 0.784, 0.104), "ppo_plan_oracle_s2:0.3": (0.118, 0.776, 0.106),
              "ppo_plan_past_s0:0": (0.942, 0.058, 0.0), "ppo_plan_past_s1:0": (0.968, 0.032, 0.0),
              "ppo_plan_past_s2:0": (0.922, 0.078, 0.0), "ppo_plan_past_s2:0.3": (0.952, 0.048, 0.0),
              "ppo_plan_past_pool_s0:0": (0.926, 0.074, 0.0), "ppo_plan_past_pool_s0:0.3": (0.940, 0.060, 0.0),
              "ppo_plan_oracle_pool_s0:0": (0.068, 0.830, 0.102), "ppo_plan_oracle_pool_s0:0.3": (0.074, 0.844, 0.082),
              "ppo_plan_crowdmac_tracks_200k_s2:0": (0.308, 0.610, 0.082),
              "ppo_plan_oracle_200k_s0:0": (0.116, 0.856, 0.028), "ppo_plan_oracle_200k_s0:0.3": (0.112, 0.856, 0.032),
              "ppo_plan_oracle_pool_200k_s0:0": (0.072, 0.878, 0.050),
              "ppo_plan_oracle_pool_200k_s0:0.3": (0.072, 0.886, 0.042),
              "ppo_plan_oracle_pool_400k_s0:0": (0.088, 0.896, 0.016),
              "ppo_plan_oracle_pool_400k_s0:0.3": (0.104, 0.878, 0.018)}
    assert_rates(by_key, quoted)
    fc = "ppo_plan_crowdmac_tracks_s0"
    pairs = {0.0: {("ppo_plan_past_s0", PLAN_POLICY): ((241, 8), (6, 357)),
                   ("ppo_plan_past_pool_s0", PLAN_POLICY): ((242, 17), (10, 353)),
                   ("ppo_plan_past_s1", PLAN_POLICY): ((251, 5), (2, 366)),
                   ("ppo_past_s0", RECORDS): ((248, 6), (20, 268)),
                   ("ppo_crowdmac_tracks_s0", RECORDS): ((189, 45), (32, 238)),
                   ("reactive", RECORDS): ((187, 62), (33, 248)),
                   ("forecast_mpc_crowdmac_tracks", RECORDS): ((27, 177), (100, 11)),
                   ("forecast_mpc_constant_velocity_coast", RECORDS): ((22, 200), (112, 25))},
             0.3: {("ppo_plan_past_s0", PLAN_POLICY): ((177, 8), (6, 281)),
                   ("ppo_plan_past_pool_s0", PLAN_POLICY): ((171, 17), (9, 269)),
                   ("ppo_plan_past_s1", PLAN_POLICY): ((180, 10), (6, 282)),
                   ("ppo_past_s0", RECORDS): ((173, 5), (24, 227)),
                   ("ppo_crowdmac_tracks_s0", RECORDS): ((138, 61), (61, 199)),
                   ("reactive", RECORDS): ((166, 34), (24, 259)),
                   ("forecast_mpc_crowdmac_tracks", RECORDS): ((54, 166), (134, 81)),
                   ("forecast_mpc_constant_velocity_coast", RECORDS): ((64, 150), (120, 100))}}
    for rate, against in pairs.items():
        assert_pairs(PLAN_POLICY, f"{fc}:{rate:g}", against)
    # spec -> {other: ((successes), (collisions)) only here / only there} at each rate
    other_pairs = {
        "ppo_plan_crowdmac_tracks_s1": {"ppo_plan_past_s1": {"0": ((313, 4), (3, 359)), "0.3": ((227, 4), (4, 267))}},
        "ppo_plan_crowdmac_tracks_s2": {"ppo_plan_past_s2": {"0": ((251, 11), (8, 324)), "0.3": ((213, 8), (4, 278))}},
        # the controls on the pool of 40 crowds against their agents on new crowds
        "ppo_plan_past_pool_s0": {"ppo_plan_past_s0": {"0": ((25, 17), (17, 25)), "0.3": ((26, 11), (11, 26))}},
        "ppo_plan_oracle_pool_s0": {"ppo_plan_oracle_s0": {"0": ((62, 42), (13, 66)), "0.3": ((67, 37), (15, 71))}},
        # agents continued past 40k steps against their earlier point
        "ppo_plan_oracle_200k_s0": {"ppo_plan_oracle_s0": {"0": ((56, 23), (20, 49)), "0.3": ((58, 22), (19, 56))}},
        "ppo_plan_oracle_pool_200k_s0": {"ppo_plan_oracle_pool_s0": {"0": ((53, 29), (24, 22)),
                                                                     "0.3": ((49, 28), (23, 24))}},
        "ppo_plan_oracle_pool_400k_s0": {"ppo_plan_oracle_pool_200k_s0": {"0": ((45, 36), (36, 28)),
                                                                          "0.3": ((39, 43), (43, 27))}},
        "ppo_plan_crowdmac_tracks_200k_s2": {"ppo_plan_crowdmac_tracks_s2": {"0": ((104, 78), (89, 80))}}}
    assert_pair_table(PLAN_POLICY, {spec: {(other, PLAN_POLICY): by_rate for other, by_rate in others.items()}
                                    for spec, others in other_pairs.items()})

    def seed_for_seed(seed: int, rate: str) -> dict:
        return compare(*(episodes_from_records(PLAN_POLICY, f"{agent}_s{seed}:{rate}")
                         for agent in ("ppo_plan_crowdmac_tracks", "ppo_plan_past", "ppo_plan_oracle")))

    # (seed or "pooled", rate) -> (collision reduction, gap closed, pooled discordant collisions)
    quoted_gain = {(0, "0"): (0.745, 0.914), (0, "0.3"): (0.567, 0.702),
                   (1, "0"): (0.736, 0.918), (1, "0.3"): (0.541, 0.678),
                   (2, "0"): (0.685, 0.780), (2, "0.3"): (0.576, 0.657),
                   ("pooled", "0"): (0.722, 0.869, (17, 1040)), ("pooled", "0.3"): (0.561, 0.678, (14, 826))}
    for rate, want in (("0", (0.741, 0.800)), ("0.3", (0.553, 0.600))):  # all three trained on the pool of 40
        res = compare(*(episodes_from_records(PLAN_POLICY, f"{agent}_s0:{rate}")
                        for agent in ("ppo_plan_crowdmac_tracks", "ppo_plan_past_pool", "ppo_plan_oracle_pool")))
        assert (res["collision_reduction"], res["gap_closed"]) == pytest.approx(want, abs=5e-4)
    for (seed, rate), want in quoted_gain.items():
        res = pooled([seed_for_seed(s, rate) for s in (0, 1, 2)]) if seed == "pooled" else seed_for_seed(seed, rate)
        assert res["collision_reduction"] == pytest.approx(want[0], abs=5e-4)
        assert res["gap_closed"] == pytest.approx(want[1], abs=5e-4)
        if seed == "pooled":
            assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == want[2]


def test_the_plan_dagger_records_give_the_quoted_numbers():
    """docs/navigation.md, "The plan policy taught by the oracle planner": rates, paired tests, gains."""
    by_key = {k: r for k, r in records_by_key("plan_dagger_fp32").items() if k.startswith("dagger_plan_")}
    quoted = {"dagger_plan_past_s0:0": (0.948, 0.052, 0.0), "dagger_plan_past_s0:0.3": (0.962, 0.038, 0.0),
              "dagger_plan_past_s1:0": (0.960, 0.040, 0.0), "dagger_plan_past_s1:0.3": (0.964, 0.036, 0.0),
              "dagger_plan_crowdmac_tracks_s0:0": (0.480, 0.518, 0.002),
              "dagger_plan_crowdmac_tracks_s0:0.3": (0.670, 0.330, 0.0),
              "dagger_plan_crowdmac_tracks_s1:0": (0.492, 0.508, 0.0),
              "dagger_plan_crowdmac_tracks_s1:0.3": (0.674, 0.326, 0.0),
              "dagger_plan_oracle_s0:0": (0.036, 0.960, 0.004), "dagger_plan_oracle_s0:0.3": (0.046, 0.950, 0.004),
              "dagger_plan_oracle_s1:0": (0.058, 0.938, 0.004), "dagger_plan_oracle_s1:0.3": (0.062, 0.932, 0.006)}
    assert_rates(by_key, quoted)
    # the success target: both oracle students' 95% intervals above 0.90 at miss 0
    assert all(by_key[f"dagger_plan_oracle_s{s}:0"]["success_rate_ci"][0] > 0.90 for s in (0, 1))
    # spec -> {(other, its records): {rate: ((successes), (collisions)) only here / only there}}
    oracle_pool = ("ppo_plan_oracle_pool_400k_s0", PLAN_POLICY)
    pairs = {
        "dagger_plan_oracle_s0": {("forecast_mpc_oracle", RECORDS): {"0": ((13, 18), (17, 3)), "0.3": ((14, 23), (22, 4))},
                                  oracle_pool: {"0": ((49, 17), (16, 42)), "0.3": ((55, 19), (19, 48))},
                                  ("forecast_mpc_social_force_fit_tuned", SOCIAL_FORCE_FIT):
                                      {"0": ((26, 18), (18, 19)), "0.3": ((179, 14), (14, 143))}},
        "dagger_plan_oracle_s1": {("forecast_mpc_oracle", RECORDS): {"0": ((10, 26), (27, 2)), "0.3": ((12, 30), (30, 4))},
                                  oracle_pool: {"0": ((46, 25), (26, 41)), "0.3": ((54, 27), (27, 48))}},
        "dagger_plan_crowdmac_tracks_s0": {
            ("ppo_plan_crowdmac_tracks_s0", PLAN_POLICY): {"0": ((109, 112), (168, 48)), "0.3": ((94, 113), (189, 64))},
            ("ppo_past_s0", RECORDS): {"0": ((243, 4), (55, 183)), "0.3": ((155, 6), (53, 131))},
            ("reactive", RECORDS): {"0": ((177, 55), (67, 162)), "0.3": ((144, 31), (34, 144))}},
        "dagger_plan_crowdmac_tracks_s1": {
            ("ppo_plan_crowdmac_tracks_s1", PLAN_POLICY): {"0": ((74, 145), (168, 50)), "0.3": ((78, 152), (181, 67))},
            ("ppo_past_s1", RECORDS): {"0": ((246, 5), (61, 160)), "0.3": ((160, 7), (46, 129))},
            ("reactive", RECORDS): {"0": ((174, 57), (74, 163)), "0.3": ((141, 30), (32, 140))}},
        "dagger_plan_past_s0": {("ppo_plan_past_s0", PLAN_POLICY): {"0": ((23, 26), (26, 23)), "0.3": ((18, 14), (14, 18))}},
        "dagger_plan_past_s1": {("ppo_plan_past_s1", PLAN_POLICY): {"0": ((19, 15), (15, 19)), "0.3": ((17, 13), (13, 17))}}}
    assert_pair_table(PLAN_DAGGER, pairs)

    # (seed or "pooled", rate) -> (collision reduction, gap closed, discordant collisions)
    assert_gains("dagger_plan", {(0, "0"): (0.494, 0.513, (9, 243)), (0, "0.3"): (0.304, 0.319, (11, 157)),
                                 (1, "0"): (0.4875, 0.519, (4, 238)), (1, "0.3"): (0.301, 0.322, (12, 157)),
                                 ("pooled", "0"): (0.491, 0.516, (13, 481)),
                                 ("pooled", "0.3"): (0.302, 0.320, (23, 314))})


def assert_gains(family: str, quoted: dict, max_p: float = 1.0, seeds: tuple[int, ...] = (0, 1)) -> None:
    """``{(seed or "pooled", rate): (reduction, gap closed, discordant collisions)}`` of
    ``<family>_crowdmac_tracks`` against ``<family>_past`` with ``<family>_oracle`` for the gap, seed
    for seed and pooled over ``seeds``; each with McNemar's p below ``max_p``."""
    def seed_for_seed(seed: int, rate: str) -> dict:
        return compare_specs(*(f"{family}_{fc}_s{seed}:{rate}" for fc in ("crowdmac_tracks", "past", "oracle")))

    for (seed, rate), want in quoted.items():
        res = pooled([seed_for_seed(s, rate) for s in seeds]) if seed == "pooled" else seed_for_seed(seed, rate)
        assert_gain(res, want, max_p)


def compare_specs(*specs: str) -> dict:
    """:func:`agents.compare.compare` of the plan_dagger_fp32 records named "AGENT_sSEED:RATE"."""
    return compare(*(episodes_from_records(PLAN_DAGGER, spec) for spec in specs))


def assert_gain(res: dict, want: tuple, max_p: float) -> None:
    """``res`` (a :func:`compare` result) has the quoted (reduction, gap closed, discordant collisions), p < ``max_p``."""
    assert res["collision_reduction"] == pytest.approx(want[0], abs=5e-4)
    assert res["gap_closed"] == pytest.approx(want[1], abs=5e-4)
    assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == want[2]
    assert res["collisions"]["p_value"] < max_p


def test_the_dagger_ppo_records_give_the_quoted_numbers():
    """docs/navigation.md, "Imitation, then PPO": the DAgger students trained on by PPO, seeds 0-2."""
    by_key = {k: r for k, r in records_by_key("plan_dagger_fp32").items() if k.startswith("dagger_ppo_")}
    quoted = {"dagger_ppo_plan_past_s0:0": (0.604, 0.282, 0.114), "dagger_ppo_plan_past_s0:0.3": (0.808, 0.182, 0.010),
              "dagger_ppo_plan_past_s1:0": (0.772, 0.214, 0.014), "dagger_ppo_plan_past_s1:0.3": (0.860, 0.140, 0.0),
              "dagger_ppo_plan_crowdmac_tracks_s0:0": (0.090, 0.786, 0.124),
              "dagger_ppo_plan_crowdmac_tracks_s0:0.3": (0.302, 0.590, 0.108),
              "dagger_ppo_plan_crowdmac_tracks_s1:0": (0.098, 0.748, 0.154),
              "dagger_ppo_plan_crowdmac_tracks_s1:0.3": (0.372, 0.526, 0.102),
              "dagger_ppo_plan_oracle_s0:0": (0.042, 0.958, 0.0), "dagger_ppo_plan_oracle_s0:0.3": (0.048, 0.952, 0.0),
              "dagger_ppo_plan_oracle_s1:0": (0.024, 0.972, 0.004), "dagger_ppo_plan_oracle_s1:0.3": (0.032, 0.960, 0.008),
              "dagger_ppo_plan_past_s2:0": (0.744, 0.206, 0.050), "dagger_ppo_plan_past_s2:0.3": (0.812, 0.178, 0.010),
              "dagger_ppo_plan_crowdmac_tracks_s2:0": (0.144, 0.810, 0.046),
              "dagger_ppo_plan_crowdmac_tracks_s2:0.3": (0.410, 0.562, 0.028),
              "dagger_ppo_plan_oracle_s2:0": (0.042, 0.954, 0.004), "dagger_ppo_plan_oracle_s2:0.3": (0.046, 0.950, 0.004)}
    assert_rates(by_key, quoted)
    assert by_key["dagger_ppo_plan_oracle_s1:0"]["success_rate_ci"][0] > 0.95
    cm = {s: f"dagger_ppo_plan_crowdmac_tracks_s{s}" for s in (0, 1, 2)}
    pairs = {
        cm[0]: {("ppo_plan_crowdmac_tracks_s0", PLAN_POLICY): {"0": ((161, 30), (26, 101)), "0.3": ((168, 57), (77, 136))},
                ("dagger_plan_crowdmac_tracks_s0", PLAN_DAGGER): {"0": ((183, 49), (22, 217)), "0.3": ((180, 50), (33, 217))},
                ("forecast_mpc_crowdmac_tracks", RECORDS): {"0": ((49, 68), (39, 25)), "0.3": ((108, 109), (94, 100))},
                ("ppo_past_s0", RECORDS): {"0": ((376, 3), (10, 333)), "0.3": ((283, 4), (16, 278))},
                ("reactive", RECORDS): {"0": ((275, 19), (12, 302)), "0.3": ((258, 15), (13, 307))}},
        cm[1]: {("ppo_plan_crowdmac_tracks_s1", PLAN_POLICY): {"0": ((112, 63), (31, 110)), "0.3": ((122, 96), (87, 124))},
                ("dagger_plan_crowdmac_tracks_s1", PLAN_DAGGER): {"0": ((181, 61), (17, 214)), "0.3": ((177, 77), (58, 209))},
                ("forecast_mpc_crowdmac_tracks", RECORDS): {"0": ((56, 94), (44, 26)), "0.3": ((81, 114), (109, 80))},
                ("ppo_past_s1", RECORDS): {"0": ((366, 5), (14, 310)), "0.3": ((255, 2), (27, 261))},
                ("reactive", RECORDS): {"0": ((275, 38), (17, 303)), "0.3": ((234, 23), (20, 279))}},
        cm[2]: {("ppo_plan_crowdmac_tracks_s2", PLAN_POLICY): {"0": ((168, 42), (44, 117)), "0.3": ((123, 71), (96, 93))},
                ("forecast_mpc_crowdmac_tracks", RECORDS): {"0": ((58, 65), (63, 22)), "0.3": ((99, 114), (128, 80))},
                ("ppo_past_s2", RECORDS): {"0": ((401, 0), (13, 340)), "0.3": ((279, 1), (19, 262))},
                ("reactive", RECORDS): {"0": ((284, 16), (15, 278)), "0.3": ((243, 14), (15, 255))}},
        "dagger_ppo_plan_past_s0": {("dagger_plan_past_s0", PLAN_DAGGER): {"0": ((135, 20), (18, 190)), "0.3": ((86, 14), (14, 91))}},
        "dagger_ppo_plan_past_s1": {("dagger_plan_past_s1", PLAN_DAGGER): {"0": ((104, 17), (16, 110)), "0.3": ((69, 17), (17, 69))}},
        "dagger_ppo_plan_oracle_s0": {("dagger_plan_oracle_s0", PLAN_DAGGER): {"0": ((16, 17), (18, 15)), "0.3": ((20, 19), (20, 19))},
                                      ("forecast_mpc_oracle", RECORDS): {"0": ((12, 18), (20, 3)), "0.3": ((13, 21), (23, 4))}},
        "dagger_ppo_plan_oracle_s1": {("dagger_plan_oracle_s1", PLAN_DAGGER): {"0": ((26, 9), (8, 25)), "0.3": ((29, 15), (13, 28))},
                                      ("forecast_mpc_oracle", RECORDS): {"0": ((13, 12), (12, 4)), "0.3": ((13, 17), (15, 4))}},
        "dagger_ppo_plan_oracle_s2": {("forecast_mpc_oracle", RECORDS): {"0": ((13, 21), (21, 4)), "0.3": ((15, 24), (23, 5))}}}
    assert_pair_table(PLAN_DAGGER, pairs)

    # (seed or "pooled", rate) -> (collision reduction, gap closed, discordant collisions): the check
    assert_gains("dagger_ppo_plan", {(0, "0"): (0.851, 0.915, (21, 278)), (0, "0.3"): (0.626, 0.666, (20, 273)),
                                     (1, "0"): (0.873, 0.901, (10, 347)), (1, "0.3"): (0.567, 0.589, (27, 271)),
                                     (2, "0"): (0.8065, 0.8547, (22, 322)), (2, "0.3"): (0.4951, 0.5248, (35, 236)),
                                     ("pooled", "0"): (0.8434, 0.8887, (53, 947)),
                                     ("pooled", "0.3"): (0.5629, 0.5930, (82, 780))}, max_p=1e-30, seeds=(0, 1, 2))


def test_the_own_teacher_records_give_the_quoted_numbers():
    """docs/navigation.md, "A teacher that reads the student's own input": ``dagger_own_*`` (seed 0, not
    shipped), DAgger only and then PPO, against their own past agent and the oracle-taught recipe."""
    by_key = {k: r for k, r in records_by_key("plan_dagger_fp32").items() if k.startswith("dagger_own_")}
    assert all(not r["shipped"] for r in by_key.values())
    assert_rates(by_key, {"dagger_own_plan_past_s0:0": (0.932, 0.068, 0.0), "dagger_own_plan_past_s0:0.3": (0.966, 0.034, 0.0),
                          "dagger_own_plan_crowdmac_tracks_s0:0": (0.174, 0.800, 0.026),
                          "dagger_own_plan_crowdmac_tracks_s0:0.3": (0.436, 0.546, 0.018),
                          "dagger_own_ppo_plan_past_s0:0": (0.932, 0.068, 0.0),
                          "dagger_own_ppo_plan_past_s0:0.3": (0.942, 0.058, 0.0),
                          "dagger_own_ppo_plan_crowdmac_tracks_s0:0": (0.086, 0.762, 0.152),
                          "dagger_own_ppo_plan_crowdmac_tracks_s0:0.3": (0.362, 0.534, 0.104)})
    student, tuned = "dagger_own_plan_crowdmac_tracks_s0", "dagger_own_ppo_plan_crowdmac_tracks_s0"
    planner = ("forecast_mpc_crowdmac_tracks", RECORDS)
    assert_pair_table(PLAN_DAGGER, {
        student: {planner: {"0": ((46, 58), (70, 14)), "0.3": ((81, 104), (123, 62))},
                  ("dagger_plan_crowdmac_tracks_s0", PLAN_DAGGER): {"0": ((180, 39), (34, 187)), "0.3": ((169, 61), (59, 176))}},
        tuned: {(student, PLAN_DAGGER): {"0": ((54, 73), (30, 74)), "0.3": ((92, 98), (81, 118))},
                ("dagger_ppo_plan_crowdmac_tracks_s0", PLAN_DAGGER): {"0": ((59, 71), (36, 38)), "0.3": ((93, 121), (120, 90))},
                planner: {"0": ((51, 82), (35, 23)), "0.3": ((86, 115), (108, 84))}},
        "dagger_own_plan_past_s0": {("forecast_mpc_persistence", RECORDS): {"0": ((23, 23), (24, 23)), "0.3": ((12, 14), (14, 12))}},
        "dagger_own_ppo_plan_past_s0": {("dagger_ppo_plan_past_s0", PLAN_DAGGER): {"0": ((22, 129), (182, 18)),
                                                                                   "0.3": ((26, 88), (92, 25))}}})
    # (policy, baseline, oracle) -> {rate: (collision reduction, gap closed, discordant collisions)}
    gains = {(tuned, "dagger_own_ppo_plan_past_s0", "dagger_ppo_plan_oracle_s0"):
             {"0": (0.9077, 0.9506, (1, 424)), "0.3": (0.6157, 0.6488, (7, 297))},
             (tuned, "dagger_ppo_plan_past_s0", "dagger_ppo_plan_oracle_s0"):
             {"0": (0.8576, 0.9217, (19, 278)), "0.3": (0.5520, 0.5868, (35, 258))},
             (student, "dagger_own_plan_past_s0", "dagger_plan_oracle_s0"):
             {"0": (0.8133, 0.8460, (5, 384)), "0.3": (0.5487, 0.5761, (8, 273))}}
    for triple, by_rate in gains.items():
        for rate, want in by_rate.items():
            assert_gain(compare_specs(*(f"{a}:{rate}" for a in triple)), want, max_p=1e-30)
