"""A convolutional refinement head on top of a frozen CrowdMAC (an extension, not in the paper).

Why: the shipped model decodes 4-frame x 8-px tokens with one linear layer each. Its forecasts
are right about *how much* crowd is in each 1.6 m x 1.6 s block, but draw it as a blurred block
(README, Navigation: a person 1.2 s ahead keeps half of their peak density, and completed
current maps find missed people only as low blocks). A planner needs sharp people. Full-resolution
convolutions see the observed frames themselves, so they can put the mass back on the people:
sharpen the near future and, where someone was missed, continue the track of the frames before.

    python -m crowdmac.refine --out runs/refine --minutes 45          # train (resumable)
    python -m crowdmac.refine --out runs/refine --resume

The refiner maps (past 8, CrowdMAC's decoded past 8, CrowdMAC's future 12) -> future 12, as a
correction of CrowdMAC's future that starts at zero (the last layer is zero-initialised), clamped
at >= 0. It is trained on the same simulated clips and miss-detections as the ``sim`` weights,
with MSE against the clean future; CrowdMAC itself is frozen (its inference, bf16 where the CPU
has native bf16, runs without gradients, which keeps training cheap on a CPU).
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from crowdmac.forecaster import TRACKS_INPUT, check_tracker, read_safetensors, tracker_forecaster, write_safetensors
from crowdnav_env.cli import parse_dataclass
from crowdnav_env.forecasters import run_forecast


@dataclass(frozen=True)
class RefinerConfig:
    """Shape of :class:`ConvRefiner`; saved inside its weights file."""

    t_obs: int = 8
    t_pred: int = 12
    channels: int = 48  # feature maps per layer
    dilations: tuple[int, ...] = (1, 2, 4, 8, 1)  # 3x3 convs; receptive field 1 + 2 * sum = 33 px (6.6 m)
    input_scale: float = 100.0  # density units -> O(1) (one person's peak ~1.8)
    track_frames: int = 0  # > 0: also read a tracker's forecast of that many frames (= t_pred; see track_forecast)
    tracker: str = TRACKS_INPUT  # with track_frames: the forecaster of the detections whose forecast it reads

    def __post_init__(self) -> None:
        if self.t_obs < 1 or self.t_pred < 1 or self.channels < 1 or not self.dilations:
            raise ValueError(f"bad RefinerConfig {self}")
        if any(int(d) < 1 for d in self.dilations):
            raise ValueError(f"RefinerConfig.dilations must be >= 1, got {self.dilations}")
        if self.track_frames not in (0, self.t_pred):
            raise ValueError(f"RefinerConfig.track_frames must be 0 or t_pred={self.t_pred}, got {self.track_frames}")
        check_tracker(self.tracker)

    @classmethod
    def from_dict(cls, d: dict) -> "RefinerConfig":
        known = {f for f in cls.__dataclass_fields__}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown RefinerConfig fields {sorted(unknown)}")
        d = dict(d)
        if "dilations" in d:
            d["dilations"] = tuple(int(x) for x in d["dilations"])
        return cls(**d)


class ConvRefiner(nn.Module):
    """(past, decoded past, forecast[, tracker forecast]) -> refined forecast, all ``(B, T, H, W)``
    density units. With ``cfg.track_frames`` the refiner also reads a coasting constant-velocity
    forecast of the same detections (:func:`track_forecast`)."""

    def __init__(self, cfg: RefinerConfig = RefinerConfig()) -> None:
        super().__init__()
        self.cfg = cfg
        c_in, c = 2 * cfg.t_obs + cfg.t_pred + cfg.track_frames, cfg.channels
        layers, prev = [], c_in
        for d in cfg.dilations[:-1]:
            layers.append(nn.Conv2d(prev, c, 3, padding=d, dilation=d))
            prev = c
        self.body = nn.ModuleList(layers)
        d = cfg.dilations[-1]
        self.head = nn.Conv2d(prev, cfg.t_pred, 3, padding=d, dilation=d)
        nn.init.zeros_(self.head.weight)  # start as the identity: CrowdMAC's own forecast
        nn.init.zeros_(self.head.bias)

    @property
    def reads_tracks(self) -> bool:
        return self.cfg.track_frames > 0

    def forward(self, past: torch.Tensor, decoded: torch.Tensor, future: torch.Tensor,
                tracks: torch.Tensor | None = None) -> torch.Tensor:
        s = self.cfg.input_scale
        if self.reads_tracks != (tracks is not None):
            raise ValueError("this refiner reads a tracker forecast (track_frames > 0): pass tracks" if self.reads_tracks
                             else "this refiner has no tracker input (track_frames = 0), but tracks were passed")
        parts = [past, decoded, future] + ([tracks] if tracks is not None else [])
        # NCHW on purpose: channels-last ran the convolutions 1.3-1.7x faster in bf16 here, but changed the
        # forecasts at bf16 rounding (max 2.4e-4 of 0.035, runs/s14/exactness.py), so published results
        # would no longer reproduce exactly
        x = torch.cat(parts, dim=1) * s  # (B, 28 [+ 12], H, W)
        h = x
        for conv in self.body:
            h = F.gelu(conv(h))  # (B, C, H, W)
        return F.relu(future * s + self.head(h)) / s  # (B, 12, H, W)


def save_refiner(refiner: ConvRefiner, path: str | Path, base: str, extra: dict | None = None) -> None:
    """fp16 safetensors with the config and the name of the CrowdMAC weights it refines."""
    tensors = {k: v.detach().to(torch.float16).contiguous() for k, v in refiner.state_dict().items()}
    meta = {"format": "crowdmac-refiner-v1", "config": json.dumps(asdict(refiner.cfg)), "base": base}
    if extra:
        meta["info"] = json.dumps(extra)
    write_safetensors(tensors, path, meta)


def load_refiner(path: str | Path) -> tuple[ConvRefiner, str]:
    """(refiner in fp32 eval mode, name of its base CrowdMAC weights); ValueError on a bad file."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no refiner weights at {path}")
    meta, tensors = read_safetensors(path)
    tensors = {k: v.float() for k, v in tensors.items()}
    if meta.get("format") != "crowdmac-refiner-v1" or "config" not in meta:
        raise ValueError(f"{path}: not a CrowdMAC refiner file (format {meta.get('format')!r})")
    try:
        refiner = ConvRefiner(RefinerConfig.from_dict(json.loads(meta["config"])))
        refiner.load_state_dict(tensors, strict=True)
    except (ValueError, TypeError, RuntimeError) as exc:
        raise ValueError(f"{path}: refiner weights do not match their config ({exc})") from None
    return refiner.eval(), meta.get("base", "sim")


