"""Evaluate CrowdMAC against copy-last on the ETH-UCY leave-one-out test scenes (DESIGN §8).

    crowdmac-evaluate                       # shipped weights, all five scenes, paper metric
    crowdmac-evaluate --scenes zara1 --weights runs/x/best.pt --textbook --miss-rate 0.3

Prints AD_JS / FD_JS per scene and the average, for the model and for copy-last. Misses (iid) are
applied to the observed inputs only; targets are the true future maps.
"""

from __future__ import annotations

import argparse
from typing import Callable, Sequence

import numpy as np
import torch

from crowdmac.data import SCENES, ClipDataset, eth_ucy_dataset, simulated_sequences
from crowdmac.metrics import JSAccumulator

ForecastFn = Callable[[torch.Tensor], torch.Tensor]  # (B, 8, H, W) -> (B, 12, H, W)


def copy_last(past: torch.Tensor) -> torch.Tensor:
    """The persistence baseline on tensors."""
    return past[:, -1:].expand(-1, 12, -1, -1)


def evaluate_fns(fns: dict[str, ForecastFn], dataset: ClipDataset, batch_size: int = 64,
                 textbook: bool = False, limit: int | None = None) -> dict[str, tuple[float, float]]:
    """AD/FD_JS of each forecast function over a dataset's windows (observed in, clean future).

    ``limit`` keeps an evenly spaced subset of windows (for quick validation during training).
    A function marked ``needs_points`` (:func:`with_points`) is called as ``fn(past, points)``
    with each window's observed detections.
    """
    idx = np.arange(len(dataset))
    if limit is not None and limit < len(idx):
        idx = np.linspace(0, len(idx) - 1, limit).round().astype(np.int64)
    accs = {k: JSAccumulator(textbook) for k in fns}
    for j in range(0, len(idx), batch_size):
        items = [dataset.sample(int(k)) for k in idx[j:j + batch_size]]
        past = torch.stack([o for o, _, _ in items])[:, :8]  # (B, 8, H, W) observed
        future = torch.stack([c for _, c, _ in items])[:, 8:]  # (B, 12, H, W) clean
        points = [p for _, _, p in items]
        for k, fn in fns.items():
            accs[k].update(fn(past, points) if getattr(fn, "needs_points", False) else fn(past), future)
    return {k: a.result() for k, a in accs.items()}


def with_points(fc) -> Callable:
    """A forecast function for :func:`evaluate_fns` from a forecaster that reads the detections
    (``forecast_with_points``, e.g. ``load_pretrained("sim", tracks=True)``, or ``from_points``)."""
    from crowdnav_env.forecasters import run_forecast  # noqa: PLC0415

    def fn(past: torch.Tensor, points) -> torch.Tensor:
        return torch.from_numpy(run_forecast(fc, past.numpy(), points))

    fn.needs_points = True
    return fn


SIM_SCENARIOS = ("crossing", "corridor", "bottleneck", "circle_crossing", "square_crossing", "plaza")


def sim_dataset(scenario: str, num_sequences: int = 20, num_frames: int = 40,
                miss_rate: float = 0.0, seed: int = 1000) -> ClipDataset:
    """Held-out CrowdNav-v0 clips (seeds >= 1000; training uses 10000+, validation 900+)."""
    return ClipDataset(simulated_sequences([scenario], num_sequences, num_frames, seed),
                       miss_rate=miss_rate, seed=seed)


