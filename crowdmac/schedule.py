"""The training queue that produced the shipped weights, run sequentially and resumably (rerun the
same command after a kill; finished stages are skipped):

    nohup nice -n 10 python -m crowdmac.schedule --root runs/queue --ft-samples 8000 --ft-minutes 5 --threads 2 \
        > runs/queue/log.txt 2>&1 &
    python -m crowdmac.schedule --root runs/queue --ablation     # the zara1 masking ablation

Stage 1 ("sim"): config ``small_local`` from scratch, future prediction with TDM on the observed
tokens, ReLU with straight-through gradient, lr 5e-4, on simulated CrowdNav-v0 clips of six
scenarios whose inputs have iid misses at a per-clip rate ~ U[0, 0.5] (targets clean) ->
ROOT/sim/best.pt.
Stage 1b ("sim_near"): from stage 1's best, future-only masking (every observed token visible),
the loss of future time index k weighted by 0.1**k (``future_decay``), same data and misses,
lr 2e-4 -> ROOT/sim_near/best.pt. Why (measured on ``crossing``): after
stage 1 the first forecast frames were no better than copy-last (0.4 s-ahead MSE 0.086 against
0.085), because the uniform loss is dominated by the far future, and TDM hides the latest observed
tokens in training that inference always shows; a fine-tune that kept TDM with decay 0.1 or 0.4
left the 0.4 s-ahead error at copy-last's for 10-25k samples, future-only masking with the same
decay moved it within 5k.
Stage 1c ("sim_denoise"): from stage 1b's best, the same recipe plus the denoising loss on the
visible tokens (``visible_weight`` 0.5: the decoded observed tokens pulled towards the clean maps),
15k samples -> weights/sim.safetensors, the env's forecaster. Why: ``complete()`` reads those
decoded tokens; without this stage it made the observed maps worse (JS 0.116 against 0.082 at 30%
misses), with it better (0.051). Val AD_JS also fell, 0.1602 -> 0.1539, but a control with the same
15k samples and no denoising loss reached 0.1538 (and completed maps at 0.118): the extra samples
improved the forecast, the denoising loss made completion work at no cost to it.
Stage 2 (each ETH-UCY split): from stage 1b's best, the same near-future recipe on clean inputs,
lr 2e-4, selection on the split's val windows (the starting point included) ->
weights/eth_ucy_<scene>.safetensors. (Earlier shipped splits used TDM from stage 1; on every
split the near-future fine-tune had the better val AD, see the README.)

Why these choices (measured, see crowdmac/config.py): the earlier ReLU output and L1 term made the
forecast mass decay over the horizon (16.6 true people -> 6 by the last frame on sim validation),
because a ReLU passes no gradient to an empty pixel that a person is about to walk into; the
straight-through ReLU keeps outputs non-negative without that trap. Each stage has a wall-clock
cap; a capped stage still exports its best validated checkpoint. An earlier recipe pretrained
``small_res`` with multi-task masking first; ``small_local`` learns motion from scratch faster
than that model ever did (crowdmac/config.py), so the extra stage went.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from crowdmac.forecaster import WEIGHTS_DIR

FT_ORDER = ("zara1", "eth", "hotel", "univ", "zara2")
NEAR_SAMPLES, NEAR_MINUTES = 45_000, 26.0  # stage 1b ("sim_near")
DENOISE_SAMPLES, DENOISE_MINUTES = 15_000, 10.0  # stage 1c ("sim_denoise")
# The zara1 masking ablation (issue: future-only, + TM, + DM, TDM, TDM + multi-task), each a
# fine-tune from the same sim checkpoint with the same budget. DM alone uses a fixed ratio of 0.76,
# the mean of TDM's gamma over the two observed time indices for lambda ~ U[0, 9].
ABLATION = {
    "future_only": ["--tasks", "future", "--no-temporal", "--no-density", "--fixed-ratio", "0"],
    "tm": ["--tasks", "future", "--temporal", "--no-density"],
    "dm": ["--tasks", "future", "--no-temporal", "--density", "--fixed-ratio", "0.76"],
    "tdm": ["--tasks", "future", "--temporal", "--density"],
    "tdm_multitask": ["--tasks", "future,past,interp", "--temporal", "--density"],
}
# every observed token visible, future time index k weighted 0.1**k (stage 1b and the ETH splits)
NEAR_FLAGS = ABLATION["future_only"] + ["--future-decay", "0.1"]


def _common(config: str, threads: int) -> list[str]:
    return ["--config", config, "--threads", str(threads), "--resume", "--l1-weight", "0"]


def _finetune(common: list[str], run_dir: Path, scene: str, init: str, samples: int, minutes: float,
              masking: list[str]) -> list[str]:
    """train argv of one ETH-UCY fine-tune (the shipped splits and the ablation rows share it)."""
    return common + ["--val-limit", "400", "--data", "eth_ucy", "--scene", scene, "--out", str(run_dir),
                     "--init", init, "--lr", "2e-4", "--weight-decay", "1e-4",
                     "--total-samples", str(samples), "--warmup-samples", "1000",
                     "--eval-every", "2000", "--max-minutes", str(minutes), *masking]


def _sim_finetune(common: list[str], root: Path, name: str, init: str, samples: int, minutes: float,
                  flags: list[str]) -> tuple[str, list[str]]:
    """A stage that fine-tunes ROOT/<init>/best.pt on the simulated clips with stage 1's misses."""
    return (str(root / name), common + [
        "--data", "sim", "--out", str(root / name), "--init", str(root / init / "best.pt"), *flags,
        "--lr", "2e-4", "--miss-rate", "0.5", "--miss-uniform", "--total-samples", str(samples),
        "--warmup-samples", "1000", "--eval-every", "5000", "--val-limit", "600", "--max-minutes", str(minutes)])


