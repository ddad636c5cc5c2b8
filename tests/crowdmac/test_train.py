"""Training: a tiny run, checkpoint contents, exact resume after a kill, DDP with 2 processes."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from crowdmac.forecaster import load_checkpoint_model, load_weights
from crowdmac.train import Args, lr_at, main, parse_args, sample_indices

REPO = Path(__file__).resolve().parents[2]
TINY = ["--config", "tiny", "--batch-size", "4", "--val-limit", "16", "--threads", "1",
        "--warmup-samples", "8", "--no-augment"]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def test_help_lists_docstrings(capsys):
    with pytest.raises(SystemExit):
        parse_args(["--help"])
    assert "peak learning rate" in capsys.readouterr().out


def test_schedule_and_sampling():
    a = Args(lr=1e-3, min_lr=0.0, warmup_samples=10, total_samples=110)
    assert lr_at(a, 0) == pytest.approx(1e-4) and lr_at(a, 10) == pytest.approx(1e-3)
    assert lr_at(a, 110) == pytest.approx(0.0, abs=1e-12) and lr_at(a, 60) == pytest.approx(5e-4)
    idx = sample_indices(5, 0, 3, 7)
    assert [e for e, _ in idx] == [0, 0, 1, 1, 1, 1, 1]
    assert sorted(k for e, k in idx if e == 1) == list(range(5))


def test_tiny_run_writes_checkpoints(tmp_path):
    out = tmp_path / "run"
    main(TINY + ["--out", str(out), "--total-samples", "16", "--eval-every", "8",
                 "--export", str(tmp_path / "w.safetensors")])
    ck = torch.load(out / "last.pt", weights_only=True)
    assert ck["samples_seen"] == 16 and set(ck) >= {"config", "model", "opt", "gen_states", "best"}
    assert (out / "log.csv").read_text().count("\n") == 4 and (out / "done").exists()
    assert load_weights(tmp_path / "w.safetensors").cfg.enc_dim == 32
    assert load_checkpoint_model(out / "best.pt").cfg.enc_dim == 32


def test_resume_after_kill_is_exact(tmp_path):
    base = TINY + ["--total-samples", "400", "--eval-every", "40"]
    ref = tmp_path / "ref"
    main(base + ["--out", str(ref)])
    run = tmp_path / "killed"
    cmd = [sys.executable, "-m", "crowdmac.train", *base, "--out", str(run)]
    proc = subprocess.Popen(cmd, cwd=REPO, env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while not (run / "last.pt").exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (run / "last.pt").exists()
    killed_at = torch.load(run / "last.pt", weights_only=True)["samples_seen"]
    main(base + ["--out", str(run), "--resume"])
    a = torch.load(ref / "last.pt", weights_only=True)
    b = torch.load(run / "last.pt", weights_only=True)
    assert b["samples_seen"] == 400 and killed_at <= 400
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    assert a["best"] == b["best"]


@pytest.mark.skipif(shutil.which("torchrun") is None and not (Path(sys.executable).parent / "torchrun").exists(),
                    reason="torchrun not available")
def test_ddp_two_processes(tmp_path):
    torchrun = shutil.which("torchrun") or str(Path(sys.executable).parent / "torchrun")
    out = tmp_path / "ddp"
    cmd = [torchrun, "--standalone", "--nproc_per_node=2", "-m", "crowdmac.train", *TINY,
           "--out", str(out), "--total-samples", "32", "--eval-every", "16"]
    res = subprocess.run(cmd, cwd=REPO, env=_env(), capture_output=True, text=True, timeout=90)
    assert res.returncode == 0, res.stderr[-2000:]
    ck = torch.load(out / "last.pt", weights_only=True)
    assert ck["samples_seen"] == 32 and len(ck["gen_states"]) == 2


def test_loss_overrides_are_saved_in_the_checkpoint(tmp_path):
    out = tmp_path / "run"
    main(TINY + ["--out", str(out), "--total-samples", "8", "--eval-every", "8", "--future-decay", "0.1",
                 "--visible-weight", "0.5"])
    cfg = load_checkpoint_model(out / "last.pt").cfg
    assert cfg.future_decay == pytest.approx(0.1) and cfg.visible_weight == pytest.approx(0.5)
