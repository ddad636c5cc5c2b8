import csv

import numpy as np
import pytest
import torch

import crowdmac
from crowdmac.model import CONFIGS, CrowdMAC
from crowdmac.refine import ConvRefiner, RefinerConfig, load_refiner, main, save_refiner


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
