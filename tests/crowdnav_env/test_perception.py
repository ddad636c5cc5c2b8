import numpy as np
import pytest

from crowdnav_env.perception import DetectionConfig, DetectionModel


def _model(**kw):
    return DetectionModel(DetectionConfig(**kw).validate(), np.random.default_rng(0))


def test_iid_miss_rate_is_honoured():
    m = _model(miss_rate=0.3)
    pos = np.random.default_rng(1).uniform(-7, 7, (20, 2))
    present = np.ones(20, dtype=bool)
    missed = [1 - m.detect(pos, present, np.zeros(2)).detected.mean() for _ in range(2000)]
    assert np.mean(missed) == pytest.approx(0.3, abs=0.02)


def test_track_mode_has_the_stationary_rate_and_long_dropouts():
    m = _model(miss_rate=0.3, miss_mode="track", track_mean_dropout_frames=5)
    pos = np.zeros((50, 2))
    present = np.ones(50, dtype=bool)
    m.reset(50)
    hist = np.array([~m.detect(pos, present, np.ones(2)).detected for _ in range(3000)])
    assert hist.mean() == pytest.approx(0.3, abs=0.03)
    # a missed person is likely still missed next frame (iid would give 0.3)
    p_stay = (hist[1:] & hist[:-1]).sum() / hist[:-1].sum()
    assert p_stay == pytest.approx(0.8, abs=0.05)


def test_occlusion_hides_people_behind_others():
    m = _model(miss_mode="occlusion")
    pos = np.array([[2.0, 0.0], [4.0, 0.05], [0.0, 3.0]])
    det = m.detect(pos, np.ones(3, dtype=bool), np.zeros(2))
    assert det.detected.tolist() == [True, False, True]


def test_noise_and_false_positives():
    m = _model(position_noise=0.1, false_positive_rate=3.0)
    pos = np.zeros((10, 2))
    counts = []
    for _ in range(500):
        det = m.detect(pos, np.ones(10, dtype=bool), np.zeros(2))
        counts.append(det.num_false_positives)
        assert det.positions_m.shape[0] == 10 + det.num_false_positives
    assert np.mean(counts) == pytest.approx(3.0, abs=0.3)
    assert 0.05 < np.std(det.positions_m[:10]) < 0.2


@pytest.mark.parametrize("kw, name", [({"miss_rate": 1.5}, "miss_rate"), ({"miss_mode": "x"}, "miss_mode"),
                                      ({"position_noise": -1}, "position_noise"),
                                      ({"miss_rate": float("nan")}, "miss_rate")])
def test_bad_config_names_the_field(kw, name):
    with pytest.raises(ValueError, match=name):
        DetectionConfig(**kw).validate()
