"""agents.demo: several agents on one seed, tiled into one video."""

import json

import numpy as np
import pytest
from PIL import Image

from agents.demo import LABEL_PX, main, record, side_by_side
from agents.evaluate import main as evaluate_main


def test_panels_replay_the_evaluators_episodes(tmp_path):
    # The demo drives agents.evaluate's own episodes: same outcome and length as a --per-episode record.
    evaluate_main(["--agent", "reactive", "--episodes", "1", "--seeds", "1000-1000", "--miss-rate", "0.3",
                   "--json", str(tmp_path / "r.json"), "--per-episode", str(tmp_path / "r.eps.json"),
                   "--no-progress"])
    want = json.loads((tmp_path / "r.eps.json").read_text())[0]
    frames, rec = record("reactive", 1000, 0.3)
    assert (rec["outcome"], rec["steps"]) == (want["outcome"], want["steps"])
    assert len(frames) == rec["steps"] + 1  # the reset frame, then one per step


def test_side_by_side_tiles_and_holds_the_last_frame():
    a = [np.full((40, 40, 3), v, np.uint8) for v in (10, 20, 30, 40)]
    b = [np.full((40, 40, 3), v, np.uint8) for v in (100, 200)]
    out = side_by_side([("a", a, {"outcome": "success"}), ("b", b, {"outcome": "collision"})], size_px=64)
    assert len(out) == 4 and out[0].shape == (64 + 2 * LABEL_PX, 2 * 64 + 4, 3)

    def body(frame, k):  # panel k's map, without its label bars
        return frame[LABEL_PX:LABEL_PX + 64, k * (64 + 4):k * (64 + 4) + 64]

    assert [int(body(f, 0)[0, 0, 0]) for f in out] == [10, 20, 30, 40]  # a plays every frame
    assert [int(body(f, 1)[0, 0, 0]) for f in out] == [100, 200, 200, 200]  # b holds its last one
    status_b = out[-1][LABEL_PX + 64:, 64 + 4:]
    assert (status_b[..., 0] > status_b[..., 1] + 60).any()  # the collision status is drawn in red
    with pytest.raises(ValueError, match="no runs"):
        side_by_side([])
    with pytest.raises(ValueError, match="'c' has no frames"):
        side_by_side([("c", [], {"outcome": "timeout"})])


def test_cli_writes_a_gif_and_refuses_bad_arguments(tmp_path, capsys):
    out = tmp_path / "d.gif"
    main(["--agents", "straight", "straight", "--labels", "one", "two", "--seed", "3", "--miss-rate", "0",
          "--size-px", "64", "--out", str(out)])
    im = Image.open(out)
    assert im.size == (2 * 64 + 4, 64 + 2 * LABEL_PX) and im.n_frames > 1
    assert im.info["duration"] == 400  # one 0.4 s step per frame: real time
    for bad, message in ((["--miss-rate", "1.5"], "must lie in [0, 1]"), (["--size-px", "8"], "at least 64"),
                         (["--out", str(tmp_path / "d.avi")], "must end in .gif or .mp4"),
                         (["--labels", "only-one"], "1 given for 2 agents"),
                         (["--scenario", "moon"], "invalid choice"),
                         (["--agents", "nobody"], "--agents nobody: unknown agent")):
        args = ["--agents", "straight", "reactive", "--out", str(tmp_path / "x.gif"), *bad]
        with pytest.raises(SystemExit):
            main(args)
        assert message in capsys.readouterr().err
    assert not (tmp_path / "x.gif").exists()
