"""Export a run's validation-selected checkpoint as shipped weights (row-wise int8 safetensors).

    python -m crowdmac.export runs/queue/sim sim
    python -m crowdmac.export runs/queue/ft_zara1 eth_ucy/zara1

Why a separate step: a training run's ``--export`` writes fp16; the package ships int8 (half the
size, forecasts unchanged at the metric's resolution, see ``quantize_weights``).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import torch

from . import PRETRAINED, ABLATIONS, weights_path
from .forecaster import load_checkpoint_model, quantize_weights, save_weights


def export(run_dir: str | Path, name: str) -> Path:
    """``run_dir/best.pt`` -> ``crowdmac/weights/<name>.safetensors`` (int8); returns the path."""
    if name not in PRETRAINED + ABLATIONS:
        raise ValueError(f"unknown weights name {name!r}; choose from {PRETRAINED + ABLATIONS}")
    best = Path(run_dir) / "best.pt"
    if not best.exists():
        raise FileNotFoundError(f"{best} does not exist (has the run validated once?)")
    ck = torch.load(best, map_location="cpu", weights_only=True)
    model = load_checkpoint_model(best)
    extra = {"run": str(run_dir), "val_ad_js": float(ck["best"][0]), "samples_seen": int(ck["samples_seen"])}
    dst = weights_path(name)
    with tempfile.TemporaryDirectory() as tmp:
        fp16 = Path(tmp) / "w.safetensors"
        save_weights(model, fp16, extra=extra)
        quantize_weights(fp16, dst)
    return dst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("name", help=f"one of {PRETRAINED + ABLATIONS}")
    a = ap.parse_args()
    print(export(a.run_dir, a.name))


if __name__ == "__main__":
    main()
