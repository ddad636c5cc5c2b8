import json

import numpy as np
import pytest

pytest.importorskip("torch")

from benchmarks import robustness  # noqa: E402
from benchmarks.robustness_report import forecast_table, slope  # noqa: E402

KEYS = {"dataset", "scene", "miss_mode", "miss_rate", "forecaster", "ad_js", "fd_js", "n_windows"}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rob")
    argv = ["--part", "forecast", "--quick", "--sim-scenes", "crossing", "--eth-scenes", "zara1", "--workers", "2",
            "--out", str(out)]
    robustness.main(argv)
    return out, argv


def test_schema_and_files(quick_run):
    out, _ = quick_run
    records = json.loads((out / "forecast.json").read_text())
    assert records and all(set(r) == KEYS for r in records)
    assert {r["dataset"] for r in records} == {"sim", "eth_ucy"}
    assert {"persistence", "mean", "flow", "constant_velocity"} <= {r["forecaster"] for r in records}
    assert (out / "forecast_robustness.png").stat().st_size > 10_000
    assert "slope" in (out / "forecast.md").read_text()


def test_more_misses_never_help_persistence(quick_run):
    out, _ = quick_run
    records = json.loads((out / "forecast.json").read_text())
    for (ds, sc, mode) in {(r["dataset"], r["scene"], r["miss_mode"]) for r in records}:
        rows = sorted((r["miss_rate"], r["ad_js"]) for r in records if r["forecaster"] == "persistence"
                      and (r["dataset"], r["scene"], r["miss_mode"]) == (ds, sc, mode))
        ads = [a for _, a in rows]
        assert all(b >= a - 1e-9 for a, b in zip(ads, ads[1:])), (ds, sc, mode, rows)


