import numpy as np
import pytest

from crowdnav_env.forecasters import MemoForecaster, OracleForecaster, PersistenceForecaster, resolve_forecaster


class Counting(PersistenceForecaster):
    """Persistence plus a little of the batch's mean (so a wrong batch split would show) that counts rows."""

    def __init__(self):
        self.rows = 0

    def __call__(self, past):
        self.rows += len(past)
        return super().__call__(past) + 0.001 * np.arange(self.t_pred, dtype=np.float32)[None, :, None, None]


def _past(n, seed=0):
    return np.random.default_rng(seed).random((n, 8, 16, 16)).astype(np.float32)


def test_memo_answers_like_the_forecaster_and_computes_each_input_once():
    inner, memo = Counting(), MemoForecaster(Counting())
    x = _past(3)
    batch = np.concatenate([x, x[:1]])  # a repeat inside one batch
    np.testing.assert_array_equal(memo(batch), inner(batch))
    assert (memo.misses, memo.hits, memo.inner.rows) == (3, 1, 3)
    again = memo(x[::-1])
    np.testing.assert_array_equal(again, inner(x[::-1]))
    assert (memo.misses, memo.hits, memo.inner.rows) == (3, 4, 3)
    again[:] = -1  # callers get copies: the memory is not theirs to change
    np.testing.assert_array_equal(memo(x), inner(x))
    assert resolve_forecaster(memo) is memo  # follows the Forecaster protocol


def test_memo_keeps_what_fits_its_budget():
    one = 12 * 16 * 16 * 4  # bytes of one answer
    inner, memo = Counting(), MemoForecaster(Counting(), max_bytes=2 * one)
    x = _past(3)
    np.testing.assert_array_equal(memo(x), inner(x))  # the third answer is returned but not kept
    assert memo.bytes == 2 * one
    np.testing.assert_array_equal(memo(x[::-1]), inner(x[::-1]))
    assert (memo.misses, memo.hits) == (4, 2)


def test_memo_by_digest_fetches_only_the_unseen_maps():
    from crowdnav_env.forecasters import map_digest

    inner, memo = Counting(), MemoForecaster(Counting())
    x = _past(3)
    keys = [map_digest(p) for p in x]
    asked = []

    def fetch(missing):
        asked.append(missing)
        return x[[keys.index(k) for k in missing]]

    memo(x[:1])  # seen through the array interface
    out = memo.forecast_keys([keys[2], keys[0], keys[2], keys[1]], fetch)
    np.testing.assert_array_equal(out, inner(x[[2, 0, 2, 1]]))
    assert asked == [[keys[2], keys[1]]]  # once, unseen keys only, first-seen order, no repeats
    memo.forecast_keys(keys, fetch)
    assert len(asked) == 1 and (memo.misses, memo.hits) == (3, 5)
    assert map_digest(x[0]) != map_digest(x[0] + 1e-7) and map_digest(x[0]) == map_digest(x[0].copy())
    with pytest.raises(ValueError, match="fetch returned 1 samples for 2 keys"):
        MemoForecaster(Counting()).forecast_keys(keys[:2], lambda missing: x[:1])


def test_rolling_digest_is_map_digest_of_every_stack(monkeypatch):
    """An env's stacks step by step (frames shared with the last stack), across a reset, a stack
    in a new shape and frames that differ only in the sign of zero: always map_digest's key,
    with one frame hashed per step once the stacks roll."""
    from crowdnav_env import CrowdNavEnv
    from crowdnav_env import forecasters
    from crowdnav_env.forecasters import RollingDigest, map_digest

    env = CrowdNavEnv(miss_rate=0.3)
    rolling = RollingDigest()
    stacks = [env.reset(seed=3)[0]["density"]]
    for _ in range(12):
        stacks.append(env.step(np.zeros(2, np.float32))[0]["density"])
    stacks.append(env.reset(seed=4)[0]["density"])
    stacks.append(env.step(np.zeros(2, np.float32))[0]["density"])
    signed = stacks[-1].copy()
    signed[0][signed[0] == 0] = -0.0  # equal as numbers, not as bits: a different key
    stacks += [signed, stacks[-1][1:], stacks[-1]]
    keys = [rolling(s) for s in stacks]
    assert keys == [map_digest(s) for s in stacks]
    assert keys[-1] == keys[-4] and len(set(keys[:-1])) == len(keys) - 1  # the last repeats the step after the reset
    buffer = stacks[3].copy()
    assert rolling(buffer) == map_digest(stacks[3])
    buffer[7] = buffer[6]  # the caller changes the array it gave: frame 6 now equals the old frame 7
    assert rolling(buffer) == map_digest(buffer)
    hashed = []
    md5 = forecasters._md5
    monkeypatch.setattr(forecasters, "_md5", lambda f: hashed.append(1) or md5(f))
    fresh, env_stacks = RollingDigest(), stacks[:13]  # the first episode: reset + 12 steps
    for s in env_stacks:
        fresh(s)
    assert len(hashed) == 8 + (len(env_stacks) - 1)  # the first stack whole, then the new frame of each step