def main(argv: Sequence[str] | None = None) -> None:
    """CLI entry point (``crowdmac-evaluate``)."""
    ap = argparse.ArgumentParser(description="CrowdMAC vs copy-last on ETH-UCY test scenes.")
    ap.add_argument("--scenes", nargs="+", default=None,
                    help=f"ETH-UCY scenes {SCENES}, or with --sim CrowdNav-v0 scenarios {SIM_SCENARIOS}")
    ap.add_argument("--sim", action="store_true",
                    help="evaluate the 'sim' weights on held-out CrowdNav-v0 clips (seeds >= 1000)")
    ap.add_argument("--weights", default=None,
                    help="a .safetensors or .pt file (one scene) or a directory/pattern with "
                         "{scene}; default: the shipped eth_ucy/<scene> weights")
    ap.add_argument("--split", default="test", choices=("train", "val", "test"))
    ap.add_argument("--textbook", action="store_true", help="textbook JS (mixture of normalised maps)")
    ap.add_argument("--miss-rate", type=float, default=0.0, help="iid miss-detection on the inputs")
    ap.add_argument("--mass", default="none", choices=("none", "last"))
    ap.add_argument("--fp32", action="store_true", help="run the model in fp32 instead of bf16")
    ap.add_argument("--refined", action="store_true",
                    help="add the shipped convolutional refinement head (crowdmac.refine; --sim only)")
    ap.add_argument("--tracks", action="store_true",
                    help="the refinement head that also reads a coasting constant-velocity forecast of the "
                         "detections (--sim only); the tracker alone is reported beside it")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if (args.refined or args.tracks) and (not args.sim or args.weights is not None):
        ap.error("--refined / --tracks apply to the shipped 'sim' weights only (use them with --sim, without --weights)")
    torch.set_flush_denormal(True)
    import crowdmac  # noqa: PLC0415
    from crowdmac.forecaster import CrowdMACForecaster, load_checkpoint_model  # noqa: PLC0415

    dtype = torch.float32 if args.fp32 else torch.bfloat16
    rows = []
    scenes = args.scenes or list(SIM_SCENARIOS if args.sim else SCENES)
    for scene in scenes:
        name = "sim" if args.sim else f"eth_ucy/{scene}"
        if args.weights is None:
            fc = crowdmac.load_pretrained(name, refined=args.refined, tracks=args.tracks, dtype=dtype, mass=args.mass)
        else:
            fc = CrowdMACForecaster(load_checkpoint_model(args.weights.format(scene=scene)), dtype=dtype,
                                    mass=args.mass)
        if args.sim:
            ds = sim_dataset(scene, miss_rate=args.miss_rate, seed=1000 + args.seed)
        else:
            ds = eth_ucy_dataset(scene, args.split, miss_rate=args.miss_rate, seed=args.seed)
        fns = {"crowdmac": with_points(fc) if fc.needs_points else fc.forecast_tensor, "copy_last": copy_last}
        if args.tracks:
            from crowdnav_env.baselines import CoastingCVForecaster  # noqa: PLC0415

            fns["tracker"] = with_points(CoastingCVForecaster())
        res = evaluate_fns(fns, ds, textbook=args.textbook)
        rows.append((scene, len(ds), res["crowdmac"], res["copy_last"]) + ((res["tracker"],) if args.tracks else ()))
    metric = "textbook JS" if args.textbook else "paper JS (public-code mixture)"
    where = "CrowdNav-v0 held-out clips" if args.sim else f"ETH-UCY {args.split}"
    print(f"{where}, {metric}, miss rate {args.miss_rate}")
    extra = f"  {'tracker AD/FD':>16s}" if args.tracks else ""
    print(f"{'scene':15s} {'windows':>7s}  {'CrowdMAC AD/FD':>16s}  {'copy-last AD/FD':>16s}" + extra)
    for scene, n, *res in rows:
        print(f"{scene:15s} {n:7d}" + "".join(f"  {r[0]:7.3f} / {r[1]:6.3f}" for r in res))
    mean = lambda j, i: float(np.mean([r[j][i] for r in rows]))  # noqa: E731
    print(f"{'average':15s} {'':7s}" + "".join(f"  {mean(j, 0):7.3f} / {mean(j, 1):6.3f}"
                                             for j in range(2, len(rows[0]))))


if __name__ == "__main__":
    main()
