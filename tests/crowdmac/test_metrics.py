"""Metric sanity and the pipeline check: copy-last on zara1 reproduces DESIGN §8."""

import math

import numpy as np
import pytest
import torch

from crowdmac.data import eth_ucy_dataset
from crowdmac.evaluate import copy_last, evaluate_fns
from crowdmac.metrics import JSAccumulator, ad_fd_js, js_divergence
from crowdnav_env.density import rasterize_px


def _map(points):
    return torch.from_numpy(rasterize_px(np.asarray(points, dtype=float)))


def test_js_sanity():
    a, b = _map([[20, 20]]), _map([[60, 60]])
    assert abs(float(js_divergence(a, a))) < 1e-5
    assert float(js_divergence(a, b)) == pytest.approx(float(js_divergence(b, a)))
    assert 0.6 < float(js_divergence(a, b, textbook=True)) <= math.log(2) + 1e-6
    near = _map([[21, 20]])
    assert float(js_divergence(a, near)) < float(js_divergence(a, b))
    # the public-code mixture depends on total mass (it leans toward the heavier map); the
    # textbook one is scale invariant
    c = _map([[24, 20]])
    assert abs(float(js_divergence(a, 3 * c)) - float(js_divergence(a, c))) > 1e-3
    assert float(js_divergence(a, 3 * c, textbook=True)) == pytest.approx(
        float(js_divergence(a, c, textbook=True)), abs=1e-6)
    # negative / zero-mass forecasts can exceed ln 2 under the paper metric
    assert float(js_divergence(-a, b)) > math.log(2) or not np.isfinite(float(js_divergence(-a, b)))


def test_ad_fd_shapes():
    p = torch.rand(3, 12, 80, 80)
    ad, fd = ad_fd_js(p, p)
    assert abs(ad) < 1e-5 and abs(fd) < 1e-5
    with pytest.raises(ValueError):
        ad_fd_js(p, p[:, :5])


def test_copy_last_zara1_matches_design():
    torch.set_num_threads(1)
    ds = eth_ucy_dataset("zara1", "test")
    assert len(ds) == 796
    ad, fd = evaluate_fns({"cl": copy_last}, ds)["cl"]
    assert abs(ad - 0.426) < 0.01 and abs(fd - 0.533) < 0.01


def test_evaluate_fns_hands_the_detections_to_a_point_forecaster():
    from crowdmac.data import ClipDataset
    from crowdmac.evaluate import with_points
    from crowdnav_env.baselines import CoastingCVForecaster

    seq = [np.array([[20.5 + k, 30.5], [50.5, 10.5 + 0.5 * k]]) for k in range(24)]  # two walkers
    ds = ClipDataset([(seq, (40.0, 40.0))], miss_rate=0.3, seed=2)
    cv = CoastingCVForecaster()
    got = evaluate_fns({"cv": with_points(cv), "cl": copy_last}, ds)
    acc = JSAccumulator()
    for k in range(len(ds)):
        observed, clean, points = ds.sample(k)
        acc.update(torch.from_numpy(cv.from_points(points, 80, 80))[None], clean[None, 8:])
    assert got["cv"] == pytest.approx(acc.result(), abs=1e-6)
    assert got["cv"][0] < got["cl"][0]  # walkers at constant velocity: the tracker beats copy-last
