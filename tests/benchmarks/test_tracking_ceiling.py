"""benchmarks/experiments/tracking_ceiling.py: the tracks with perfect association behind its table."""

import numpy as np
import pytest

from agents.evaluate import run_episode
from agents.planners import make_planner
from benchmarks.experiments.tracking_ceiling import MENDS, PLANNER, CeilingEnv, identity_tracks, mend
from crowdnav_env.online_tracker import OnlineTrackerForecaster


def _walk(ids, starts, vels, frames=8, missed=()):
    """Detections of people walking straight; ``missed``: (frame, id) pairs left out."""
    pts, who = [], []
    for t in range(frames):
        keep = [(i, s + t * v) for i, s, v in zip(ids, starts, vels) if (t, i) not in missed]
        pts.append(np.array([p for _, p in keep]).reshape(-1, 2))
        who.append(np.array([i for i, _ in keep], dtype=np.int64))
    return pts, who


def test_identities_keep_a_newcomer_apart_where_the_online_tracker_makes_a_ghost():
    # person 0 walks east and is missed at frame 5, just as person 1 appears beside where 0 should be
    starts, vels = [np.array([10.0, 40.0]), np.array([21.0, 31.0])], [np.array([2.0, 0.0]), np.array([0.0, 2.0])]
    pts, who = _walk([0, 1], starts, vels, missed={(5, 0)} | {(t, 1) for t in range(5)})
    pos, vel = identity_tracks(pts, who)
    np.testing.assert_allclose(pos, [[24.0, 40.0], [21.0, 45.0]])
    np.testing.assert_allclose(vel, [[2.0, 0.0], [0.0, 2.0]])
    online_pos, online_vel, _ = OnlineTrackerForecaster().tracks(pts)
    assert len(online_pos) == 3  # track 0 took person 1's first detection: a third, ghost track


def test_coasting_limit_one_offs_false_positives_and_respawns():
    pts, who = _walk([0, 1, 2], [np.array([5.0, 5.0]), np.array([30.0, 30.0]), np.array([60.0, 10.0])],
                     [np.array([1.0, 0.0])] * 3, missed={(t, 0) for t in range(4, 8)} | {(t, 2) for t in range(7)})
    who[7] = np.append(who[7], -1)
    pts[7] = np.vstack([pts[7], [[70.0, 70.0]]])  # a false positive in the latest frame: not a track
    pts[7][who[7] == 1] = [75.0, 75.0]  # person 1 respawned far away in the latest frame: seen once
    pos, vel = identity_tracks(pts, who)
    # person 0 missed 4 frames (> the 3 it may coast) is gone; persons 1 (respawned) and 2 are
    # seen once, now, and stand still: no velocity from before the respawn
    np.testing.assert_allclose(sorted(map(tuple, pos)), [(67.0, 10.0), (75.0, 75.0)])
    np.testing.assert_allclose(vel, np.zeros((2, 2)))
    with pytest.raises(ValueError):  # detections and identities out of step
        identity_tracks(pts, [w[:-1] if len(w) else w for w in who])


def test_the_true_latest_frame_places_and_steers_the_missed():
    pts, who = _walk([0], [np.array([5.0, 5.0])], [np.array([1.0, 0.0])], missed={(7, 0)})
    now = (np.array([[12.0, 7.0]]), np.array([0]))  # where person 0 really is now
    pos, vel = identity_tracks(pts, who, now, position_now=True)
    np.testing.assert_allclose(pos, [[12.0, 7.0]])
    np.testing.assert_allclose(vel, [[1.0, 0.0]])  # the velocity still from the detections
    pos, vel = identity_tracks(pts, who, now)
    np.testing.assert_allclose(pos, [[12.0, 7.0]])
    np.testing.assert_allclose(vel, [[1.0, 2.0]])  # from the last detection (11, 5) at frame 6 to now
    # the index respawned far away since person 0 was last seen: the old track coasts on instead
    pos, vel = identity_tracks(pts, who, (np.array([[70.0, 60.0]]), np.array([0])), position_now=True)
    np.testing.assert_allclose(pos, [[12.0, 5.0]])