def warm_start(refiner: ConvRefiner, src: ConvRefiner) -> None:
    """Copy ``src``'s weights into ``refiner``; input channels ``src`` lacks (the tracker's) get
    zero weights, so the warm-started refiner begins as exactly ``src``."""
    if (src.cfg.channels, src.cfg.dilations) != (refiner.cfg.channels, refiner.cfg.dilations):
        raise ValueError(f"cannot warm-start a refiner of {refiner.cfg} from one of {src.cfg}")
    own = refiner.state_dict()
    for k, v in src.state_dict().items():
        if own[k].shape == v.shape:
            own[k] = v.clone()
        elif k == "body.0.weight" and own[k].shape[1] > v.shape[1]:
            own[k] = torch.zeros_like(own[k])
            own[k][:, :v.shape[1]] = v
        else:
            raise ValueError(f"cannot warm-start {k}: {tuple(v.shape)} -> {tuple(own[k].shape)}")
    refiner.load_state_dict(own)


@dataclass
class Args:
    out: str = "runs/refine"
    """run directory (last.pt, best.safetensors, log.csv)"""
    base: str = "sim"
    """shipped CrowdMAC weights to refine (frozen); must be a denoising model (visible_weight > 0)"""
    minutes: float = 45.0
    """stop after this many minutes of this invocation (a checkpoint is written first)"""
    total_samples: int = 200_000
    """cosine-schedule length in samples"""
    batch_size: int = 16
    """batch size"""
    lr: float = 1e-3
    """peak AdamW learning rate (100 samples of linear warm-up)"""
    miss_rate: float = 0.5
    """per-clip miss rate drawn from U[0, miss_rate] (the sim weights' recipe)"""
    miss_mode: str = "iid"
    """how training misses fall: iid, track (the env's persistent dropouts) or mixed (one of the two per clip)"""
    eval_every: int = 4_000
    """validate and checkpoint every this many samples"""
    val_limit: int = 600
    """evenly spaced validation windows"""
    channels: int = 48
    """feature maps per conv layer"""
    seed: int = 0
    """seed of data order, augmentation and misses"""
    resume: bool = False
    """continue from <out>/last.pt"""
    threads: int = 2
    """torch threads"""
    export: str = ""
    """also write the best refiner to this path at the end"""
    sim_cache: str = "runs/sim_cache"
    """prefix of the simulated-clip caches (shared with crowdmac-train; built if missing)"""
    sim_sequences: int = 600
    """simulated training sequences when the cache must be built (crowdmac-train's default)"""
    sim_frames: int = 60
    """frames per simulated sequence when the cache must be built"""
    tracks: bool = False
    """also feed the refiner a tracker's forecast of the same detections (crowdmac_tracks)"""
    tracker: str = TRACKS_INPUT
    """with --tracks: the forecaster of the detections that supplies it (saved in the refiner's config)"""
    val_miss_rate: float = 0.0
    """> 0: also validate with misses at this rate, and select on the mean of the clean and the missed AD_JS"""
    val_miss_modes: str = "iid"
    """the validation sets' kinds of misses at --val-miss-rate (comma-separated: iid,track validates on both)"""
    init_from: str = ""
    """start from these refiner weights (same channels); a --tracks refiner's tracker inputs start at zero"""
    quantile: float = 0.0
    """0: MSE (the conditional mean); in (0, 1): pinball loss, a per-pixel upper quantile of the future"""


