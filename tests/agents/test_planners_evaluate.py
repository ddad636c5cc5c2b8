import json
import math

import numpy as np
import pytest

import agents
from agents.evaluate import evaluate, main as evaluate_main, mcnemar_exact, parse_seeds, wilson
from agents.planners import PEAK, SamplingMPC, StraightPlanner, make_planner
from crowdnav_env import CrowdNavEnv


def test_straight_heads_for_the_goal():
    obs = {"robot": np.array([3.0, -4.0, 0, 0, 0, 0, 1, 0], np.float32)}
    np.testing.assert_allclose(StraightPlanner().predict(obs), [0.6, -0.8], rtol=1e-6)


def test_mpc_steers_around_a_person_ahead_and_goes_straight_when_free():
    from crowdnav_env.density import WorldGrid

    grid = WorldGrid()
    empty = np.zeros((12, 80, 80), np.float32)
    robot = np.array([5.0, 0.0, 0, 0, 0.0, 0.0, 1, 0], np.float32)  # goal 5 m east
    obs = {"robot": robot, "density": np.zeros((8, 80, 80), np.float32), "forecast": empty}
    p = make_planner("forecast_mpc_oracle")
    np.testing.assert_allclose(p.predict(obs), [1.0, 0.0], atol=1e-6)
    blocked = np.repeat(grid.rasterize(np.array([[1.0, 0.0]]))[None], 12, axis=0)  # someone 1 m ahead
    obs["forecast"] = blocked
    p.reset()
    a = p.predict(obs)
    assert abs(a[1]) > 0.3 or np.hypot(*a) < 0.5  # sidesteps or waits, does not walk into them
    cost, v1 = p.costs(obs)
    assert cost.shape == v1.shape[:1] and np.isfinite(cost).all()


def test_every_forecast_planner_shares_one_setting():
    from agents.planners import FORECAST_TUNED, PLANNER_V0, MPCParams

    for name in ("forecast_mpc", "forecast_mpc_oracle", "forecast_mpc_constant_velocity",
                 "forecast_mpc_constant_velocity_coast", "forecast_mpc_persistence"):
        assert make_planner(name).params == FORECAST_TUNED, name
    assert make_planner("forecast_mpc_calibrated").params.w_progress == FORECAST_TUNED.w_progress > 0
    assert PLANNER_V0 == MPCParams() and MPCParams().w_progress == 0.0  # the first setting, reproducible


@pytest.mark.parametrize("name, params, forecaster, caution", [
    ("forecast_mpc_crowdmac_tracks_tuned", "TRACKS_TUNED", "crowdmac_tracks", (0.5, 3.0, 3.0)),
    ("forecast_mpc_crowdmac_tracks_dropouts_retuned", "DROPOUTS_TUNED", "crowdmac_tracks_dropouts", (0.5, 2.0, 3.0))])
def test_a_planner_tuned_for_its_forecast_differs_only_in_caution(name, params, forecaster, caution):
    from dataclasses import replace

    from agents import planners

    params = getattr(planners, params)
    p = make_planner(name)
    assert p.params == params != planners.FORECAST_TUNED and p.forecaster == forecaster
    # the setting validated on seeds 0-199 and tested in docs/navigation.md
    assert (params.threshold, params.w_progress, params.w_hard) == caution
    # only the caution differs: the candidates, horizon and margin threshold are the shared ones
    shared = planners.FORECAST_TUNED
    assert replace(params, w_progress=shared.w_progress, w_hard=shared.w_hard) == shared
    assert agents.forecaster_of(name) == forecaster


