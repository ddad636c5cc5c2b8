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
    a = [np.full((40, 40, 3), v, np.uint8) for v in (10, 20, 30)]
    b = [np.full((40, 40, 3), 200, np.uint8)]
    rec = {"outcome": "collision"}
    out = side_by_side([("a", a, rec), ("b", b, rec)], size_px=64)
    assert len(out) == 3
    assert out[0].shape == (64 + 2 * LABEL_PX, 2 * 64 + 4, 3)
    body_b = out[-1][LABEL_PX:LABEL_PX + 64, 64 + 4:]
    assert (body_b == 200).all()  # b finished at frame 0 and holds it
    with pytest.raises(ValueError, match="no runs"):
        side_by_side([])


def test_cli_writes_a_gif_and_refuses_bad_arguments(tmp_path, capsys):
    out = tmp_path / "d.gif"
    main(["--agents", "straight", "straight", "--labels", "one", "two", "--seed", "3", "--miss-rate", "0",
          "--size-px", "64", "--out", str(out)])
    im = Image.open(out)
    assert im.size == (2 * 64 + 4, 64 + 2 * LABEL_PX) and im.n_frames > 1
    for bad in (["--miss-rate", "1.5"], ["--size-px", "8"], ["--out", str(tmp_path / "d.avi")],
                ["--labels", "only-one"]):
        with pytest.raises(SystemExit):
            main(["--agents", "straight", "reactive", *bad])
    assert "must lie in [0, 1]" in capsys.readouterr().err