def track_forecast(points: Sequence[Sequence[np.ndarray]], past: torch.Tensor,
                   tracker: str = TRACKS_INPUT) -> torch.Tensor:
    """The tracker input of a ``track_frames`` refiner: forecaster ``tracker``'s forecast ``(B, 12, H, W)``
    (default the coasting constant-velocity tracker, beside which the shipped heads were trained) of each
    sample's detections (per observed frame, ``(M_t, 2)`` map pixels), beside the maps ``past``
    ``(B, 8, H, W)`` drawn from them.

    Why a tracker beside the network: extrapolating sharp detections is what the classical
    pipeline does best (a person 1.2 s ahead keeps 0.93 of their peak, CrowdMAC's forecast about
    half), while what it cannot do, bring back people missed for several frames, is what a model
    of the whole crowd can. The refiner sees both and learns where to trust which."""
    return torch.from_numpy(run_forecast(tracker_forecaster(tracker), np.asarray(past), list(points)))  # (B, 12, H, W)


def validate_refiner(model, refiner: ConvRefiner, ds, limit: int) -> tuple[float, float]:
    """AD/FD_JS of the refined forecast over ``limit`` evenly spaced windows of ``ds``."""
    from crowdmac.evaluate import evaluate_fns  # noqa: PLC0415

    def refined(past: torch.Tensor, points=None) -> torch.Tensor:
        tracks = track_forecast(points, past, refiner.cfg.tracker) if refiner.reads_tracks else None
        fut, dec = _frozen_forecast(model, past)
        with torch.no_grad():
            return refiner.eval()(past, dec, fut, tracks)

    refined.needs_points = refiner.reads_tracks
    return evaluate_fns({"r": refined}, ds, limit=limit)["r"]


def training_loss(pred: torch.Tensor, target: torch.Tensor, quantile: float = 0.0) -> torch.Tensor:
    """MSE, or with ``quantile`` in (0, 1) the pinball loss, whose minimiser is that quantile of each
    pixel's future density. Why a quantile: the mean splits an uncertain person's mass over their
    possible places until no place reaches a planner's threshold; an upper quantile keeps every place
    that holds them with probability > 1 - quantile near full density (a margin that grows with the
    uncertainty)."""
    if quantile == 0.0:
        return F.mse_loss(pred, target)
    if not 0.0 < quantile < 1.0:
        raise ValueError(f"quantile must be 0 (MSE) or in (0, 1), got {quantile}")
    err = target - pred
    return torch.maximum(quantile * err, (quantile - 1.0) * err).mean()