def test_tuned_planners_are_the_exceptions():
    from agents.planners import FORECAST_TUNED, TRACKS_TUNED

    names = agents.available(crowdmac=True)
    assert names.index("forecast_mpc_crowdmac_tracks_tuned") == names.index("forecast_mpc_crowdmac_tracks") + 1
    assert "forecast_mpc_crowdmac_tracks_tuned" not in agents.available(crowdmac=False)
    # the head fine-tuned on persistent dropouts, with the shared caution and with the tracks head's
    p = make_planner("forecast_mpc_crowdmac_tracks_dropouts_tuned")
    assert p.params == TRACKS_TUNED and p.forecaster == "crowdmac_tracks_dropouts"
    assert make_planner("forecast_mpc_crowdmac_tracks_dropouts").params == FORECAST_TUNED
    assert names.index("forecast_mpc_crowdmac_tracks_dropouts_tuned") == names.index("forecast_mpc_crowdmac_tracks_dropouts") + 1
    # the trackers with the same re-tuning (a grid of their own on seeds 0-199 picked the same point)
    from agents.planners import CV_TUNED, NAMED_PLANNERS

    assert CV_TUNED == TRACKS_TUNED
    assert {"forecast_mpc_constant_velocity_coast_tuned", "forecast_mpc_constant_velocity_tuned",
            "forecast_mpc_crowdmac_tracks_tuned"} <= set(NAMED_PLANNERS)
    for fc in ("constant_velocity", "constant_velocity_coast"):
        p = make_planner(f"forecast_mpc_{fc}_tuned")
        assert p.params == CV_TUNED and p.forecaster == fc and p.name == f"forecast_mpc_{fc}_tuned"
        no_crowdmac = agents.available(crowdmac=False)
        assert no_crowdmac.index(f"forecast_mpc_{fc}_tuned") == no_crowdmac.index(f"forecast_mpc_{fc}") + 1


def test_the_every_step_fusion_of_the_tracks_head_and_the_tracker_has_its_own_caution():
    """forecast_mpc_crowdmac_tracks_max_coast_tuned: at every step the cell-wise max that
    forecast_every=3 with the coasting tracker between fuses; tuned on seeds 0-199, not in the default run."""
    from agents.planners import TRACKS_MAX_COAST_TUNED
    from crowdnav_env.forecasters import MaxForecaster, resolve_forecaster

    p = make_planner("forecast_mpc_crowdmac_tracks_max_coast_tuned")
    assert p.params == TRACKS_MAX_COAST_TUNED and p.forecaster == "crowdmac_tracks_max_coast"
    assert (p.params.threshold, p.params.w_progress, p.params.w_hard) == (0.6, 2.0, 6.0)
    assert p.name not in agents.available(crowdmac=True)
    if _has_tracks():
        fused = resolve_forecaster("crowdmac_tracks_max_coast")
        assert isinstance(fused, MaxForecaster) and fused.needs_points
        assert fused.parts[1].name == "constant_velocity_coast"


def _has_tracks() -> bool:
    import crowdmac

    return crowdmac.weights_path("sim").exists() and crowdmac.refiner_path("sim", tracks=True).exists()


@pytest.mark.parametrize("fc, tuned", [("social_force", "SOCIAL_FORCE_TUNED"),
                                      ("social_force_fit", "SOCIAL_FORCE_FIT_TUNED"),
                                      ("social_force_fit_online", "SOCIAL_FORCE_FIT_ONLINE_TUNED")])
def test_social_force_planners_are_in_the_default_run_with_their_own_caution(fc, tuned):
    from agents import planners

    names = agents.available(crowdmac=False)  # no CrowdMAC needed: a tracker and the crowd model
    assert names.index(f"forecast_mpc_{fc}_tuned") == names.index(f"forecast_mpc_{fc}") + 1
    assert make_planner(f"forecast_mpc_{fc}").params == planners.FORECAST_TUNED
    p = make_planner(f"forecast_mpc_{fc}_tuned")
    assert p.params == getattr(planners, tuned) != planners.FORECAST_TUNED and p.forecaster == fc


def test_dropouts_head_has_its_own_caution_beside_the_borrowed_one():
    from agents.planners import DROPOUTS_TUNED, TRACKS_TUNED

    assert DROPOUTS_TUNED != TRACKS_TUNED
    # evaluated by name, like forecast_mpc_calibrated, but not in the default run (its 5-minute budget)
    assert "forecast_mpc_crowdmac_tracks_dropouts_retuned" not in agents.available(crowdmac=True)


