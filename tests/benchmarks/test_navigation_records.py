"""docs/records/*.json (the README's 500-episode records) and what reads them."""

import json
from pathlib import Path

import pytest

from agents.compare import compare, episodes_from_records, main as compare_main
from crowdnav_env.simulation import FRAME_S

RECORDS = Path(__file__).resolve().parents[2] / "docs/records/navigation_500.json"
TUNED_BF16 = RECORDS.with_name("tracks_tuned_bf16.json")
TUNED_FP32 = RECORDS.with_name("tracks_tuned_fp32.json")
TRACKERS_FP32 = RECORDS.with_name("trackers_tuned_fp32.json")
TRACK_MISSES = RECORDS.with_name("track_misses_fp32.json")
DROPOUTS_IID = RECORDS.with_name("dropouts_head_fp32.json")
DROPOUTS_TRACK = RECORDS.with_name("dropouts_head_track_fp32.json")
DROPOUTS_RETUNED = RECORDS.with_name("dropouts_head_retuned_fp32.json")
MAX_COAST = RECORDS.with_name("max_coast_fp32.json")
SOCIAL_FORCE = RECORDS.with_name("social_force_fp32.json")
SOCIAL_FORCE_FIT = RECORDS.with_name("social_force_fit_fp32.json")
PLAN_POLICY = RECORDS.with_name("plan_policy_fp32.json")
PLAN_DAGGER = RECORDS.with_name("plan_dagger_fp32.json")
FORECAST_EVERY = RECORDS.with_name("forecast_every_fp32.json")
FORECAST_EVERY_TUNED = RECORDS.with_name("forecast_every_tuned_fp32.json")
SECOND_SEEDS = RECORDS.with_name("second_seeds_fp32.json")  # seeds 1500-1999, not the test seeds
ONLINE_TRACKER = RECORDS.with_name("online_tracker.json")
ONLINE_TRACKER_TRACK = RECORDS.with_name("online_tracker_track.json")
ONLINE_HEAD = RECORDS.with_name("online_head_fp32.json")
ONLINE_TUNED = RECORDS.with_name("online_tracker_tuned.json")
PLAN_ONLINE = RECORDS.with_name("plan_online.json")
DAGGER_ONLINE = RECORDS.with_name("dagger_online.json")
DAGGER_ONLINE_TRACK = RECORDS.with_name("dagger_online_track.json")
DAGGER_ONLINE_SECOND = RECORDS.with_name("dagger_online_second.json")  # seeds 1500-1999
SOCIAL_FORCE_ONLINE = RECORDS.with_name("social_force_online.json")
SOCIAL_FORCE_ONLINE_TRACK = RECORDS.with_name("social_force_online_track.json")
SOCIAL_FORCE_ONLINE_SECOND = RECORDS.with_name("social_force_online_second.json")  # seeds 1500-1999
DAGGER_ONLINE_SWAP = RECORDS.with_name("dagger_online_swap.json")
DAGGER_SOCIAL_FORCE_ONLINE = RECORDS.with_name("dagger_social_force_online.json")
CNN_PLANS = RECORDS.with_name("cnn_plans.json")
KEYS = {"agent", "miss_mode", "miss_rate", "episodes", "success_rate", "collision_rate", "timeout_rate",
        "nav_time_s", "path_length_m", "min_distance_m", "discomfort_freq"}


def records(path=RECORDS):
    return json.loads(path.read_text())["records"]


def records_of_set(name: str) -> tuple[Path, dict]:
    """Collector set ``name``: its file and records keyed (agent, miss rate), after checking that
    each record came from the file the set lists for it."""
    from scripts.collect_navigation_records import ROOT, SETS

    list_sources, out, _ = SETS[name]
    path = ROOT / out
    recs = {(r["agent"], r["miss_rate"]): r for r in records(path)}
    listed = {(agent, rate): f"runs/{files[0]}" for agent, _, _, by_rate in list_sources()
              for rate, files in by_rate.items()}
    assert {key: r["source"] for key, r in recs.items()} == listed
    return path, recs


def discordant(path_a, spec_a: str, path_b, spec_b: str) -> tuple[tuple[int, int], tuple[int, int]]:
    """(successes, collisions) in a only / b only, paired by seed, for two records "AGENT:RATE"."""
    res = compare(episodes_from_records(path_a, spec_a), episodes_from_records(path_b, spec_b))
    return tuple((res[k]["a_only"], res[k]["b_only"]) for k in ("successes", "collisions"))


def assert_pairs(path, spec: str, pairs: dict) -> None:
    """Record ``spec`` ("AGENT:RATE") of ``path`` against each ``(other, other_path)`` at the same rate:
    the quoted ((successes), (collisions)) only here / only there."""
    rate = spec.rsplit(":", 1)[1]
    for (other, other_path), want in pairs.items():
        assert discordant(path, spec, other_path, f"{other}:{rate}") == want, (spec, other)