def same_records(a, b) -> bool:
    """Equal records (lists, dicts, values), floats to 1e-12: a margin for results from different
    processes, which have been bit-identical since the numba fix (benchmarks/parallel.py)."""
    if isinstance(a, float) or isinstance(b, float):
        return a == pytest.approx(b, rel=1e-12, abs=1e-15, nan_ok=True)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same_records(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(same_records(x, y) for x, y in zip(a, b))
    return a == b


def test_same_arguments_same_numbers(quick_run, tmp_path):
    """The same settings in this process (1 worker) give the records the 2 spawned workers gave, in order."""
    out, argv = quick_run
    argv = [a if a != str(out) else str(tmp_path) for a in argv]
    argv[argv.index("--workers") + 1] = "1"
    robustness.main(argv)
    assert same_records(json.loads((out / "forecast.json").read_text()), json.loads((tmp_path / "forecast.json").read_text()))


def test_navigation_part_quick(tmp_path):
    pytest.importorskip("stable_baselines3")
    for workers in ("2", "1"):
        robustness.main(["--part", "navigation", "--quick", "--episodes", "2", "--workers", workers,
                         "--out", str(tmp_path / workers)])
    records = json.loads((tmp_path / "2" / "navigation.json").read_text())
    assert same_records(records, json.loads((tmp_path / "1" / "navigation.json").read_text()))
    keys = {"agent", "miss_mode", "miss_rate", "episodes", "success_rate", "collision_rate", "timeout_rate",
            "nav_time_s", "path_length_m", "min_distance_m", "discomfort_freq"}
    assert records and all(keys <= set(r) for r in records)
    for r in records:
        assert r["success_rate"] + r["collision_rate"] + r["timeout_rate"] == pytest.approx(1.0)
    assert (tmp_path / "2" / "navigation_robustness.png").exists()


def test_slope_and_table():
    assert slope([0, 0.5], [0.1, 0.3]) == pytest.approx(0.4)
    rec = [{"dataset": "sim", "scene": "a", "miss_mode": "iid", "miss_rate": r, "forecaster": "persistence",
            "ad_js": 0.1 + r, "fd_js": 0.2, "n_windows": 3} for r in (0.0, 0.5)]
    assert "+1.000" in forecast_table(rec)


def test_ppo_comparison_reports_reduction_and_gap_closed():
    pytest.importorskip("stable_baselines3")
    from agents import seeds_of
    from benchmarks.robustness_navigation import ppo_comparison

    stems = {n: seeds_of(n) for n in ("ppo_crowdmac", "ppo_crowdmac_tracks", "ppo_past", "ppo_oracle",
                                      "ppo_persistence")}
    if not all(stems.values()):
        pytest.skip("needs shipped ppo_crowdmac, ppo_crowdmac_tracks, ppo_past, ppo_oracle and ppo_persistence")
    collided = {"ppo_past": range(0, 8), "ppo_crowdmac": range(0, 5), "ppo_crowdmac_tracks": range(0, 4),
                "ppo_oracle": range(0, 2), "ppo_persistence": range(0, 6)}  # of 10 seeds
    per_episode = {(s, 0.3): [{"seed": i, "outcome": "collision" if i in collided[n] else "success", "steps": 40}
                              for i in range(10)]
                   for n, ss in stems.items() for s in ss}
    table = ppo_comparison(per_episode, [0.3])
    rows = [line for line in table.splitlines() if line.startswith(f"| {stems['ppo_crowdmac'][0]} ")]
    # 0.5 against 0.8: 3 discordant seeds, 37.5% fewer, half of the 0.8 - 0.2 gap closed
    assert rows and "| 0 / 3 |" in rows[0] and "+37.5%" in rows[0] and "+50.0%" in rows[0]
    rows = [line for line in table.splitlines() if line.startswith(f"| {stems['ppo_crowdmac_tracks'][0]} ")]
    assert rows and "| 0 / 4 |" in rows[0] and "+50.0%" in rows[0] and "+66.7%" in rows[0]  # 0.4 against 0.8
    # against the layout control (0.6): 2 discordant seeds, a third fewer, half of the 0.6 - 0.2 gap
    assert (f"| {stems['ppo_crowdmac_tracks'][0]} / {stems['ppo_persistence'][0]} / {stems['ppo_oracle'][0]} | 0.3 "
            "| 0.400 | 0.600 | 0.200 | 0 / 2 |") in table
    row = [line for line in table.splitlines() if line.startswith(f"| {stems['ppo_crowdmac_tracks'][0]} / "
                                                                  f"{stems['ppo_persistence'][0]} ")][0]
    assert "+33.3%" in row and "+50.0%" in row
    row = [line for line in table.splitlines() if line.startswith(f"| {stems['ppo_persistence'][0]} / "
                                                                  f"{stems['ppo_past'][0]} ")][0]
    assert "| 0 / 2 |" in row and "+25.0%" in row  # 0.6 against 0.8
    if len(stems["ppo_crowdmac"]) > 1:  # every seed alike here: pooled, the discordant counts add up
        k = len(stems["ppo_crowdmac"])
        pooled_row = [line for line in table.splitlines()
                      if line.startswith(f"| ppo_crowdmac / ppo_past: {k} seeds pooled ")]
        assert pooled_row and f"| 0 / {3 * k} |" in pooled_row[0] and "+37.5%" in pooled_row[0]
    worse = {k: (v if k[0] not in stems["ppo_oracle"] else per_episode[(stems["ppo_past"][0], 0.3)])
             for k, v in per_episode.items()}  # an oracle that collides as often as past: no gap to close
    rows = [line for line in ppo_comparison(worse, [0.3]).splitlines() if line.startswith(f"| {stems['ppo_crowdmac'][0]} ")]
    assert "n/a (oracle no better)" in rows[0] and "nan" not in rows[0]
    assert ppo_comparison({}, [0.3]) == ""


def test_navigation_jobs_share_a_forecaster_family_per_rate():
    from benchmarks.robustness_navigation import SEEDS_PER_SHARED_JOB, _evaluation_cost, evaluation_jobs

    names = ("straight", "forecast_mpc_crowdmac_refined", "ppo_crowdmac", "ppo_crowdmac_s1", "forecast_mpc",
             "ppo_oracle", "forecast_mpc_oracle", "forecast_mpc_constant_velocity")
    evals = [(n, r) for n in names for r in (0.0, 0.3)]
    seeds = list(range(1000, 1000 + SEEDS_PER_SHARED_JOB + 3))
    jobs = evaluation_jobs(evals, seeds, 1)
    crowdmac = ("forecast_mpc_crowdmac_refined", "ppo_crowdmac", "ppo_crowdmac_s1", "forecast_mpc")  # one base model
    k = SEEDS_PER_SHARED_JOB
    parts = [tuple(seeds[i:i + k]) for i in range(0, len(seeds), k)]  # the last one shorter
    assert len(parts) >= 2
    first = parts[0]
    assert sorted(job[:3] for job in jobs) == sorted(
        [(crowdmac, r, part) for r in (0.0, 0.3) for part in parts]
        + [((n,), r, tuple(seeds)) for n in ("straight", "ppo_oracle", "forecast_mpc_oracle",
                                              "forecast_mpc_constant_velocity") for r in (0.0, 0.3)])  # oracle: alone
    assert all(job[3] == 1 for job in jobs)
    episodes = sorted((n, job[1], s) for job in jobs for n in job[0] for s in job[2])
    assert episodes == sorted((n, r, s) for n, r in evals for s in seeds)  # each episode once
    assert _evaluation_cost((crowdmac, 0.0, first, 1)) > _evaluation_cost((("forecast_mpc_oracle",), 0.0, first, 1))


def test_merged_episodes_come_back_in_seed_order_and_are_checked():
    from benchmarks.robustness_navigation import merge_episodes

    evals = [("a", 0.0), ("b", 0.0)]
    jobs = [(("a", "b"), 0.0, (1000, 1001), 1), (("a", "b"), 0.0, (1002,), 1)]
    ep = lambda *seeds: [{"seed": s} for s in seeds]  # noqa: E731
    done = [[ep(1000, 1001), ep(1000, 1001)], [ep(1002), ep(1002)]]
    assert merge_episodes(evals, jobs, done) == {("a", 0.0): ep(1000, 1001, 1002), ("b", 0.0): ep(1000, 1001, 1002)}
    with pytest.raises(ValueError, match="do not match"):
        merge_episodes(evals, jobs, [[ep(1001, 1000), ep(1000, 1001)], done[1]])
    with pytest.raises(ValueError, match="out of order"):
        merge_episodes(evals, jobs[::-1], done[::-1])
    with pytest.raises(ValueError, match="episode lists"):
        merge_episodes(evals, jobs, [done[0][:1], done[1]])


def test_track_misses_at_rate_zero_see_what_iid_sees():
    """The forecast part computes `track` at rate 0 as `iid` at rate 0 and copies its records."""
    for scene in ("crossing", "bottleneck"):
        iid = robustness.sim_windows(scene, "iid", 0.0, 14)  # more than one episode's windows
        track = robustness.sim_windows(scene, "track", 0.0, 14)
        np.testing.assert_array_equal(iid[0], track[0])
        np.testing.assert_array_equal(iid[1], track[1])
        assert all(np.array_equal(a, b) for fa, fb in zip(iid[2], track[2]) for a, b in zip(fa, fb))
    occl = robustness.sim_windows("crossing", "occlusion", 0.0, 3)  # occlusion misses even at rate 0
    assert not np.array_equal(occl[0], robustness.sim_windows("crossing", "iid", 0.0, 3)[0])


def test_copied_settings_keep_their_mode_and_place(quick_run):
    out, _ = quick_run
    records = json.loads((out / "forecast.json").read_text())
    at_zero = {(r["miss_mode"], r["forecaster"]): (r["ad_js"], r["fd_js"])
               for r in records if r["dataset"] == "sim" and r["miss_rate"] == 0.0}
    assert {m for m, _ in at_zero} == {"iid", "track", "occlusion"}
    assert all(at_zero[("track", f)] == at_zero[("iid", f)] for m, f in at_zero if m == "iid")
    modes = [r["miss_mode"] for r in records if r["dataset"] == "sim"]
    assert modes == sorted(modes, key=robustness.SIM_MODES.index)  # settings in the grid's order


@pytest.mark.parametrize("argv, message", [(["--windows", "0"], "--windows must be >= 1"),
                                           (["--episodes", "0"], "--episodes must be >= 1"),
                                           (["--rates", "0.3", "1.5"], "in [0, 1], got [1.5]"),
                                           (["--workers", "0"], "--workers must be >= 1")])
def test_bad_arguments_are_refused_before_any_work(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit):
        robustness.main([*argv, "--out", str(tmp_path / "out")])
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_table_says_which_windows_and_which_command(quick_run):
    out, argv = quick_run
    head = (out / "forecast.md").read_text().splitlines()
    assert "the first 6 of each sim setting, 8 evenly spaced of each ETH-UCY scene" in head[0]
    assert head[2] == f"Command: `python benchmarks/robustness.py {' '.join(argv)}`"


def test_ppo_comparison_pairs_the_plan_agents_with_their_own_oracle():
    pytest.importorskip("stable_baselines3")
    from agents import seeds_of
    from benchmarks.robustness_navigation import PLAN_COMPARISON, ppo_comparison

    stems = {n: seeds_of(n) for n in PLAN_COMPARISON}
    if not all(stems.values()):
        pytest.skip(f"needs shipped {PLAN_COMPARISON}")
    policy, past, oracle = PLAN_COMPARISON
    collided = {policy: range(0, 3), past: range(0, 9), oracle: range(0, 1)}  # of 10 seeds
    per_episode = {(s, 0.0): [{"seed": i, "outcome": "collision" if i in collided[n] else "success", "steps": 40}
                              for i in range(10)]
                   for n, ss in stems.items() for s in ss}
    table = ppo_comparison(per_episode, [0.0])
    row = [line for line in table.splitlines()
           if line.startswith(f"| {stems[policy][0]} / {stems[past][0]} / {stems[oracle][0]} | 0.0 ")]
    # 0.3 against 0.9 with an oracle at 0.1: two thirds fewer, 75% of the gap closed
    assert row and "| 0.300 | 0.900 | 0.100 | 0 / 6 |" in row[0] and "+66.7%" in row[0] and "+75.0%" in row[0]