def test_progress_term_stops_orbiting_the_goal():
    """Nobody around, goal 3 m east, last action 15 deg off the goal direction, point-robot loop. Every
    plan reaches the goal within the horizon (end cost 0), so without w_progress the smoothness term
    keeps the heading offset and the robot circles the goal (what most validation timeouts did)."""
    from agents.planners import FORECAST_TUNED, PLANNER_V0

    empty = {"density": np.zeros((8, 80, 80), np.float32), "forecast": np.zeros((12, 80, 80), np.float32)}
    goal, reached = np.array([3.0, 0.0]), {}
    for label, params in (("old", PLANNER_V0), ("new", FORECAST_TUNED)):
        p = SamplingMPC(params, forecaster="oracle")
        p._last = np.array([np.cos(np.radians(-15)), np.sin(np.radians(-15))])
        pos, reached[label] = np.zeros(2), None
        for step in range(20):  # 8 s
            a = p.predict({"robot": np.array([*(goal - pos), 0, 0, *pos, 1, 0], np.float32), **empty})
            seg = pos + np.linspace(0, 1, 9)[:, None] * (a * 0.4)  # 0.4 s frames
            pos = seg[-1]
            if np.hypot(*(seg - goal).T).min() < 0.3:  # the env's success radius
                reached[label] = step + 1
                break
    assert reached["old"] is None  # orbits for 8 s from 3 m
    assert reached["new"] is not None and reached["new"] <= 9  # ~3 m at 1 m/s


def test_density_sampling_normalised_to_one_person_peak():
    from crowdnav_env.density import WorldGrid

    p = SamplingMPC(forecaster="oracle")
    m = WorldGrid().rasterize(np.array([[0.1, 0.1]]))[None]
    rho = p._sample(m, np.array([[[0.1, 0.1]]]))
    assert 0.9 < rho[0, 0] < 1.05 and np.isclose(PEAK, 1 / (2 * np.pi * 9))


