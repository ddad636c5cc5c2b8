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

    def simulate_tracks(scenario, num_frames, seed, num_pedestrians=None):
        rng = np.random.default_rng(seed)
        return [rng.uniform(-7, 7, size=(5, 2)) for _ in range(num_frames)], [np.arange(5)] * num_frames

    fake.simulate_tracks = simulate_tracks
    monkeypatch.setitem(sys.modules, "crowdnav_env.clips", fake)
    seqs = D.simulated_sequences(["crossing"], 2, 24, seed=0)
    D.save_sequences(tmp_path / "s.npz", seqs)
    back = D.load_sequences(tmp_path / "s.npz")
    assert all(np.array_equal(a, b) for s, t in zip(seqs, back) for a, b in zip(s[2], t[2]))  # identities kept
    ds = D.ClipDataset(back)
    assert len(ds) == 2 * 5
    np.testing.assert_allclose(ds[0][1].sum((1, 2)).numpy(), 5.0, rtol=1e-4)
    D.save_sequences(tmp_path / "old.npz", [s[:2] for s in seqs])  # a cache without identities
    with pytest.raises(ValueError, match="identity"):
        D.ClipDataset(D.load_sequences(tmp_path / "old.npz"), miss_rate=0.3, miss_mode="track")


def _people_in_every_frame(n: int = 40, frames: int = 20, seed: int = 0):
    rng = np.random.default_rng(seed)
    return [rng.uniform(10, 70, size=(n, 2)) for _ in range(frames)], [np.arange(n)] * frames


def test_drop_track_misses_the_rate_in_long_dropouts():
    frames, ids = _people_in_every_frame(400, 200)
    rng = np.random.default_rng(0)
    kept = D.drop_track(frames, ids, 0.3, 5.0, rng)
    seen = np.zeros((len(frames), 400), dtype=bool)  # who is seen when: equal rows in equal order
    for t, (p, k) in enumerate(zip(frames, kept)):
        seen[t] = (p[:, None, :] == k[None, :, :]).all(-1).any(1)
    assert abs(1.0 - seen.mean() - 0.3) < 0.02  # the stationary missed fraction
    starts = (~seen[1:] & seen[:-1]).sum()  # dropouts begun
    assert abs((~seen[1:]).sum() / starts - 5.0) < 0.5  # they last 5 frames on average
    iid = np.stack([(p[:, None, :] == k[None, :, :]).all(-1).any(1)
                    for p, k in zip(frames, D.drop_iid(frames, 0.3, rng))])
    assert (~iid[1:] & iid[:-1]).sum() > 2 * starts  # iid misses break up into many more, shorter ones
    with pytest.raises(ValueError, match="identity"):
        D.drop_track(frames, ids[:-1], 0.3, 5.0, rng)


def test_clip_dataset_track_and_mixed_modes():
    frames, ids = _people_in_every_frame()
    seqs = [(frames, (40.0, 40.0), ids)]
    clean = D.ClipDataset(seqs)[0][0]
    for mode in ("track", "mixed"):
        ds = D.ClipDataset(seqs, miss_rate=0.5, seed=1, miss_mode=mode)
        obs, target = ds[0]
        assert np.array_equal(target.numpy(), clean.numpy())
        assert float(obs[:8].sum()) < float(clean[:8].sum())  # some people are missed
        assert np.array_equal(obs[8:].numpy(), clean[8:].numpy())  # the future stays clean
        assert np.array_equal(ds[0][0].numpy(), obs.numpy())  # deterministic per (seed, epoch, k)
    iid = D.ClipDataset(seqs, miss_rate=0.5, seed=1)
    assert not np.array_equal(iid[0][0].numpy(), D.ClipDataset(seqs, miss_rate=0.5, seed=1, miss_mode="track")[0][0].numpy())
    with pytest.raises(ValueError, match="miss_mode"):
        D.ClipDataset(seqs, miss_rate=0.5, miss_mode="bursts")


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