def test_an_episode_runs_on_every_variant_and_an_unknown_one_is_refused():
    for variant in ("ids", "ids+position_now", "ids+frame_now", "mend_all"):
        env = CeilingEnv(variant, miss_rate=0.3)
        ep = run_episode(env, make_planner(PLANNER), 1)
        assert ep["outcome"] in ("success", "collision", "timeout") and ep["steps"] > 0
    with pytest.raises(ValueError, match="variant"):
        CeilingEnv("online")


def test_the_social_force_mover_moves_the_same_tracks_differently():
    from benchmarks.experiments.tracking_ceiling import MOVERS

    maps = {}
    for mover in MOVERS:
        env = CeilingEnv("ids", miss_rate=0.3, mover=mover)
        env.reset(seed=1000)
        for _ in range(10):
            obs, *_ = env.step(np.zeros(2, np.float32))
        maps[mover] = obs["forecast"]  # (12, H, W)
        env.close()
    # the same people now, so close one frame ahead; then the crowd model moves them apart from the lines
    straight, social = maps["straight"], maps["social_force_fit"]
    assert np.abs(straight[0] - social[0]).sum() < np.abs(straight[-1] - social[-1]).sum()
    with pytest.raises(ValueError, match="mover"):
        CeilingEnv("ids", mover="kalman")


def test_the_record_behind_docs_navigation_md():
    """docs/records/tracking_ceiling.json: each run's rates and paired tests follow from its outcomes, and
    on the test seeds at 30% misses perfect association, then where the missed are now, each cut collisions."""
    import json
    from pathlib import Path

    from agents.evaluate import mcnemar_exact

    runs = json.loads((Path(__file__).resolve().parents[2] / "docs/records/tracking_ceiling.json").read_text())
    for run in runs:
        base = run["variants"]["online"]["outcomes"]
        for name, v in run["variants"].items():
            n = len(v["outcomes"])
            assert n == len(base) and set(v["outcomes"]) <= set("cst")
            assert v["rates"]["collision"] == pytest.approx(v["outcomes"].count("c") / n)
            if name != "online":
                test = mcnemar_exact([o == "c" for o in v["outcomes"]], [o == "c" for o in base])
                assert test == v["vs_online"]

    def run_of(seeds: str, mode: str, rate: float) -> dict:
        key = (seeds, mode, rate, PLANNER)
        return next(r for r in runs if (r["seeds"], r["miss_mode"], r["miss_rate"], r["planner"]) == key)

    test03 = run_of("1000-1499", "iid", 0.3)["variants"]
    rate = {k: v["rates"]["collision"] for k, v in test03.items()}
    assert rate["online"] > rate["ids"] > rate["ids+position_now"] > rate["ids+frame_now"]
    assert test03["ids"]["vs_online"]["p_value"] < 0.05
    # its baseline is the published planner, episode for episode
    published = json.loads((Path(__file__).resolve().parents[2] / "docs/records/online_tracker_tuned.json").read_text())
    for rate in (0.0, 0.3):
        run = run_of("1000-1499", "iid", rate)
        rec = next(r for r in published["records"] if r["miss_rate"] == rate and r["agent"] == PLANNER)
        assert run["variants"]["online"]["outcomes"] == rec["outcomes"].lower()
    # and on the second seed set, where perfect association helps too
    second = run_of("1500-1999", "iid", 0.3)
    published = json.loads((Path(__file__).resolve().parents[2] / "docs/records/dagger_online_second.json").read_text())
    rec = next(r for r in published["records"] if r["agent"] == PLANNER and r["first_seed"] == 1500)
    assert second["variants"]["online"]["outcomes"] == rec["outcomes"].lower()
    assert second["variants"]["ids"]["vs_online"]["p_value"] < 0.05
    # the partial oracles at 0.5: the spurious tracks cost nothing, the other failures together a lot
    mends = next(r for r in runs if (r["seeds"], r["miss_rate"], r["match_px"]) == ("0-499", 0.5, 1.0))["variants"]
    assert mends["mend_spurious"]["vs_online"]["p_value"] > 0.5
    assert mends["mend_all"]["vs_online"]["p_value"] < 1e-10
    assert all(mends[m]["vs_online"]["p_value"] < 0.05 for m in ("mend_standing", "mend_velocity", "mend_missing"))
    # the tracks moved by the fitted social force: its baseline is that published planner, and linking still pays
    from benchmarks.experiments.tracking_ceiling import MOVERS

    social_planner = MOVERS["social_force_fit"][0]
    social = next(r for r in runs if r["planner"] == social_planner and r["seeds"] == "1000-1499")
    assert social["mover"] == "social_force_fit" and social["miss_rate"] == 0.3
    published = json.loads((Path(__file__).resolve().parents[2] / "docs/records/social_force_online.json").read_text())
    rec = next(r for r in published["records"] if r["agent"] == social_planner and r["miss_rate"] == 0.3)
    assert social["variants"]["online"]["outcomes"] == rec["outcomes"].lower()
    rate = {k: v["rates"]["collision"] for k, v in social["variants"].items()}
    assert rate == pytest.approx({"online": 0.120, "ids": 0.080, "ids+position_now": 0.068, "ids+frame_now": 0.032})
    assert social["variants"]["ids"]["vs_online"]["p_value"] < 0.05


