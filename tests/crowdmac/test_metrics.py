"""Metric sanity and the pipeline check: copy-last on zara1 reproduces DESIGN §8."""

import math

import numpy as np
import pytest
import torch

from crowdmac.data import eth_ucy_dataset
from crowdmac.evaluate import copy_last, evaluate_fns
from crowdmac.metrics import ad_fd_js, js_divergence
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
