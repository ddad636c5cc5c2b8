from pathlib import Path

import numpy as np
import pytest

from crowdnav_env.replay import REPLAY_SCENES, load_recording

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data" / "eth_ucy"


@pytest.mark.skipif(not SHARED.exists(), reason="source data not present")
def test_vendored_recording_equals_the_source():
    raw = np.loadtxt(SHARED / "zara1" / "test" / "crowds_zara01.txt")
    rec = load_recording("zara1")
    assert sum(len(ids) for ids, _ in rec) == raw.shape[0]
    frames = np.unique(raw[:, 0])
    first = raw[raw[:, 0] == frames[0]][:, 2:4]
    centre = 0.5 * (raw[:, 2:4].min(0) + raw[:, 2:4].max(0))
    np.testing.assert_allclose(np.sort(rec[0][1], 0), np.sort(first - centre, 0), atol=1e-4)


@pytest.mark.parametrize("scene", REPLAY_SCENES)
def test_every_scene_loads(scene):
    rec = load_recording(scene)
    assert len(rec) > 100 and all(xy.shape[1] == 2 for _, xy in rec)


def test_unknown_scene():
    with pytest.raises(ValueError, match="valid choices"):
        load_recording("mars")


def test_univ_episodes_stay_inside_one_recording():
    from crowdnav_env.replay import ReplayCrowd, recording_parts

    parts = recording_parts("univ")
    assert len(parts) == 2
    for seed in range(20):
        crowd = ReplayCrowd("univ", np.random.default_rng(seed), min_frames=95)
        assert any(crowd.frames is p for p in parts) and crowd.t + 95 <= len(crowd.frames)
