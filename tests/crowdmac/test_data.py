"""Data: vendored copy equals the source, window counts, malformed files, augmentation, sim."""

import json
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from crowdmac import data as D

SRC = Path(__file__).resolve().parents[3] / "shared" / "data" / "eth_ucy_px"


def test_window_counts_match_design():
    want = {"eth": 582, "hotel": 717, "univ": 947, "zara1": 796, "zara2": 1033}
    for scene, n in want.items():
        assert len(D.eth_ucy_dataset(scene, "test")) == n


@pytest.mark.skipif(not SRC.exists(), reason="../shared not available")
def test_vendored_equals_source():
    arrays, meta = D._vendored()
    assert meta["image_sizes_hw"] == json.loads((SRC / "image_sizes_hw.json").read_text())
    assert len(meta["index"]) == len(list(SRC.glob("*/*/*.csv")))
    for e in meta["index"][::7]:
        src = D.read_trajectory_csv(SRC / e["scene"] / e["split"] / e["file"])
        np.testing.assert_allclose(arrays[e["key"]], src.astype(np.float32))


def test_malformed_file_names_file_and_line(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("frame,ped_id,x_px,y_px\n0,1,2.0,3.0\n10,1,oops,3.0\n")
    with pytest.raises(ValueError, match=r"bad\.csv: line 3"):
        D.read_trajectory_csv(p)
    p.write_text("0,1,2.0\n")
    with pytest.raises(ValueError, match=r"line 1"):
        D.read_trajectory_csv(p)


def test_windows_need_every_frame_occupied():
    seq = [np.zeros((1, 2))] * 25
    assert D.valid_starts(seq).tolist() == list(range(6))
    seq = seq[:10] + [np.zeros((0, 2))] + seq[10:]
    assert D.valid_starts(seq).tolist() == []


def test_map_scale_and_augmentation_mass():
    rows = np.array([[0, 1, 360.0, 288.0], [10, 1, 720.0 - 1, 0.0]])
    seq = D.rows_to_sequence(rows, 576, 720)
    np.testing.assert_allclose(seq[0], [[40.0, 32.0]])  # 80 / max(H, W) = 1/9
    seqs = [([np.array([[40.0, 30.0], [35.0, 25.0]])] * 20, (40.0, 30.0))]
    ds = D.ClipDataset(seqs, D.Augment(), miss_rate=0.5, seed=3)
    obs, clean = ds[0]
    assert obs.shape == clean.shape == (20, 80, 80)
    np.testing.assert_allclose(clean.sum((1, 2)).numpy(), 2.0, rtol=1e-4)  # people stay inside
    assert float(obs[:8].sum()) <= float(clean[:8].sum()) + 1e-4
    assert np.array_equal(ds[0][1].numpy(), clean.numpy())  # deterministic per (seed, epoch, k)


def test_simulated_source(monkeypatch, tmp_path):
    fake = types.ModuleType("crowdnav_env.clips")

    def simulate_frames(scenario, num_frames, seed, num_pedestrians=None):
        rng = np.random.default_rng(seed)
        return [rng.uniform(-7, 7, size=(5, 2)) for _ in range(num_frames)]

    fake.simulate_frames = simulate_frames
    monkeypatch.setitem(sys.modules, "crowdnav_env.clips", fake)
    seqs = D.simulated_sequences(["crossing"], 2, 24, seed=0)
    D.save_sequences(tmp_path / "s.npz", seqs)
    back = D.load_sequences(tmp_path / "s.npz")
    ds = D.ClipDataset(back)
    assert len(ds) == 2 * 5
    np.testing.assert_allclose(ds[0][1].sum((1, 2)).numpy(), 5.0, rtol=1e-4)


def test_miss_uniform_draws_a_rate_per_clip():
    from crowdmac.data import ClipDataset

    rng = np.random.default_rng(0)
    seq = [rng.uniform(10, 70, size=(40, 2)) for _ in range(20)]  # 40 people in every frame
    fixed = ClipDataset([(seq, (40.0, 40.0))], miss_rate=0.5, seed=1)
    uniform = ClipDataset([(seq, (40.0, 40.0))], miss_rate=0.5, seed=1, miss_uniform=True)
    kept_fixed = [float(fixed[0][0][:8].sum() / fixed[0][1][:8].sum())]
    kept = [float(o[:8].sum() / c[:8].sum()) for o, c in (uniform[0],)]
    for ep in range(1, 30):
        uniform.set_epoch(ep)
        fixed.set_epoch(ep)
        o, c = uniform[0]
        kept.append(float(o[:8].sum() / c[:8].sum()))
        o, c = fixed[0]
        kept_fixed.append(float(o[:8].sum() / c[:8].sum()))
    assert abs(np.mean(kept_fixed) - 0.5) < 0.05 and np.std(kept_fixed) < 0.05
    assert np.std(kept) > 2 * np.std(kept_fixed) and min(kept) >= 0.4  # rates spread over [0, 0.5]


def test_sample_returns_the_points_the_observed_maps_were_drawn_from():
    from crowdmac.data import Augment, ClipDataset
    from crowdnav_env.density import rasterize_px

    rng = np.random.default_rng(0)
    seq = [rng.uniform(10, 70, size=(30, 2)) for _ in range(20)]
    ds = ClipDataset([(seq, (40.0, 40.0))], augment=Augment(), miss_rate=0.4, seed=3)
    observed, clean, points = ds.sample(0)
    assert len(points) == 8 and sum(len(p) for p in points) < 8 * 30  # some people were missed
    np.testing.assert_allclose(observed[:8].numpy(), np.stack([rasterize_px(p) for p in points]), atol=1e-7)
    o2, c2 = ds[0]
    assert np.array_equal(o2.numpy(), observed.numpy()) and np.array_equal(c2.numpy(), clean.numpy())