def stages(root: Path, sim_samples: int, ft_samples: int, sim_minutes: float,
           ft_minutes: float, config: str, threads: int) -> list[tuple[str, list[str]]]:
    """(run dir, train argv) of every stage, in order."""
    common = _common(config, threads)
    out = [(str(root / "sim"), common + [
        "--data", "sim", "--out", str(root / "sim"), "--out-act", "relu_st", "--tasks", "future",
        "--lr", "5e-4", "--miss-rate", "0.5", "--miss-uniform", "--total-samples", str(sim_samples),
        "--warmup-samples", "2000", "--eval-every", "5000", "--val-limit", "600",
        "--max-minutes", str(sim_minutes)]),
        _sim_finetune(common, root, "sim_near", "sim", NEAR_SAMPLES, NEAR_MINUTES, NEAR_FLAGS),
        _sim_finetune(common, root, "sim_denoise", "sim_near", DENOISE_SAMPLES, DENOISE_MINUTES,
                      NEAR_FLAGS + ["--visible-weight", "0.5", "--export", str(WEIGHTS_DIR / "sim.safetensors")])]
    for scene in FT_ORDER:
        d = root / f"ft_{scene}"
        export = ["--export", str(WEIGHTS_DIR / f"eth_ucy_{scene}.safetensors")]
        out.append((str(d), _finetune(common, d, scene, str(root / "sim_near" / "best.pt"), ft_samples,
                                      ft_minutes, NEAR_FLAGS + export)))
    return out


def ablation_stages(root: Path, init: str, samples: int, minutes: float, config: str,
                    threads: int) -> list[tuple[str, list[str]]]:
    """(run dir, train argv) of each zara1 ablation row; nothing is exported (not shipped)."""
    common = _common(config, threads)
    return [(str(root / f"ab_{name}"),
             _finetune(common, root / f"ab_{name}", "zara1", init, samples, minutes, flags))
            for name, flags in ABLATION.items()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", default="runs/queue")
    ap.add_argument("--sim-samples", type=int, default=70_000, help="the sim stage's planned samples")
    ap.add_argument("--ft-samples", type=int, default=25_000)
    ap.add_argument("--sim-minutes", type=float, default=36.0)
    ap.add_argument("--ft-minutes", type=float, default=16.0)
    ap.add_argument("--config", default="small_local")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--ablation", action="store_true",
                    help="run the zara1 masking ablation (from ROOT/sim/best.pt, --ft-samples each) instead")
    args = ap.parse_args()
    root = Path(args.root)
    if args.ablation:
        todo = ablation_stages(root, str(root / "sim" / "best.pt"), args.ft_samples, args.ft_minutes,
                               args.config, args.threads)
    else:
        todo = stages(root, args.sim_samples, args.ft_samples, args.sim_minutes, args.ft_minutes,
                      args.config, args.threads)
    for run_dir, argv in todo:
        if (Path(run_dir) / "done").exists() or (Path(run_dir) / "capped").exists():
            print(f"skip {run_dir} (finished)", flush=True)
            continue
        Path(run_dir).mkdir(parents=True, exist_ok=True)
        print(f"run {run_dir}: {' '.join(argv)}", flush=True)
        with open(Path(run_dir) / "log.txt", "a") as log:
            rc = subprocess.call([sys.executable, "-m", "crowdmac.train", *argv], stdout=log,
                                 stderr=subprocess.STDOUT)
        if rc != 0:
            print(f"{run_dir} failed (rc {rc}); see its log.txt", flush=True)
            sys.exit(rc)
        if not (Path(run_dir) / "done").exists():
            (Path(run_dir) / "capped").write_text("stopped by --max-minutes\n")
        print(f"finished {run_dir}", flush=True)


if __name__ == "__main__":
    main()