def assert_rates(by_key: dict, quoted: dict) -> None:
    """The records are exactly those quoted, each with its quoted (collision, success, timeout) rates."""
    assert set(by_key) == set(quoted)
    for key, rates in quoted.items():
        r = by_key[key]
        assert (r["collision_rate"], r["success_rate"], r["timeout_rate"]) == pytest.approx(rates), key


@pytest.mark.parametrize("path", [RECORDS, TUNED_BF16, TUNED_FP32, TRACKERS_FP32, TRACK_MISSES, DROPOUTS_IID,
                                  DROPOUTS_TRACK, DROPOUTS_RETUNED, MAX_COAST, SOCIAL_FORCE,
                                  SOCIAL_FORCE_FIT, PLAN_POLICY, PLAN_DAGGER, FORECAST_EVERY,
                                  FORECAST_EVERY_TUNED, SECOND_SEEDS, ONLINE_TRACKER, ONLINE_TRACKER_TRACK,
                                  ONLINE_HEAD, ONLINE_TUNED, PLAN_ONLINE, DAGGER_ONLINE,
                                  DAGGER_ONLINE_TRACK, DAGGER_ONLINE_SECOND, SOCIAL_FORCE_ONLINE,
                                  SOCIAL_FORCE_ONLINE_TRACK, SOCIAL_FORCE_ONLINE_SECOND, DAGGER_ONLINE_SWAP,
                                  DAGGER_SOCIAL_FORCE_ONLINE, CNN_PLANS],
                         ids=lambda p: p.name)
def test_every_record_agrees_with_its_own_episodes(path):
    recs = records(path)
    assert len({(r["agent"], r["training_seed"], r["miss_rate"]) for r in recs}) == len(recs)
    mode = ("track" if path in (TRACK_MISSES, DROPOUTS_TRACK, ONLINE_TRACKER_TRACK, DAGGER_ONLINE_TRACK,
                                SOCIAL_FORCE_ONLINE_TRACK) else "iid")
    rates = (0.0, 0.3, 0.5) if path in (ONLINE_TRACKER, DAGGER_ONLINE, SOCIAL_FORCE_ONLINE) else (0.0, 0.3)
    n = 500
    for r in recs:
        assert KEYS <= set(r) and r["episodes"] == len(r["outcomes"]) == len(r["steps"]) == n
        first = 1500 if path in (SECOND_SEEDS, DAGGER_ONLINE_SECOND, SOCIAL_FORCE_ONLINE_SECOND) else 1000
        assert r["miss_mode"] == mode and r["first_seed"] == first and r["miss_rate"] in rates
        for code, key in (("S", "success_rate"), ("C", "collision_rate"), ("T", "timeout_rate")):
            assert r["outcomes"].count(code) / n == pytest.approx(r[key], abs=1e-12), (r["agent"], key)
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
    # the README quotes this test from these records: 61 / 126 discordant collisions
    assert (res["collisions"]["a_only"], res["collisions"]["b_only"]) == (61, 126)
    out = compare_main(["--records", str(RECORDS), "ppo_crowdmac_tracks_s0:0.3", "ppo_past_s0:0.3",
                        "forecast_mpc_crowdmac_tracks:0.3", "forecast_mpc_constant_velocity_coast:0.3"])
    assert out["pooled"] is not None and "ppo_past_s0:0.3" in capsys.readouterr().out
    with pytest.raises(ValueError, match="no record 'ppo_past_s7:0.3'; there are"):
        episodes_from_records(RECORDS, "ppo_past_s7:0.3")
    with pytest.raises(ValueError, match="expected AGENT"):
        episodes_from_records(RECORDS, "ppo_past_s0")
    assert episodes_from_records(RECORDS, "straight:0")[0]["seed"] == 1000  # a planner: no training seed


# docs/navigation.md and the README quote these: (collision, success, timeout) per (agent, miss rate),
# then the tuned-only / shared-only discordant (successes, collisions) per miss rate
QUOTED = {
    "bf16": ({("forecast_mpc_crowdmac_tracks", 0.0): (0.056, 0.832, 0.112),
              ("forecast_mpc_crowdmac_tracks", 0.3): (0.316, 0.59, 0.094),
              ("forecast_mpc_crowdmac_tracks_tuned", 0.0): (0.078, 0.89, 0.032),
              ("forecast_mpc_crowdmac_tracks_tuned", 0.3): (0.34, 0.642, 0.018)},
             {0.0: ((59, 30), (32, 21)), 0.3: ((86, 60), (85, 73))}),
    "fp32": ({("forecast_mpc_crowdmac_tracks", 0.0): (0.062, 0.824, 0.114),
              ("forecast_mpc_crowdmac_tracks", 0.3): (0.314, 0.592, 0.094),
              ("forecast_mpc_crowdmac_tracks_tuned", 0.0): (0.09, 0.878, 0.032),
              ("forecast_mpc_crowdmac_tracks_tuned", 0.3): (0.33, 0.652, 0.018)},
             {0.0: ((60, 33), (36, 22)), 0.3: ((91, 61), (76, 68))}),
}