def _frozen_forecast(model, past: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    with torch.inference_mode():
        fut, dec = model.forecast(past.to(next(model.parameters()).dtype), observed=True)
    return fut.float().clone(), dec.float().clone()


def main(argv: Sequence[str] | None = None) -> None:
    """Train a refiner for ``--base`` (see the module docstring)."""
    from tqdm import tqdm  # noqa: PLC0415

    from crowdmac import load_pretrained  # noqa: PLC0415
    from crowdmac.evaluate import evaluate_fns  # noqa: PLC0415
    from crowdmac.train import Args as TrainArgs  # noqa: PLC0415
    from crowdmac.train import build_data, lr_at, sample_indices, save_atomic  # noqa: PLC0415

    args = parse_dataclass(Args, argv, __doc__.split("\n")[0])
    training_loss(torch.zeros(1), torch.zeros(1), args.quantile)  # a bad --quantile fails before any work
    check_tracker(args.tracker)  # and so does a bad --tracker
    if args.tracker != TRACKS_INPUT and not args.tracks:
        raise ValueError(f"--tracker {args.tracker} is the input of a --tracks refiner; add --tracks")
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from crowdmac.forecaster import default_dtype  # noqa: PLC0415

    base = load_pretrained(args.base, dtype=default_dtype())  # the dtype the env's forecasts run at here
    if base.cfg.visible_weight <= 0:
        raise ValueError(f"--base {args.base!r} has no denoising decoder (visible_weight 0); the refiner needs one")
    model = base.model
    data_args = TrainArgs(data="sim", miss_rate=args.miss_rate, miss_uniform=True, miss_mode=args.miss_mode,
                          seed=args.seed,
                          sim_cache=args.sim_cache, sim_sequences=args.sim_sequences,
                          sim_frames=args.sim_frames, total_samples=args.total_samples, lr=args.lr,
                          warmup_samples=100)
    train_ds, val_ds = build_data(data_args)
    val_sets = [val_ds]
    if args.val_miss_rate > 0:
        from crowdmac.data import ClipDataset  # noqa: PLC0415

        val_seqs = list(zip(val_ds.seqs, val_ds.centres, val_ds.ids))
        val_sets += [ClipDataset(val_seqs, miss_rate=args.val_miss_rate, seed=900, miss_mode=mode)
                     for mode in args.val_miss_modes.split(",")]
    track_frames = RefinerConfig().t_pred if args.tracks else 0
    refiner = ConvRefiner(RefinerConfig(channels=args.channels, track_frames=track_frames, tracker=args.tracker))
    if args.init_from:
        warm_start(refiner, load_refiner(args.init_from)[0])
    opt = torch.optim.AdamW(refiner.parameters(), lr=args.lr, weight_decay=1e-5)
    samples, best = 0, (float("inf"), -1)
    if args.resume and (out / "last.pt").exists():
        ck = torch.load(out / "last.pt", map_location="cpu", weights_only=True)
        refiner = ConvRefiner(RefinerConfig.from_dict(ck["config"]))
        refiner.load_state_dict(ck["model"])
        opt = torch.optim.AdamW(refiner.parameters(), lr=args.lr, weight_decay=1e-5)
        opt.load_state_dict(ck["opt"])
        samples, best = int(ck["samples_seen"]), tuple(ck["best"])
        if refiner.reads_tracks != args.tracks or (args.tracks and refiner.cfg.tracker != args.tracker):
            raise ValueError(f"{out / 'last.pt'} was trained with tracks={refiner.reads_tracks}, tracker="
                             f"{refiner.cfg.tracker!r}; resume it with the same --tracks and --tracker")
    t_obs = refiner.cfg.t_obs

    def validate() -> tuple[float, float]:
        """(selection AD_JS, clean FD_JS); the selection value is the clean AD_JS, or with
        ``val_miss_rate`` the mean of the clean and the missed-detection AD_JS."""
        res = [validate_refiner(model, refiner, d, args.val_limit) for d in val_sets]
        if len(res) > 1:
            missed = ", ".join(f"{m} {r[0]:.4f}" for m, r in zip(args.val_miss_modes.split(","), res[1:]))
            bar.write(f"  val AD clean {res[0][0]:.4f}, at {args.val_miss_rate:g} misses: {missed}")
        if len(res) == 1:
            return res[0]
        return (0.5 * res[0][0] + 0.5 * sum(r[0] for r in res[1:]) / (len(res) - 1), res[0][1])

    log = out / "log.csv"
    if not log.exists():
        base_val = evaluate_fns({"b": lambda p: _frozen_forecast(model, p)[0]}, val_ds, limit=args.val_limit)["b"]
        with open(log, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["samples_seen", "train_mse", "val_ad_js", "val_fd_js", "lr", "samples_per_s"])
            w.writerow([0, "", f"{base_val[0]:.5f}", f"{base_val[1]:.5f}", "", ""])
        print(f"base CrowdMAC {args.base}: val AD/FD {base_val[0]:.4f}/{base_val[1]:.4f}", flush=True)

    def checkpoint(val: tuple[float, float]) -> None:
        nonlocal best
        if val[0] < best[0]:
            best = (val[0], samples)
            save_refiner(refiner, out / "best.safetensors", args.base,
                         extra={"val_ad_js": val[0], "val_fd_js": val[1], "samples_seen": samples})
        save_atomic({"config": asdict(refiner.cfg), "model": refiner.state_dict(), "opt": opt.state_dict(),
                     "samples_seen": samples, "best": list(best), "args": asdict(args)}, out / "last.pt")

    bar = tqdm(total=args.total_samples, initial=samples, unit="sample", mininterval=10, dynamic_ncols=True)
    t0 = t_eval = time.time()
    since, mse_sum, mse_n = samples, 0.0, 0
    while samples < args.total_samples:
        items = []
        for ep, k in sample_indices(len(train_ds), args.seed, samples, args.batch_size):
            train_ds.set_epoch(ep)
            items.append(train_ds.sample(k))
        x_in = torch.stack([a for a, _, _ in items])  # (B, 20, H, W) observed with misses
        x_t = torch.stack([b for _, b, _ in items])  # (B, 20, H, W) clean
        past, target = x_in[:, :t_obs], x_t[:, t_obs:]
        tracks = track_forecast([c for _, _, c in items], past, refiner.cfg.tracker) if refiner.reads_tracks else None
        fut, dec = _frozen_forecast(model, past)
        for g in opt.param_groups:
            g["lr"] = lr_at(data_args, samples)
        pred = refiner.train()(past, dec, fut, tracks)  # (B, 12, H, W)
        loss = training_loss(pred * refiner.cfg.input_scale, target * refiner.cfg.input_scale, args.quantile)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(refiner.parameters(), 1.0)
        opt.step()
        samples += args.batch_size
        mse_sum, mse_n = mse_sum + float(loss.detach()), mse_n + 1
        bar.update(args.batch_size)
        out_of_time = time.time() - t0 > 60 * args.minutes
        if samples // args.eval_every > (samples - args.batch_size) // args.eval_every or out_of_time \
                or samples >= args.total_samples:
            val = validate()
            sps = (samples - since) / max(1e-6, time.time() - t_eval)
            checkpoint(val)
            with open(log, "a", newline="") as fh:
                csv.writer(fh).writerow([samples, f"{mse_sum / max(1, mse_n):.6f}", f"{val[0]:.5f}",
                                         f"{val[1]:.5f}", f"{lr_at(data_args, samples):.3e}", f"{sps:.1f}"])
            bar.write(f"samples {samples}: train mse {mse_sum / max(1, mse_n):.4f}, val AD/FD "
                      f"{val[0]:.4f}/{val[1]:.4f} (best {best[0]:.4f}), {sps:.1f} samples/s")
            since, mse_sum, mse_n, t_eval = samples, 0.0, 0, time.time()
            if out_of_time:
                break
    bar.close()
    save_refiner(refiner, out / "final.safetensors", args.base, extra={"samples_seen": samples})
    if args.export and (out / "best.safetensors").exists():
        refiner_best, _ = load_refiner(out / "best.safetensors")
        save_refiner(refiner_best, args.export, args.base, extra={"val_ad_js": best[0], "samples_seen": best[1],
                                                                 "run": str(out)})
        print(f"exported the best refiner (val AD {best[0]:.4f} at {best[1]} samples) to {args.export}")


if __name__ == "__main__":
    main()
