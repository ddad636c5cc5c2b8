import csv

import numpy as np
import pytest
import torch

import crowdmac
from crowdmac.model import CONFIGS, CrowdMAC
from crowdmac.refine import (ConvRefiner, RefinerConfig, load_refiner, main, save_refiner, track_forecast, training_loss,
                             warm_start)


def _maps(b=2, t=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(b, t, 80, 80, generator=g) * 0.02


def test_a_fresh_refiner_returns_crowdmacs_forecast():
    r = ConvRefiner(RefinerConfig(channels=8))
    past, dec, fut = _maps(), _maps(seed=1), _maps(t=12, seed=2)
    torch.testing.assert_close(r(past, dec, fut), fut)


def test_refiner_round_trip_and_bad_files(tmp_path):
    r = ConvRefiner(RefinerConfig(channels=8, dilations=(1, 2, 1)))
    for p in r.parameters():
        torch.nn.init.normal_(p, std=0.05)
    save_refiner(r, tmp_path / "r.safetensors", base="sim")
    back, base = load_refiner(tmp_path / "r.safetensors")
    assert base == "sim" and back.cfg == r.cfg
    past, dec, fut = _maps(), _maps(seed=1), _maps(t=12, seed=2)
    torch.testing.assert_close(back(past, dec, fut), r(past, dec, fut), atol=2e-3, rtol=2e-2)
    (tmp_path / "bad.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match="bad.safetensors"):
        load_refiner(tmp_path / "bad.safetensors")
    crowdmac.save_weights(CrowdMAC(CONFIGS["tiny"]), tmp_path / "model.safetensors")
    with pytest.raises(ValueError, match="not a CrowdMAC refiner"):
        load_refiner(tmp_path / "model.safetensors")
    with pytest.raises(ValueError, match="dilations"):
        RefinerConfig(dilations=(1, 0))


def test_refiner_needs_a_denoising_model():
    model = CrowdMAC(CONFIGS["tiny"])
    assert model.cfg.visible_weight == 0
    with pytest.raises(ValueError, match="visible_weight"):
        crowdmac.CrowdMACForecaster(model, refiner=ConvRefiner())


def test_shipped_refined_forecaster_follows_the_protocol():
    fc = crowdmac.load_pretrained("sim", refined=True)
    past = np.random.default_rng(0).random((2, 8, 80, 80)).astype(np.float32) * 0.01
    out = fc(past)
    assert out.shape == (2, 12, 80, 80) and out.dtype == np.float32 and (out >= 0).all()
    assert not np.allclose(out, crowdmac.load_pretrained("sim")(past))  # the head changes the forecast
    with pytest.raises(ValueError, match="no refiner"):
        crowdmac.load_pretrained("eth_ucy/zara1", refined=True)


def test_refine_cli_trains_resumes_and_exports(tmp_path):
    common = ["--out", str(tmp_path / "run"), "--sim-cache", str(tmp_path / "cache"), "--sim-sequences", "2",
              "--sim-frames", "24", "--batch-size", "4", "--eval-every", "8", "--val-limit", "4",
              "--channels", "4", "--threads", "1"]
    main(common + ["--total-samples", "8"])
    main(common + ["--total-samples", "16", "--resume", "--export", str(tmp_path / "r.safetensors")])
    rows = list(csv.DictReader(open(tmp_path / "run" / "log.csv")))
    assert [int(r["samples_seen"]) for r in rows] == [0, 8, 16]  # the base row, then one per eval
    assert all(np.isfinite(float(r["val_ad_js"])) for r in rows)
    ck = torch.load(tmp_path / "run" / "last.pt", weights_only=True)
    assert ck["samples_seen"] == 16
    refiner, base = load_refiner(tmp_path / "r.safetensors")
    assert base == "sim" and refiner.cfg.channels == 4


def test_evaluate_cli_refined_needs_the_sim_weights():
    from crowdmac.evaluate import main as evaluate_main

    with pytest.raises(SystemExit):
        evaluate_main(["--refined", "--scenes", "zara1"])


def test_track_forecast_moves_a_walking_person():
    frames = [np.array([[20.5 + k, 40.5]]) for k in range(8)]  # 1 px per frame to the right, on pixel centres
    out = track_forecast([frames, [np.zeros((0, 2))] * 8], torch.zeros(2, 8, 80, 80))  # (2, 12, 80, 80)
    assert out.shape == (2, 12, 80, 80) and out[1].sum() == 0
    peak_u = [int(out[0, k].sum(0).argmax()) for k in (0, 5, 11)]
    assert peak_u == [28, 33, 39]  # last seen at u = 27.5, then +1 px per future frame


def test_a_tracks_refiner_needs_its_input_and_warm_starts_as_its_source():
    src = ConvRefiner(RefinerConfig(channels=8))
    for p in src.parameters():
        torch.nn.init.normal_(p, std=0.05)
    r = ConvRefiner(RefinerConfig(channels=8, track_frames=12))
    past, dec, fut, trk = _maps(), _maps(seed=1), _maps(t=12, seed=2), _maps(t=12, seed=3)
    with pytest.raises(ValueError, match="pass tracks"):
        r(past, dec, fut)
    with pytest.raises(ValueError, match="no tracker input"):
        src(past, dec, fut, trk)
    warm_start(r, src)
    torch.testing.assert_close(r(past, dec, fut, trk), src(past, dec, fut))  # tracker weights start at zero
    with pytest.raises(ValueError, match="track_frames"):
        RefinerConfig(track_frames=5)
    with pytest.raises(ValueError, match="warm-start"):
        warm_start(ConvRefiner(RefinerConfig(channels=4, track_frames=12)), src)


def test_a_tracks_forecaster_takes_the_point_route(tmp_path):
    from crowdnav_env.forecasters import run_forecast, uses_points

    model = crowdmac.load_weights(crowdmac.weights_path("sim"))
    r = ConvRefiner(RefinerConfig(channels=4, track_frames=12))
    for p in r.parameters():
        torch.nn.init.normal_(p, std=0.05)
    fc = crowdmac.CrowdMACForecaster(model, dtype=torch.float32, refiner=r)
    assert fc.needs_points and uses_points(fc)
    pts = [[np.array([[20.0 + k, 40.0], [60.0, 10.0 + k]]) for k in range(8)]]
    from crowdnav_env.density import rasterize_px

    past = np.stack([rasterize_px(p) for p in pts[0]])[None].astype(np.float32)  # (1, 8, 80, 80)
    out = run_forecast(fc, past, pts)
    assert out.shape == (1, 12, 80, 80) and (out >= 0).all()
    with_other_points = run_forecast(fc, past, [[np.zeros((0, 2))] * 8])
    assert not np.allclose(out, with_other_points)  # the points reach the refiner
    np.testing.assert_allclose(fc(past), out, atol=1e-5)  # maps only: peaks recover these two people
    with pytest.raises(ValueError, match="points for 2 samples"):
        fc.forecast_with_points(past, pts * 2)


def test_shipped_dropouts_head_is_a_tracks_head_of_its_own():
    fc = crowdmac.load_pretrained("sim", dropouts=True)
    assert crowdmac.refiner_path("sim", dropouts=True).name == "sim_refiner_tracks_dropouts.safetensors"
    assert fc.needs_points and fc.name == "crowdmac/sim+refiner+tracks+dropouts"
    pts = [[np.array([[20.0 + k, 40.0], [60.0, 10.0 + k]]) for k in range(8)]]
    from crowdnav_env.density import rasterize_px
    from crowdnav_env.forecasters import FORECASTERS, run_forecast

    past = np.stack([rasterize_px(p) for p in pts[0]])[None].astype(np.float32)  # (1, 8, 80, 80)
    out = run_forecast(fc, past, pts)
    assert out.shape == (1, 12, 80, 80) and (out >= 0).all()
    assert not np.allclose(out, run_forecast(crowdmac.load_pretrained("sim", tracks=True), past, pts))  # other weights
    assert "crowdmac_tracks_dropouts" in FORECASTERS


def test_the_tracks_head_reads_the_tracker_it_is_given():
    """crowdmac_tracks_given_online: the same head and weights, its tracker input from the online tracker."""
    from crowdnav_env.density import rasterize_px
    from crowdnav_env.forecasters import resolve_forecaster, run_forecast

    # a walker turning (the online tracker's velocity is the last step, the coasting one's a longer baseline)
    pts = [[np.array([[20.0 + 2 * k, 40.0 + 0.2 * k * k], [60.0, 10.0 + k]]) for k in range(8)]]
    past = np.stack([rasterize_px(p) for p in pts[0]])[None].astype(np.float32)  # (1, 8, 80, 80)
    online, coast = resolve_forecaster("crowdmac_tracks_given_online"), resolve_forecaster("crowdmac_tracks")
    assert online.tracker == "constant_velocity_online" and coast.tracker == "constant_velocity_coast"
    assert online.name == "crowdmac/sim+refiner+tracks[constant_velocity_online]"
    trk = track_forecast(pts, torch.from_numpy(past), "constant_velocity_online")
    np.testing.assert_array_equal(trk.numpy(), run_forecast(resolve_forecaster("constant_velocity_online"), past, pts))
    want = online.forecast_tensor(torch.from_numpy(past), trk).numpy()
    np.testing.assert_array_equal(run_forecast(online, past, pts), want)
    assert not np.allclose(track_forecast(pts, torch.from_numpy(past)).numpy(), trk.numpy())
    with pytest.raises(ValueError, match="tracker='crowdmac'"):
        crowdmac.load_pretrained("sim", tracks=True, tracker="crowdmac")
    with pytest.raises(ValueError, match="has none"):  # a head without a tracker input
        crowdmac.load_pretrained("sim", refined=True, tracker="constant_velocity_online")
    # named by what it reads when that is not the tracker its head was trained beside
    assert crowdmac.load_pretrained("sim", tracks=True, tracker="constant_velocity_coast").name == \
        "crowdmac/sim+refiner+tracks"


def test_shipped_online_head_reads_the_online_tracker():
    """crowdmac_tracks_online: the tracks head fine-tuned beside constant_velocity_online, which its
    file names (RefinerConfig.tracker), so loading it needs no tracker argument."""
    from crowdnav_env.forecasters import resolve_forecaster

    assert crowdmac.refiner_path("sim", online=True).name == "sim_refiner_tracks_online.safetensors"
    with pytest.raises(ValueError, match="both on dropouts"):
        crowdmac.refiner_path("sim", dropouts=True, online=True)
    head, base = load_refiner(crowdmac.refiner_path("sim", online=True))
    assert base == "sim" and head.cfg.tracker == "constant_velocity_online" and head.reads_tracks
    fc = resolve_forecaster("crowdmac_tracks_online")
    assert fc.tracker == "constant_velocity_online" and fc.needs_points
    assert fc.name == "crowdmac/sim+refiner+tracks+online"
    coast = crowdmac.load_pretrained("sim", online=True, tracker="constant_velocity_coast")
    assert coast.tracker == "constant_velocity_coast" and coast.name.endswith("+online[constant_velocity_coast]")
    # the first heads' files carry no tracker: they read the coasting tracker, as before
    assert load_refiner(crowdmac.refiner_path("sim", tracks=True))[0].cfg.tracker == "constant_velocity_coast"
    assert resolve_forecaster("crowdmac_tracks").tracker == "constant_velocity_coast"


def test_refine_cli_tracks_warm_start_and_resume_guard(tmp_path):
    src = ConvRefiner(RefinerConfig(channels=4))
    save_refiner(src, tmp_path / "src.safetensors", base="sim")
    common = ["--out", str(tmp_path / "run"), "--sim-cache", str(tmp_path / "cache"), "--sim-sequences", "2",
              "--sim-frames", "24", "--batch-size", "4", "--eval-every", "8", "--val-limit", "4",
              "--channels", "4", "--threads", "1", "--total-samples", "8"]
    main(common + ["--tracks", "--val-miss-rate", "0.3", "--init-from", str(tmp_path / "src.safetensors"),
                   "--miss-mode", "mixed", "--val-miss-modes", "iid,track",  # persistent dropouts need identities
                   "--tracker", "constant_velocity_online"])
    ck = torch.load(tmp_path / "run" / "last.pt", weights_only=True)
    assert ck["config"]["track_frames"] == 12 and ck["samples_seen"] == 8
    assert ck["args"]["miss_mode"] == "mixed" and ck["args"]["val_miss_modes"] == "iid,track"
    # the tracker is part of the head: saved in its file, read by the forecaster that loads it
    head, _ = load_refiner(tmp_path / "run" / "final.safetensors")
    assert head.cfg.tracker == "constant_velocity_online"
    fc = crowdmac.CrowdMACForecaster(crowdmac.load_weights(crowdmac.weights_path("sim")), refiner=head)
    assert fc.tracker == "constant_velocity_online"
    with pytest.raises(ValueError, match="same --tracks"):
        main(common + ["--resume", "--total-samples", "16"])
    with pytest.raises(ValueError, match="same --tracks and --tracker"):
        main(common + ["--resume", "--total-samples", "16", "--tracks"])  # the coasting tracker by default
    with pytest.raises(ValueError, match="tracker='flow'"):
        RefinerConfig(track_frames=12, tracker="flow")
    with pytest.raises(ValueError, match="tracker='flow'"):  # before any data is built
        main(["--out", str(tmp_path / "bad"), "--sim-cache", str(tmp_path / "nowhere"), "--tracks", "--tracker", "flow"])
    with pytest.raises(ValueError, match="add --tracks"):
        main(["--out", str(tmp_path / "bad"), "--sim-cache", str(tmp_path / "nowhere"), "--tracker",
              "constant_velocity_online"])
    assert not (tmp_path / "nowhere").exists() and not (tmp_path / "bad").exists()


def test_pinball_loss_is_minimised_by_the_quantile():
    target = torch.tensor([0.0] * 6 + [1.0] * 4)  # a pixel a person covers in 40% of the futures
    grid = torch.linspace(0, 1, 101)
    best = {q: float(grid[torch.stack([training_loss(p.expand(10), target, q) for p in grid]).argmin()])
            for q in (0.5, 0.7)}
    assert best[0.5] == 0.0 and best[0.7] == 1.0  # the median misses the person, the 0.7 quantile keeps them
    assert float(training_loss(torch.zeros(3), torch.ones(3))) == pytest.approx(1.0)  # MSE by default
    with pytest.raises(ValueError, match="quantile"):
        training_loss(torch.zeros(1), torch.zeros(1), 1.5)


def test_head_shipped_asks_for_the_files_each_variant_loads(monkeypatch, tmp_path):
    from crowdnav_env.forecasters import resolve_forecaster

    assert all(crowdmac.head_shipped(fc) for fc in crowdmac.HEADS)  # every variant ships with the package
    real = crowdmac.refiner_path
    monkeypatch.setattr(crowdmac, "refiner_path",
                        lambda name, **kw: tmp_path / "gone" if kw.get("online") else real(name, **kw))
    assert not crowdmac.head_shipped("crowdmac_tracks_online")  # its head is missing
    assert crowdmac.head_shipped("crowdmac_tracks") and crowdmac.head_shipped("crowdmac")  # theirs are not
    assert resolve_forecaster("crowdmac").tracker is None  # no refiner that reads a tracker