@pytest.mark.parametrize("dtype", ["bf16", "fp32"])
def test_tuned_tracks_planner_records_give_the_quoted_tests(dtype):
    path, recs = records_of_set(f"tracks_tuned_{dtype}")
    quoted, want = QUOTED[dtype]
    for key, rates in quoted.items():
        assert (recs[key]["collision_rate"], recs[key]["success_rate"], recs[key]["timeout_rate"]) == pytest.approx(rates)
    for rate, (successes, collisions) in want.items():
        assert discordant(path, f"forecast_mpc_crowdmac_tracks_tuned:{rate}",
                          path, f"forecast_mpc_crowdmac_tracks:{rate}") == (successes, collisions)


# docs/navigation.md and the README quote these: (collision, success, timeout) per (agent, miss rate),
# the tuned-only / shared-only discordant (successes, collisions) per (tracker, miss rate), and the
# tuned tracks planner against each tuned tracker
QUOTED_TRACKERS = {("forecast_mpc_constant_velocity", 0.0): (0.07, 0.896, 0.034),
                   ("forecast_mpc_constant_velocity", 0.3): (0.626, 0.374, 0.0),
                   ("forecast_mpc_constant_velocity_tuned", 0.0): (0.09, 0.896, 0.014),
                   ("forecast_mpc_constant_velocity_tuned", 0.3): (0.64, 0.358, 0.002),
                   ("forecast_mpc_constant_velocity_coast", 0.0): (0.066, 0.88, 0.054),
                   ("forecast_mpc_constant_velocity_coast", 0.3): (0.38, 0.54, 0.08),
                   ("forecast_mpc_constant_velocity_coast_tuned", 0.0): (0.094, 0.896, 0.01),
                   ("forecast_mpc_constant_velocity_coast_tuned", 0.3): (0.356, 0.624, 0.02)}
TRACKER_TESTS = {("constant_velocity", 0.0): ((37, 37), (34, 24)), ("constant_velocity", 0.3): ((49, 57), (56, 49)),
                 ("constant_velocity_coast", 0.0): ((42, 34), (35, 21)),
                 ("constant_velocity_coast", 0.3): ((98, 56), (68, 80))}
TRACKS_AGAINST_TRACKERS = {("constant_velocity", 0.0): ((38, 47), (37, 37)), ("constant_velocity", 0.3): ((199, 52), (49, 204)),
                           ("constant_velocity_coast", 0.0): ((35, 44), (32, 34)),
                           ("constant_velocity_coast", 0.3): ((93, 79), (77, 90))}


def test_tuned_tracker_records_give_the_quoted_tests():
    path, recs = records_of_set("trackers_tuned_fp32")
    assert path == TRACKERS_FP32
    for key, rates in QUOTED_TRACKERS.items():
        assert (recs[key]["collision_rate"], recs[key]["success_rate"], recs[key]["timeout_rate"]) == pytest.approx(rates)
    for (fc, rate), want in TRACKER_TESTS.items():
        assert discordant(path, f"forecast_mpc_{fc}_tuned:{rate}", path, f"forecast_mpc_{fc}:{rate}") == want
    for (fc, rate), want in TRACKS_AGAINST_TRACKERS.items():
        assert discordant(TUNED_FP32, f"forecast_mpc_crowdmac_tracks_tuned:{rate}",
                          path, f"forecast_mpc_{fc}_tuned:{rate}") == want


def test_the_amd_machine_differs_from_the_intel_records_in_two_episodes():
    # docs/navigation.md: the shared-setting tracker runs of 20 Dec (AMD, AVX2) against the 16-17 Dec
    # records (Intel): 1,998 of 2,000 episodes end the same way after the same number of steps
    published = {(r["agent"], r["miss_rate"]): r for r in records()}
    differ = []
    for r in records(TRACKERS_FP32):
        if not r["agent"].endswith("_tuned"):
            old = published[(r["agent"], r["miss_rate"])]
            differ += [(r["agent"], r["miss_rate"], 1000 + i) for i, (a, b, n, m) in
                       enumerate(zip(r["outcomes"], old["outcomes"], r["steps"], old["steps"])) if (a, n) != (b, m)]
    assert differ == [("forecast_mpc_constant_velocity", 0.0, 1227), ("forecast_mpc_constant_velocity", 0.3, 1220)]