def test_memo_refuses_what_it_cannot_remember_and_bad_input():
    with pytest.raises(ValueError, match="needs the simulator"):
        MemoForecaster(OracleForecaster())
    with pytest.raises(ValueError, match="max_bytes"):
        MemoForecaster(Counting(), max_bytes=0)
    with pytest.raises(ValueError, match="shape"):
        MemoForecaster(Counting())(np.zeros((2, 7, 16, 16), np.float32))


def test_memo_of_a_detection_forecaster_answers_from_the_points_exactly():
    """Remembered constant velocity gives what it gives without the memo, from the points (not the
    maps' peaks), and refuses to answer from maps alone under the same keys."""
    from crowdnav_env import CrowdNavEnv
    from crowdnav_env.baselines import ConstantVelocityForecaster
    from crowdnav_env.forecasters import run_forecast, uses_points

    env = CrowdNavEnv(miss_rate=0.3)
    env.reset(seed=3)
    past, points = [], []
    for _ in range(3):
        obs, *_ = env.step(np.zeros(2, np.float32))
        past.append(obs["density"])
        points.append(env.detections_px())
    past = np.stack(past + past[:1])  # the last sample repeats the first
    points = points + points[:1]
    cv, memo = ConstantVelocityForecaster(), MemoForecaster(ConstantVelocityForecaster())
    assert uses_points(memo) and memo.needs_points
    want = run_forecast(cv, past, points)
    np.testing.assert_array_equal(run_forecast(memo, past, points), want)
    assert (memo.misses, memo.hits) == (3, 1)
    np.testing.assert_array_equal(run_forecast(memo, past, points), want)  # from memory
    assert (memo.misses, memo.hits) == (3, 5)
    assert not np.array_equal(want, run_forecast(cv, past))  # maps alone: another forecast
    with pytest.raises(ValueError, match="forecast_with_points"):
        memo(past)
    with pytest.raises(ValueError, match="points for 3 samples"):
        memo.forecast_with_points(past, points[:3])


def test_remembered_wraps_every_forecaster_but_the_oracle():
    from crowdnav_env.baselines import ConstantVelocityForecaster
    from crowdnav_env.forecasters import remembered

    f = Counting()
    assert isinstance(remembered(f, 1.0), MemoForecaster) and remembered(f, 1.0).max_bytes == 2**30
    assert remembered(f, 0) is f
    assert remembered(OracleForecaster(), 1.0).__class__ is OracleForecaster
    assert isinstance(remembered(ConstantVelocityForecaster(), 1.0), MemoForecaster)


def test_max_forecaster_keeps_the_larger_forecast_cell_by_cell_and_routes_the_points():
    from crowdnav_env import CrowdNavEnv
    from crowdnav_env.baselines import CoastingCVForecaster
    from crowdnav_env.forecasters import MaxForecaster, run_forecast, uses_points

    env = CrowdNavEnv(miss_rate=0.3)
    obs, _ = env.reset(seed=4)
    past, points = obs["density"][None], [env.detections_px()]
    both = MaxForecaster(PersistenceForecaster(), CoastingCVForecaster())
    assert uses_points(both) and both.needs_points  # one part reads the detections, so the whole does
    first, second = run_forecast(PersistenceForecaster(), past), run_forecast(CoastingCVForecaster(), past, points)
    got = run_forecast(both, past, points)
    np.testing.assert_array_equal(got, np.maximum(first, second))
    assert (got > first).any() and (got > second).any()  # each part adds somewhere: neither is redundant
    assert not np.array_equal(both(past), got)  # maps alone: the tracker finds people as map peaks instead
    remembered = MemoForecaster(both)
    np.testing.assert_array_equal(run_forecast(remembered, past, points), got)
    with pytest.raises(ValueError, match="points for 2 samples"):
        both.forecast_with_points(past, points * 2)
    with pytest.raises(ValueError, match="two forecasters of the observations"):
        MaxForecaster("persistence", OracleForecaster())
    with pytest.raises(ValueError, match="unknown forecaster"):
        MaxForecaster("persistence", "nope")
    with pytest.raises(ValueError, match="shape"):
        both(past[0])


def test_shift_forecast_moves_frames_on_and_repeats_the_last():
    from crowdnav_env.forecasters import shift_forecast

    fc = np.arange(12, dtype=np.float32)[:, None, None] * np.ones((1, 2, 2), np.float32)  # frame j holds j
    np.testing.assert_array_equal(shift_forecast(fc, 0), fc)
    np.testing.assert_array_equal(shift_forecast(fc, 2)[:, 0, 0], [2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 11, 11])
    np.testing.assert_array_equal(shift_forecast(fc[None], 5)[0], shift_forecast(fc, 5))  # batched
    with pytest.raises(ValueError, match="age"):
        shift_forecast(fc, -1)
