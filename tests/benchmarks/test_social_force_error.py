"""benchmarks/experiments/social_force_error.py: the breakdown behind SocialForceForecaster's docstring."""

from benchmarks.experiments.social_force_error import errors


def test_the_breakdown_runs_and_ranks_what_each_row_knows():
    errs = errors(crowds=2)
    at_3s = {name: e[7].mean() for name, e in errs.items()}  # 3.2 s ahead, metres
    assert min(e.shape[1] for e in errs.values()) > 50  # people forecast
    # on the same tracks the social force beats constant velocity; the true goal beats every estimate
    assert at_3s["social_force (tracks)"] < at_3s["constant_velocity (tracks)"]
    # and solving for each person's desired velocity beats their mean velocity
    assert at_3s["social_force_fit (tracks)"] < at_3s["social_force (tracks)"]
    assert at_3s["true positions: social force, true goal and speed"] == min(at_3s.values())