# docs/navigation.md, "Persistent dropouts": collision, success, timeout rates under track misses at 0.3,
# and first-only / second-only discordant collisions
QUOTED_TRACK = {"forecast_mpc_oracle": (0.01, 0.968, 0.022), "forecast_mpc_constant_velocity_coast": (0.596, 0.38, 0.024),
                "forecast_mpc_constant_velocity_coast_tuned": (0.598, 0.402, 0.0),
                "forecast_mpc_crowdmac_tracks_tuned": (0.63, 0.368, 0.002),
                "forecast_mpc_crowdmac_tracks": (0.632, 0.356, 0.012),
                "forecast_mpc_constant_velocity": (0.696, 0.304, 0.0), "reactive": (0.898, 0.102, 0.0)}
TRACK_PAIRS = {("forecast_mpc_crowdmac_tracks", "forecast_mpc_constant_velocity_coast"): (103, 85),
               ("forecast_mpc_crowdmac_tracks_tuned", "forecast_mpc_constant_velocity_coast_tuned"): (97, 81),
               ("forecast_mpc_crowdmac_tracks", "forecast_mpc_constant_velocity"): (73, 105),
               ("forecast_mpc_constant_velocity_coast", "forecast_mpc_constant_velocity"): (51, 101),
               ("forecast_mpc_crowdmac_tracks", "reactive"): (32, 165)}


def test_track_miss_records_give_the_quoted_numbers():
    from scripts.collect_navigation_records import MISS_MODE

    path, by_key = records_of_set("track_misses_fp32")
    assert path == TRACK_MISSES and MISS_MODE["track_misses_fp32"] == "track"
    recs = {agent: r for (agent, _), r in by_key.items()}
    assert sorted(recs) == sorted(QUOTED_TRACK)
    for agent, rates in QUOTED_TRACK.items():
        r = recs[agent]
        assert (r["collision_rate"], r["success_rate"], r["timeout_rate"]) == pytest.approx(rates)
    for (a, b), want in TRACK_PAIRS.items():
        assert discordant(path, f"{a}:0.3", path, f"{b}:0.3")[1] == want
    for (a, b), want in {("forecast_mpc_crowdmac_tracks", "forecast_mpc_constant_velocity_coast"): (86, 98),
                         ("forecast_mpc_crowdmac_tracks_tuned", "forecast_mpc_constant_velocity_coast_tuned"): (80, 97)}.items():
        assert discordant(path, f"{a}:0.3", path, f"{b}:0.3")[0] == want
    # the same planner under track against iid misses, paired by seed, with the iid records quoted
    iid = {"forecast_mpc_crowdmac_tracks": (TUNED_FP32, (213, 54)), "forecast_mpc_crowdmac_tracks_tuned": (TUNED_FP32, (196, 46)),
           "forecast_mpc_constant_velocity_coast": (RECORDS, (176, 68)),
           "forecast_mpc_constant_velocity_coast_tuned": (TRACKERS_FP32, (182, 61)),
           "forecast_mpc_constant_velocity": (RECORDS, (110, 75)), "reactive": (RECORDS, (38, 34)),
           "forecast_mpc_oracle": (RECORDS, (0, 0))}
    for agent, (iid_path, want) in iid.items():
        assert discordant(path, f"{agent}:0.3", iid_path, f"{agent}:0.3")[1] == want, agent
    # the oracle planner reads detections only in its current map: 2 of 500 outcomes differ
    track, other = (episodes_from_records(f, "forecast_mpc_oracle:0.3") for f in (TRACK_MISSES, RECORDS))
    assert sum(x["outcome"] != y["outcome"] for x, y in zip(track, other)) == 2


# docs/navigation.md, "The tracks head trained on dropouts too": (collision, success, timeout) under
# track misses at 0.3, and (successes, collisions) first-only / second-only against the earlier records
QUOTED_DROPOUTS_TRACK = {"forecast_mpc_crowdmac_tracks_dropouts": (0.6, 0.374, 0.026),
                         "forecast_mpc_crowdmac_tracks_dropouts_tuned": (0.614, 0.382, 0.004)}
DROPOUTS_TRACK_PAIRS = {("", "forecast_mpc_crowdmac_tracks"): ((52, 43), (40, 56)),
                        ("", "forecast_mpc_constant_velocity_coast"): ((81, 84), (87, 85)),
                        ("", "forecast_mpc_constant_velocity"): ((105, 70), (68, 116)),
                        ("_tuned", "forecast_mpc_crowdmac_tracks_tuned"): ((49, 42), (43, 51)),
                        ("_tuned", "forecast_mpc_constant_velocity_coast_tuned"): ((82, 92), (91, 83))}


def test_dropouts_head_track_records_give_the_quoted_numbers():
    path, by_key = records_of_set("dropouts_head_track_fp32")
    assert path == DROPOUTS_TRACK
    for agent, rates in QUOTED_DROPOUTS_TRACK.items():
        r = by_key[(agent, 0.3)]
        assert (r["collision_rate"], r["success_rate"], r["timeout_rate"]) == pytest.approx(rates)
    for (suffix, other), want in DROPOUTS_TRACK_PAIRS.items():
        got = discordant(path, f"forecast_mpc_crowdmac_tracks_dropouts{suffix}:0.3", TRACK_MISSES, f"{other}:0.3")
        assert got == want, (suffix, other)


