import json

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from benchmarks.plot_ppo_curves import main, read_curve, running_mean  # noqa: E402


def _log(path, rows):
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_running_mean_and_sorted_curve(tmp_path):
    np.testing.assert_allclose(running_mean(np.array([1.0, 3.0, 5.0, 7.0]), 2), [1.0, 2.0, 4.0, 6.0])
    _log(tmp_path / "e.jsonl", [{"timesteps": 20, "collision_rate": 0.5, "success_rate": 0.1},
                               {"timesteps": 10, "collision_rate": 0.9, "success_rate": 0.0}])
    c = read_curve(tmp_path / "e.jsonl")
    assert list(c["timesteps"]) == [10, 20] and list(c["collision_rate"]) == [0.9, 0.5]


def test_cli_copies_logs_and_plots(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    _log(run / "evaluations.jsonl", [{"timesteps": 10_000 * i, "collision_rate": 1 - 0.1 * i, "success_rate": 0.05 * i}
                                     for i in range(1, 8)])
    out = tmp_path / "fig.png"
    main(["--runs", f"past only (seed 0)={run}", "--curves", str(tmp_path / "curves"), "--out", str(out)])
    assert out.stat().st_size > 5_000
    assert read_curve(tmp_path / "curves" / "past_only_seed_0.jsonl")["timesteps"][-1] == 70_000


def test_bad_logs_and_specs_are_named(tmp_path):
    (tmp_path / "bad.jsonl").write_text('{"timesteps": 1}\n')
    with pytest.raises(ValueError, match="bad.jsonl:1"):
        read_curve(tmp_path / "bad.jsonl")
    with pytest.raises(SystemExit, match="NAME=DIR"):
        main(["--runs", str(tmp_path)])
    with pytest.raises(SystemExit, match="no "):
        main(["--runs", f"x={tmp_path / 'missing'}", "--curves", str(tmp_path / "c"), "--out", str(tmp_path / "f.png")])