def test_lead_gain_scales_each_forecast_frame():
    from crowdnav_env.density import WorldGrid

    from agents.planners import MPCParams

    m = WorldGrid().rasterize(np.array([[0.1, 0.1]]))
    plans = np.full((1, 24, 2), 0.1)  # a plan standing on the spot at every 0.2 s sample
    gain = tuple(float(k + 2) for k in range(12))  # forecast frame k+1 (0.4 (k+1) s ahead) gets k+2
    plain, scaled = SamplingMPC(forecaster="oracle"), SamplingMPC(MPCParams(lead_gain=gain), forecaster="oracle")
    for person_frame in (0, 1, 5, 12):  # the person is on the spot in this frame only
        frames = np.zeros((13,) + m.shape, np.float32)
        frames[person_frame] = m
        base, got = plain._sample(frames, plans)[0], scaled._sample(frames, plans)[0]
        # sample j (t = 0.2 j s) reads frames j // 2 and (j + 1) // 2; only those seeing the person are > 0
        sees = [(j // 2 == person_frame) or ((j + 1) // 2 == person_frame) for j in range(1, 25)]
        assert np.array_equal(base > 0.5, np.array(sees))
        np.testing.assert_allclose(got, base * (1.0 if person_frame == 0 else gain[person_frame - 1]))
    with pytest.raises(ValueError, match="lead_gain"):
        MPCParams(lead_gain=(1.0, 2.0))  # not one per forecast frame
    with pytest.raises(ValueError, match="lead_gain"):
        MPCParams(lead_gain=(1.0,) * 11 + (float("nan"),))
    cal = agents.load("forecast_mpc_calibrated")
    assert cal.forecaster == "crowdmac" and len(cal.params.lead_gain) == 12 and min(cal.params.lead_gain) >= 1


def test_spread_grows_the_margin_with_lead_time():
    from crowdnav_env.density import WorldGrid

    from agents.planners import MPCParams

    grid = WorldGrid()
    person = grid.rasterize(np.array([[0.0, 0.0]]))
    future = np.repeat(person[None], 12, axis=0)  # the same person in every forecast frame
    plain = SamplingMPC(forecaster="constant_velocity")
    assert np.array_equal(plain._spread_out(future), future)  # spread 0: the forecast as it is
    wide = SamplingMPC(MPCParams(spread_mps=0.5), forecaster="constant_velocity")
    spread = wide._spread_out(future)
    probe = np.array([[[1.0, 0.0]]])  # 1 m from the person
    near = [plain._sample(future[k][None], probe)[0, 0] for k in range(12)]
    got = [wide._sample(spread[k][None], probe)[0, 0] for k in range(12)]
    # lead 0.4 s: a radius of 0.2 m (1 px) raises the density 1 m away a little; at 2.4 m of
    # radius (4.8 s) the probe is inside the plateau of the person's peak
    assert near[0] < got[0] < 0.8 and got[-1] > 0.95 and all(np.diff(got) >= 0)
    assert np.all(spread >= future) and spread.max() == pytest.approx(future.max())  # a max filter
    for bad in (float("nan"), float("inf"), -0.1):
        with pytest.raises(ValueError, match="spread_mps"):
            MPCParams(spread_mps=bad)
    # the planner scores its plans on the spread frames: with someone 1.4 m beside the straight line
    # to the goal no plan costs less (every term grows with density) and some cost more
    robot = np.array([5.0, 0.0, 0, 0, 0.0, 0.0, 1, 0], np.float32)  # goal 5 m east
    beside = np.repeat(grid.rasterize(np.array([[2.5, 1.4]]))[None], 12, axis=0)
    obs = {"robot": robot, "density": np.zeros((8, 80, 80), np.float32), "forecast": beside}
    base, spread_cost = plain.costs(obs)[0], wide.costs(obs)[0]
    assert (spread_cost >= base - 1e-12).all() and (spread_cost > base + 1e-9).sum() > 10


def test_calibrate_peak_gain_is_one_for_a_perfect_forecaster():
    from agents.tune import calibrate_peak_gain

    gain = calibrate_peak_gain("oracle", episodes=1, steps=2, miss_rate=0.0)
    assert len(gain) == 12 and np.allclose(gain, 1.0, atol=1e-3)
    with pytest.raises(ValueError, match="detections"):
        calibrate_peak_gain("constant_velocity", episodes=1, steps=1)


@pytest.mark.parametrize("name", ["straight", "reactive", "forecast_mpc_persistence", "forecast_mpc_oracle"])
def test_planners_run_an_episode(name):
    p = agents.load(name)
    env = CrowdNavEnv(forecaster=p.forecaster, miss_rate=0.3)
    obs, _ = env.reset(seed=0)
    p.reset()
    for _ in range(10):
        a = p.predict(obs)
        assert a.shape == (2,) and np.all(np.abs(a) <= 1.0 + 1e-6)
        obs, _, te, tr, _ = env.step(a)
        if te or tr:
            break


def test_forecast_mpc_default_is_crowdmac():
    assert agents.load("forecast_mpc").forecaster == "crowdmac"
    assert agents.load("forecast_mpc_constant_velocity").forecaster == "constant_velocity"
    with pytest.raises(ValueError):
        agents.load("forecast_mpc_nonsense")
    with pytest.raises(ValueError):
        agents.load("no_such_agent")


def test_evaluator_rates_sum_to_one_and_keys(tmp_path):
    rec, eps = evaluate("reactive", 6, 0.3, seeds=range(0, 10), progress=False, return_episodes=True)
    keys = {"agent", "miss_mode", "miss_rate", "episodes", "success_rate", "collision_rate", "timeout_rate",
            "nav_time_s", "path_length_m", "min_distance_m", "discomfort_freq"}
    assert keys <= set(rec) and set(rec) - keys == {k + "_ci" for k in keys - {"agent", "miss_mode", "miss_rate",
                                                                              "episodes"}}
    assert math.isclose(rec["success_rate"] + rec["collision_rate"] + rec["timeout_rate"], 1.0)
    assert rec["episodes"] == 6 and [e["seed"] for e in eps] == list(range(6))
    for k in ("success_rate", "collision_rate", "timeout_rate", "discomfort_freq"):
        lo, hi = rec[k + "_ci"]
        assert 0 <= lo <= rec[k] <= hi <= 1
    out = tmp_path / "r.json"
    cli = evaluate_main(["--agent", "straight", "--episodes", "3", "--seeds", "1000-1002", "--json", str(out),
                         "--no-progress"])
    assert json.loads(out.read_text()) == json.loads(json.dumps(cli))
    assert cli["episodes"] == 3 and cli["agent"] == "straight"


def test_same_seeds_same_crowd_for_every_agent():
    a = evaluate("straight", 3, 0.0, seeds=range(1000, 1003), progress=False, return_episodes=True)[1]
    b = evaluate("straight", 3, 0.0, seeds=range(1000, 1003), progress=False, return_episodes=True)[1]
    assert a == b


def test_workers_give_the_same_episodes_in_seed_order():
    # reactive at miss 0.3 on 5 seeds: outcomes differ between seeds, so a reordering would show
    one = evaluate("reactive", 5, 0.3, seeds=range(1000, 1005), progress=False, return_episodes=True)
    two = evaluate("reactive", 5, 0.3, seeds=range(1000, 1005), progress=False, return_episodes=True, workers=2)
    exact = ("seed", "outcome", "steps", "discomfort_steps")
    assert [{k: e[k] for k in exact} for e in two[1]] == [{k: e[k] for k in exact} for e in one[1]]
    # the float metrics to 1e-12: a min gap once differed by 1 ulp between processes (numba's cache,
    # fixed in crowdnav_env.social_force); the margin stays for what no run has shown
    for a, b in zip(two[1], one[1]):
        for key in ("path_length_m", "min_gap_m"):
            assert a[key] == pytest.approx(b[key], rel=1e-12, abs=1e-12)
    for key in ("success_rate", "collision_rate", "timeout_rate", "episodes"):
        assert two[0][key] == one[0][key]
    assert len({e["outcome"] for e in one[1]}) > 1
    with pytest.raises(ValueError, match="workers must be >= 1"):
        evaluate("straight", 1, 0.0, progress=False, workers=0)
    with pytest.raises(ValueError, match="--video"):
        evaluate("straight", 1, 0.0, progress=False, workers=2, video="x.gif")


def test_stats_helpers():
    assert wilson(0, 10)[0] == 0 and 0.0 < wilson(0, 10)[1] < 0.35
    assert parse_seeds("1000-1004") == [1000, 1001, 1002, 1003, 1004]
    r = mcnemar_exact([1] * 10 + [0] * 90, [0] * 100)
    assert r["a_only"] == 10 and r["b_only"] == 0 and math.isclose(r["p_value"], 2 / 2**10)
    assert mcnemar_exact([1, 0], [1, 0])["p_value"] == 1.0


def test_video_with_forecast_overlay(tmp_path):
    out = tmp_path / "v.gif"
    evaluate_main(["--agent", "forecast_mpc_persistence", "--episodes", "1", "--seeds", "1000-1000",
                   "--video", str(out), "--no-progress"])
    assert out.exists() and out.stat().st_size > 1000


def test_forecast_mpc_with_crowdmac_when_weights_exist():
    crowdmac = pytest.importorskip("crowdmac")
    try:
        crowdmac.load_pretrained("sim")
    except (FileNotFoundError, ValueError) as exc:
        pytest.skip(f"no CrowdMAC 'sim' weights yet ({exc})")
    rec = evaluate("forecast_mpc", 1, 0.3, seeds=[0], progress=False)
    assert rec["episodes"] == 1 and rec["agent"] == "forecast_mpc"


def test_available_lists_planners_and_hides_crowdmac_when_asked():
    names = agents.available(crowdmac=False)
    assert names[:2] == ["straight", "reactive"] and "forecast_mpc_oracle" in names
    assert "forecast_mpc" not in names and "forecast_mpc" in agents.available(crowdmac=True)


def test_available_hides_policies_whose_forecaster_is_missing(monkeypatch):
    if not agents.shipped():
        pytest.skip("no shipped policies")
    monkeypatch.setattr(agents, "_shipped_forecaster", lambda name: "crowdmac_refined" if "crowdmac" in name else None)
    bases = {agents._split_seed(s)[0] for s in agents.shipped()}
    assert bases <= set(agents.available(crowdmac=True))
    without = set(agents.available(crowdmac=False))
    assert {b for b in bases if "crowdmac" not in b} <= without and not {b for b in bases if "crowdmac" in b} & without


def test_paired_collision_test_matches_by_seed():
    from agents.evaluate import paired_collision_test

    a = [{"seed": s, "outcome": "collision" if s < 3 else "success"} for s in range(10)]
    b = [{"seed": s, "outcome": "success"} for s in reversed(range(10))]
    r = paired_collision_test(a, b)
    assert (r["a_only"], r["b_only"], r["n"]) == (3, 0, 10) and r["collision_rate_a"] == 0.3
    with pytest.raises(ValueError, match="not paired"):
        paired_collision_test(a, b[:-1])


def test_tune_grid_on_validation_seeds(tmp_path, monkeypatch):
    from agents.tune import main as tune_main, tune

    out = tmp_path / "t.jsonl"
    best, rows = tune("reactive", {"threshold": [0.15, 0.3]}, episodes=1, miss_rates=(0.0,), out=str(out))
    assert len(rows) == 2 and len(out.read_text().splitlines()) == 2
    assert best["threshold"] in (0.15, 0.3) and 0.0 <= best["mean_success"] <= 1.0
    with pytest.raises(ValueError, match="no MPC parameters"):
        tune("straight", {"threshold": [0.3]}, episodes=1)
    # a forecast planner's forecasts are remembered across settings; the results are those without
    from agents.planners import make_planner, with_params

    _, rows = tune("forecast_mpc_persistence", {"threshold": [0.5, 0.3]}, episodes=2, miss_rates=(0.3,))
    for row in rows:
        plain = evaluate(with_params(make_planner("forecast_mpc_persistence"), threshold=row["threshold"]), 2, 0.3,
                         seeds=range(2), progress=False)
        assert [row[k] for k in ("success_rate", "collision_rate", "nav_time_s")] == pytest.approx(
            [plain[k] for k in ("success_rate", "collision_rate", "nav_time_s")], nan_ok=True)
    # a JSON list is a tuple field's value: the planner gets a tuple (hashable, == a tuple default)
    import agents.tune as tune_mod

    seen = []

    def fake_evaluate(p, *args, **kwargs):
        seen.append(p.params)
        return {"success_rate": 1.0, "collision_rate": 0.0, "timeout_rate": 0.0, "nav_time_s": 20.0}

    monkeypatch.setattr(tune_mod, "evaluate", fake_evaluate)
    best, rows = tune("forecast_mpc_oracle", {"speeds": [[0.5, 1.0]], "switch_frames": [[2, 12]]}, episodes=1,
                      miss_rates=(0.0,))
    assert seen[0].speeds == (0.5, 1.0) and seen[0].switch_frames == (2, 12) and hash(seen[0])
    assert best["speeds"] == (0.5, 1.0) and json.loads(json.dumps(rows[0]))["speeds"] == [0.5, 1.0]
    with pytest.raises(SystemExit, match="JSON"):
        tune_main(["--grid", "{not json"])
    with pytest.raises(SystemExit, match="non-empty lists"):
        tune_main(["--grid", '{"threshold": 0.3}'])
    with pytest.raises(SystemExit):
        tune_main(["--grid", '{"threshold": [0.3]}', "--forecast-between", "constant_velocity_coast"])


def test_tune_runs_the_planner_at_the_forecast_rate_it_is_given():
    """--forecast-every / --forecast-between reach the tuning episodes: the rows say so and are those
    of the evaluator at that rate."""
    from agents.planners import make_planner, with_params
    from agents.tune import tune

    kw = dict(forecast_every=3, forecast_between="constant_velocity_coast")
    _, rows = tune("forecast_mpc_persistence", {"threshold": [0.5]}, episodes=2, miss_rates=(0.3,), **kw)
    assert rows[0]["forecast_every"] == 3 and rows[0]["forecast_between"] == "constant_velocity_coast"
    p = with_params(make_planner("forecast_mpc_persistence"), threshold=0.5)
    at_rate = evaluate(p, 2, 0.3, seeds=range(2), progress=False, **kw)
    assert rows[0]["nav_time_s"] == pytest.approx(at_rate["nav_time_s"], nan_ok=True)
    assert rows[0]["collision_rate"] == at_rate["collision_rate"]


def test_forecast_rate_options_reach_the_env_and_name_the_record():
    """--forecast-every / --forecast-between: the planner's env runs its forecaster every K steps,
    the cheaper one fused in between; the record says so, and several agents refuse them."""
    kw = dict(seeds=range(1000, 1002), progress=False, return_episodes=True)
    every = evaluate("forecast_mpc_persistence", 2, 0.3, forecast_every=3, **kw)
    fused = evaluate("forecast_mpc_persistence", 2, 0.3, forecast_every=3, forecast_between="constant_velocity_coast", **kw)
    two = evaluate("forecast_mpc_persistence", 2, 0.3, forecast_every=3, forecast_between="constant_velocity_coast",
                   workers=2, **kw)
    assert every[0]["agent"] == "forecast_mpc_persistence@every3"
    assert fused[0]["agent"] == "forecast_mpc_persistence@every3+constant_velocity_coast"
    assert [(e["outcome"], e["steps"]) for e in two[1]] == [(e["outcome"], e["steps"]) for e in fused[1]]
    plain = evaluate("forecast_mpc_persistence", 2, 0.3, **kw)  # the rate reached the env: other episodes
    assert [e["min_gap_m"] for e in plain[1]] != [e["min_gap_m"] for e in every[1]]
    for bad in (["--forecast-every", "0"], ["--forecast-every", "1", "--forecast-between", "constant_velocity"]):
        with pytest.raises(SystemExit):
            evaluate_main(["--agent", "straight", "--episodes", "1", *bad])
    with pytest.raises(SystemExit):
        evaluate_main(["--agent", "straight", "reactive", "--episodes", "1", "--forecast-between", "constant_velocity"])


def test_the_online_tracker_and_the_head_beside_it_are_in_the_default_run_with_the_shared_caution():
    from agents.planners import FORECAST_TUNED

    without = agents.available(crowdmac=False)  # no CrowdMAC needed for the tracker
    assert "forecast_mpc_constant_velocity_online" in without and "forecast_mpc_crowdmac_tracks_online" not in without
    assert "forecast_mpc_crowdmac_tracks_online" in agents.available(crowdmac=True)
    for name, fc in (("forecast_mpc_constant_velocity_online", "constant_velocity_online"),
                     ("forecast_mpc_crowdmac_tracks_online", "crowdmac_tracks_online")):
        p = make_planner(name)
        assert p.params == FORECAST_TUNED and p.forecaster == fc and agents.forecaster_of(name) == fc
    # and the tracker with its own caution (the trackers' grid and rule, seeds 0-199), right after it
    from agents.planners import ONLINE_TUNED

    p = make_planner("forecast_mpc_constant_velocity_online_tuned")
    assert p.params == ONLINE_TUNED and p.forecaster == "constant_velocity_online"
    assert (ONLINE_TUNED.threshold, ONLINE_TUNED.w_progress, ONLINE_TUNED.w_hard) == (0.5, 2.0, 3.0)
    assert without.index("forecast_mpc_constant_velocity_online_tuned") == without.index("forecast_mpc_constant_velocity_online") + 1