def test_dropouts_head_iid_records_give_the_quoted_numbers():
    # docs/navigation.md: iid misses at 0 and 0.3, all 500 test seeds (at 0.3 two halves joined);
    # (collision, success, timeout), then (successes, collisions) this head only / the other only
    path, by_key = records_of_set("dropouts_head_fp32")
    assert path == DROPOUTS_IID
    quoted = {
        ("", 0.3): ((0.326, 0.566, 0.108), {("forecast_mpc_crowdmac_tracks", TUNED_FP32): ((42, 55), (54, 48)),
                                             ("forecast_mpc_constant_velocity_coast", RECORDS): ((109, 96), (83, 110)),
                                             ("forecast_mpc_constant_velocity", RECORDS): ((163, 67), (54, 204))}),
        ("_tuned", 0.3): ((0.344, 0.632, 0.024), {
            ("forecast_mpc_crowdmac_tracks_tuned", TUNED_FP32): ((56, 66), (66, 59)),
            ("forecast_mpc_constant_velocity_coast_tuned", TRACKERS_FP32): ((95, 91), (90, 96))}),
        ("", 0.0): ((0.062, 0.818, 0.120), {("forecast_mpc_crowdmac_tracks", TUNED_FP32): ((31, 34), (18, 18)),
                                             ("forecast_mpc_constant_velocity_coast", RECORDS): ((34, 65), (30, 32)),
                                             ("forecast_mpc_constant_velocity", RECORDS): ((30, 69), (29, 32))}),
        ("_tuned", 0.0): ((0.088, 0.894, 0.018), {
            ("forecast_mpc_crowdmac_tracks_tuned", TUNED_FP32): ((29, 21), (22, 23)),
            ("forecast_mpc_constant_velocity_coast_tuned", TRACKERS_FP32): ((34, 35), (28, 31))}),
    }
    assert set(by_key) == {(f"forecast_mpc_crowdmac_tracks_dropouts{suffix}", rate) for suffix, rate in quoted}
    for (suffix, rate), (rates, pairs) in quoted.items():
        r = by_key[(f"forecast_mpc_crowdmac_tracks_dropouts{suffix}", rate)]
        assert (r["collision_rate"], r["success_rate"], r["timeout_rate"]) == pytest.approx(rates)
        for (other, other_path), want in pairs.items():
            got = discordant(path, f"forecast_mpc_crowdmac_tracks_dropouts{suffix}:{rate}", other_path, f"{other}:{rate}")
            assert got == want, (suffix, rate, other)


# docs/navigation.md: planners run alone, one record per miss rate. Per set: the agent, and per rate
# its (collision, success, timeout) rates, then (successes, collisions) this planner only / the other only.
ONE_PLANNER_SETS = {
    "dropouts_head_retuned_fp32": ("forecast_mpc_crowdmac_tracks_dropouts_retuned", {
        0.0: ((0.066, 0.884, 0.050), {
            ("forecast_mpc_crowdmac_tracks_dropouts_tuned", DROPOUTS_IID): ((19, 24), (12, 23)),
            ("forecast_mpc_crowdmac_tracks_dropouts", DROPOUTS_IID): ((56, 23), (21, 19)),
            ("forecast_mpc_crowdmac_tracks_tuned", TUNED_FP32): ((29, 26), (16, 28)),
            ("forecast_mpc_constant_velocity_coast_tuned", TRACKERS_FP32): ((38, 44), (23, 37)),
            ("forecast_mpc_oracle", RECORDS): ((11, 54), (33, 4))}),
        0.3: ((0.346, 0.610, 0.044), {
            ("forecast_mpc_crowdmac_tracks_dropouts_tuned", DROPOUTS_IID): ((47, 58), (55, 54)),
            ("forecast_mpc_crowdmac_tracks_dropouts", DROPOUTS_IID): ((84, 62), (71, 61)),
            ("forecast_mpc_crowdmac_tracks_tuned", TUNED_FP32): ((56, 77), (72, 64)),
            ("forecast_mpc_constant_velocity_coast_tuned", TRACKERS_FP32): ((91, 98), (92, 97)),
            ("forecast_mpc_constant_velocity_coast", RECORDS): ((112, 77), (83, 100)),
            ("forecast_mpc_constant_velocity", RECORDS): ((172, 54), (48, 188)),
            ("forecast_mpc_oracle", RECORDS): ((5, 184), (171, 3))})}),
    "max_coast_fp32": ("forecast_mpc_crowdmac_tracks_dropouts_max_coast_tuned", {
        0.0: ((0.102, 0.882, 0.016), {
            ("forecast_mpc_crowdmac_tracks_dropouts_retuned", DROPOUTS_RETUNED): ((38, 39), (37, 19)),
            ("forecast_mpc_crowdmac_tracks_dropouts_tuned", DROPOUTS_IID): ((30, 36), (34, 27)),
            ("forecast_mpc_crowdmac_tracks_dropouts", DROPOUTS_IID): ((67, 35), (43, 23)),
            ("forecast_mpc_constant_velocity_coast_tuned", TRACKERS_FP32): ((33, 40), (35, 31)),
            ("forecast_mpc_constant_velocity_coast", RECORDS): ((45, 44), (41, 23)),
            ("forecast_mpc_oracle", RECORDS): ((10, 54), (49, 2))})}),
}