def test_the_figure_is_drawn_from_the_records_and_a_file_without_iid_runs_is_refused(tmp_path):
    import json
    from pathlib import Path

    from benchmarks.experiments.tracking_ceiling import plot

    records = Path(__file__).resolve().parents[2] / "docs/records/tracking_ceiling.json"
    out = plot(records, tmp_path / "ceiling.png")
    assert out.stat().st_size > 10_000
    runs = [r for r in json.loads(records.read_text()) if r["miss_mode"] == "track"]
    (tmp_path / "track.json").write_text(json.dumps(runs))
    with pytest.raises(ValueError, match="no iid runs"):
        plot(tmp_path / "track.json", tmp_path / "x.png")
    (tmp_path / "bad.json").write_text(json.dumps([{"seeds": "0-9"}]))
    with pytest.raises(ValueError, match="not a tracking_ceiling records file"):
        plot(tmp_path / "bad.json", tmp_path / "x.png")


def test_mending_fixes_one_kind_of_failure_at_a_time():
    ref_pos = np.array([[10.0, 10.0], [20.0, 20.0], [30.0, 30.0], [40.0, 40.0]])
    ref_vel = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [2.0, 0.0]])
    # online: person 0 right, person 1 standing (a broken track), person 2 with a wrong velocity,
    # person 3 missing, and a spurious track far from everyone
    pos = np.array([[10.2, 10.0], [20.0, 20.3], [30.0, 30.0], [60.0, 5.0]])
    vel = np.array([[1.1, 0.0], [0.0, 0.0], [-1.0, 1.0], [1.0, 1.0]])
    p, v = mend(pos, vel, ref_pos, ref_vel, {"standing"})
    np.testing.assert_allclose(v, [[1.1, 0.0], [0.0, 1.0], [-1.0, 1.0], [1.0, 1.0]])  # only the standing one
    p, v = mend(pos, vel, ref_pos, ref_vel, {"velocity"})
    np.testing.assert_allclose(v, [[1.1, 0.0], [0.0, 0.0], [1.0, 1.0], [1.0, 1.0]])  # 0.1 px off is not wrong
    p, v = mend(pos, vel, ref_pos, ref_vel, {"missing"})
    assert len(p) == 5 and (p[-1] == [40.0, 40.0]).all() and (v[-1] == [2.0, 0.0]).all()
    p, v = mend(pos, vel, ref_pos, ref_vel, {"spurious"})
    np.testing.assert_allclose(p, pos[:3])
    p, v = mend(pos, vel, ref_pos, ref_vel, {"standing", "velocity", "missing", "spurious"})
    np.testing.assert_allclose(v, [[1.1, 0.0], [0.0, 1.0], [1.0, 1.0], [2.0, 0.0]])
    p, v = mend(np.zeros((0, 2)), np.zeros((0, 2)), ref_pos, ref_vel, {"missing", "spurious"})
    np.testing.assert_allclose(p, ref_pos)  # no online track at all: every identity track added
    p, v = mend(pos, vel, ref_pos, ref_vel, {"missing"}, match_px=25.0)  # every identity track has one near
    assert len(p) == 4
    assert set(MENDS) == {"mend_standing", "mend_velocity", "mend_missing", "mend_spurious", "mend_all"}
    with pytest.raises(ValueError, match="unknown failure kinds"):
        mend(pos, vel, ref_pos, ref_vel, {"velocit"})