@pytest.mark.parametrize("set_name", sorted(ONE_PLANNER_SETS))
def test_a_one_planner_record_gives_the_quoted_numbers(set_name):
    agent, by_rate = ONE_PLANNER_SETS[set_name]
    path, by_key = records_of_set(set_name)
    assert set(by_key) == {(agent, rate) for rate in by_rate}
    for rate, (rates, pairs) in by_rate.items():
        r = by_key[(agent, rate)]
        assert (r["collision_rate"], r["success_rate"], r["timeout_rate"]) == pytest.approx(rates), rate
        if rate == 0.0:
            lo, hi = r["success_rate_ci"]
            assert lo < 0.90 < hi < 0.91  # as quoted: below 0.90, an interval that does not exclude it
        assert_pairs(path, f"{agent}:{rate}", pairs)


def test_the_social_force_records_give_the_quoted_numbers():
    """docs/navigation.md, "A model-based forecast": the two settings, and the tuned one against the
    trackers, the CrowdMAC heads and the oracle, paired by seed ((successes, collisions) only here / only there)."""
    path, by_key = records_of_set("social_force_fp32")
    quoted = {("forecast_mpc_social_force", 0.0): (0.046, 0.902, 0.052), ("forecast_mpc_social_force_tuned", 0.0): (0.052, 0.908, 0.04),
              ("forecast_mpc_social_force", 0.3): (0.338, 0.564, 0.098), ("forecast_mpc_social_force_tuned", 0.3): (0.338, 0.584, 0.078)}
    assert_rates(by_key, quoted)
    # as quoted: 90.8% [87.9, 93.0], above 0.90 with an interval that does not exclude less
    assert by_key[("forecast_mpc_social_force_tuned", 0.0)]["success_rate_ci"] == pytest.approx([0.879, 0.930], abs=5e-4)
    tuned = "forecast_mpc_social_force_tuned"
    pairs = {0.0: {("forecast_mpc_constant_velocity_coast_tuned", TRACKERS_FP32): ((40, 34), (19, 40)),
                   ("forecast_mpc_constant_velocity_tuned", TRACKERS_FP32): ((41, 35), (21, 40)),
                   ("forecast_mpc_crowdmac_tracks_tuned", TUNED_FP32): ((50, 35), (20, 39)),
                   ("forecast_mpc_crowdmac_tracks_dropouts_tuned", DROPOUTS_IID): ((45, 38), (22, 40)),
                   ("forecast_mpc_social_force", SOCIAL_FORCE): ((31, 28), (19, 16)),
                   ("forecast_mpc_oracle", RECORDS): ((9, 40), (26, 4))},
             0.3: {("forecast_mpc_constant_velocity_coast_tuned", TRACKERS_FP32): ((70, 90), (75, 84)),
                   ("forecast_mpc_crowdmac_tracks_tuned", TUNED_FP32): ((62, 96), (77, 73)),
                   ("forecast_mpc_constant_velocity_tuned", TRACKERS_FP32): ((167, 54), (46, 197)),
                   ("forecast_mpc_crowdmac_tracks_dropouts_tuned", DROPOUTS_IID): ((72, 96), (83, 86)),
                   ("forecast_mpc_social_force", SOCIAL_FORCE): ((65, 55), (64, 64)),
                   ("forecast_mpc_oracle", RECORDS): ((4, 196), (166, 2))}}
    # the same comparison at miss 0 with the shared setting on both sides (no caution tuned for either)
    shared = {("forecast_mpc_constant_velocity_coast", RECORDS): ((41, 30), (18, 28)),
              ("forecast_mpc_constant_velocity", RECORDS): ((39, 36), (21, 32)),
              ("forecast_mpc_crowdmac_tracks", RECORDS): ((76, 37), (22, 30))}
    assert_pairs(path, "forecast_mpc_social_force:0.0", shared)
    for rate, against in pairs.items():
        assert_pairs(path, f"{tuned}:{rate}", against)


def test_the_social_force_fit_records_give_the_quoted_numbers():
    """docs/navigation.md, "Solving for the desired velocity": both settings, each against the planners of
    its kind ((successes, collisions) only here / only there, paired by seed)."""
    path, by_key = records_of_set("social_force_fit_fp32")
    fit, tuned = "forecast_mpc_social_force_fit", "forecast_mpc_social_force_fit_tuned"
    quoted = {(fit, 0.0): (0.034, 0.932, 0.034), (tuned, 0.0): (0.038, 0.944, 0.018),
              (fit, 0.3): (0.288, 0.596, 0.116), (tuned, 0.3): (0.304, 0.62, 0.076)}
    assert_rates(by_key, quoted)
    # as quoted: both intervals at miss 0 lie above 0.90
    assert by_key[(tuned, 0.0)]["success_rate_ci"] == pytest.approx([0.920, 0.961], abs=5e-4)
    assert by_key[(fit, 0.0)]["success_rate_ci"] == pytest.approx([0.906, 0.951], abs=5e-4)
    tuned_pairs = {0.0: {("forecast_mpc_social_force_tuned", SOCIAL_FORCE): ((32, 14), (12, 19)),
                         ("forecast_mpc_constant_velocity_coast_tuned", TRACKERS_FP32): ((42, 18), (12, 40)),
                         ("forecast_mpc_constant_velocity_tuned", TRACKERS_FP32): ((42, 18), (14, 40)),
                         ("forecast_mpc_crowdmac_tracks_tuned", TUNED_FP32): ((55, 22), (16, 42)),
                         ("forecast_mpc_crowdmac_tracks_dropouts_tuned", DROPOUTS_IID): ((44, 19), (13, 38)),
                         ("forecast_mpc_oracle", RECORDS): ((11, 24), (19, 4))},
                   0.3: {("forecast_mpc_social_force_tuned", SOCIAL_FORCE): ((82, 64), (59, 76)),
                         ("forecast_mpc_constant_velocity_coast_tuned", TRACKERS_FP32): ((84, 86), (70, 96)),
                         ("forecast_mpc_constant_velocity_tuned", TRACKERS_FP32): ((189, 58), (47, 215)),
                         ("forecast_mpc_crowdmac_tracks_tuned", TUNED_FP32): ((79, 95), (80, 93)),
                         ("forecast_mpc_crowdmac_tracks_dropouts_tuned", DROPOUTS_IID): ((90, 96), (80, 100)),
                         ("forecast_mpc_oracle", RECORDS): ((8, 182), (151, 4))}}
    shared_pairs = {0.0: {("forecast_mpc_social_force", SOCIAL_FORCE): ((37, 22), (14, 20)),
                          ("forecast_mpc_constant_velocity_coast", RECORDS): ((48, 22), (12, 28)),
                          ("forecast_mpc_constant_velocity", RECORDS): ((40, 22), (11, 28)),
                          ("forecast_mpc_crowdmac_tracks", RECORDS): ((77, 23), (16, 30))},
                    0.3: {("forecast_mpc_social_force", SOCIAL_FORCE): ((73, 57), (54, 79)),
                          ("forecast_mpc_constant_velocity_coast", RECORDS): ((91, 63), (50, 96)),
                          ("forecast_mpc_constant_velocity", RECORDS): ((174, 63), (44, 213)),
                          ("forecast_mpc_crowdmac_tracks", RECORDS): ((108, 106), (88, 101))}}
    for name, pairs in ((tuned, tuned_pairs), (fit, shared_pairs)):
        for rate, against in pairs.items():
            assert_pairs(path, f"{name}:{rate}", against)


def test_collector_refuses_a_record_of_another_miss_mode(tmp_path):
    from scripts.collect_navigation_records import load_record

    rec, eps = tmp_path / "r.json", tmp_path / "e.json"
    rec.write_text(json.dumps({"miss_rate": 0.3, "episodes": 500, "miss_mode": "track"}))
    eps.write_text(json.dumps([{"seed": 1000 + i, "outcome": "success", "steps": 30} for i in range(500)]))
    assert load_record(rec, eps, 0.3, "track")["outcomes"] == "S" * 500
    with pytest.raises(SystemExit, match="expected 0.3 / 500 / iid"):
        load_record(rec, eps, 0.3)


def test_collector_keeps_a_recorded_record_only_when_asked(tmp_path, monkeypatch, capsys):
    import scripts.collect_navigation_records as collect

    runs = tmp_path / "runs"
    (runs / "a").mkdir(parents=True)
    eps = [{"seed": 1000 + i, "outcome": "collision" if i % 4 == 0 else "success", "steps": 20} for i in range(500)]
    for name in ("x", "y"):
        (runs / f"a/{name}.json").write_text(json.dumps({"agent": name, "miss_rate": 0.3, "episodes": 500,
                                                         "miss_mode": "iid", "collision_rate": 0.25}))
        (runs / f"a/{name}.episodes.json").write_text(json.dumps(eps))
    sources = [(n, None, True, {0.3: (f"a/{n}.json", f"a/{n}.episodes.json")}) for n in ("x", "y")]
    monkeypatch.setattr(collect, "ROOT", tmp_path)
    monkeypatch.setitem(collect.SETS, "t", (lambda: sources, "out.json", "test set."))
    collect.main(["--set", "t"])
    first = json.loads((tmp_path / "out.json").read_text())["records"]
    (runs / "a/x.episodes.json").unlink()  # a run folder lost
    with pytest.raises(SystemExit, match="missing .*x.episodes.json.*--keep-recorded"):
        collect.main(["--set", "t"])
    collect.main(["--set", "t", "--keep-recorded"])
    assert "1 kept as recorded (run files gone): a/x.json" in capsys.readouterr().out
    assert json.loads((tmp_path / "out.json").read_text())["records"] == first
    (runs / "a/y.json").unlink()  # a record never collected is still refused
    monkeypatch.setitem(collect.SETS, "t", (lambda: sources, "other.json", "test set."))
    with pytest.raises(SystemExit, match="missing .*x.episodes.json"):
        collect.main(["--set", "t", "--keep-recorded"])


def test_collector_matches_a_seed_tag_inside_a_run_folder_name(tmp_path, monkeypatch):
    """A continued run's folder (``ppo_a_s2_200k/best.zip``) is listed as agent ``ppo_a_200k`` seed 2;
    another agent or seed is refused."""
    import scripts.collect_navigation_records as collect

    (tmp_path / "runs/a").mkdir(parents=True)
    (tmp_path / "runs/a/r.json").write_text(json.dumps({"agent": "runs/x/ppo_a_s2_200k/best.zip", "miss_rate": 0.0,
                                                       "episodes": 500, "miss_mode": "iid"}))
    eps = [{"seed": 1000 + i, "outcome": "success", "steps": 20} for i in range(500)]
    (tmp_path / "runs/a/r.episodes.json").write_text(json.dumps(eps))
    monkeypatch.setattr(collect, "ROOT", tmp_path)
    for agent, seed, ok in (("ppo_a_200k", 2, True), ("ppo_a", 2, True), ("ppo_b_200k", 2, False),
                            ("ppo_a_200k", 1, False)):
        files = {0.0: ("a/r.json", "a/r.episodes.json")}
        monkeypatch.setitem(collect.SETS, "t", (lambda: [(agent, seed, False, files)], "out.json", "test set."))
        if ok:
            collect.main(["--set", "t"])
            assert json.loads((tmp_path / "out.json").read_text())["records"][0]["agent"] == agent
        else:
            with pytest.raises(SystemExit, match="listed here as"):
                collect.main(["--set", "t"])


def test_records_file_errors_name_what_is_wrong(tmp_path):
    bad = tmp_path / "r.json"
    rec = {"agent": "x", "training_seed": None, "miss_rate": 0.3, "outcomes": "SC", "steps": [3]}
    for doc, match in (("{nope", "not JSON"), ('{"records": 3}', "not a records file"),
                       (json.dumps({"records": [rec]}), "of one length"),
                       (json.dumps({"records": [{**rec, "steps": [3, 4], "outcomes": "SX"}]}), "outcome codes"),
                       (json.dumps({"records": [{**rec, "steps": [3, 4]}] * 2}), "2 records are")):
        bad.write_text(doc)
        with pytest.raises(ValueError, match=match):
            episodes_from_records(bad, "x:0.3")


def test_the_figure_is_drawn(tmp_path):
    from benchmarks.plot_navigation_records import agent_order, main

    recs = records()
    order = agent_order(recs)

    def mean_collisions(agent):
        vals = [r["collision_rate"] for r in recs if r["agent"] == agent and r["miss_rate"] == 0.3]
        return sum(vals) / len(vals)

    planners = [a for a in order if not a.startswith("ppo_")]
    assert order[:len(planners)] == planners  # planners first, then PPO agents, each best first
    for group in (planners, order[len(planners):]):
        assert [mean_collisions(a) for a in group] == sorted(mean_collisions(a) for a in group)
    main(["--records", str(RECORDS), "--out", str(tmp_path / "n.png")])
    assert (tmp_path / "n.png").stat().st_size > 10_000


def test_compare_cli_names_a_missing_entry(capsys):
    with pytest.raises(SystemExit):
        compare_main(["--records", str(RECORDS), "ppo_past_s0:0.3", "ppo_nothing:0.3"])
    assert "no record 'ppo_nothing:0.3'" in capsys.readouterr().err


def test_fp32_rerun_on_the_bf16_machine_reproduces_the_records():
    # the README's claim: with CROWDMAC_DTYPE=fp32 the bf16 machine gives the fp32 machine's episodes
    published = {(r["agent"], r["miss_rate"]): r for r in records()}
    for r in records(TUNED_FP32):
        if r["agent"] == "forecast_mpc_crowdmac_tracks":
            old = published[(r["agent"], r["miss_rate"])]
            assert (r["outcomes"], r["steps"]) == (old["outcomes"], old["steps"])
