"""Train CrowdMAC (cleanrl-style: one file, one dataclass of arguments whose docstrings are --help).

    crowdmac-train --data eth_ucy --scene zara1 --out runs/zara1
    crowdmac-train --data sim --out runs/sim --total-samples 200000
    crowdmac-train --out runs/zara1 --resume                     # continue a killed run exactly
    crowdmac-train --init runs/sim/best.pt --scene zara1 --tasks future   # fine-tune
    torchrun --nproc_per_node=2 -m crowdmac.train ...            # DDP (gloo on CPU)

AdamW, linear warm-up + cosine decay (by samples seen), MSE on masked tokens (targets x 100),
multi-task TDM masking per step. Checkpoints (``last.pt`` every eval, ``best.pt`` on the best
validation AD_JS) are written atomically; ``--resume`` restores model, optimiser, schedule
position, mask RNG and data order. Selection uses validation only, never test.

bf16: the compute copy of the model is bf16 (AMX makes its matmuls several times faster than fp32
on this CPU) while AdamW updates an fp32 master copy, so small updates are not rounded away.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
import torch.distributed as dist
import torch.nn as nn

from crowdnav_env.cli import parse_dataclass

from crowdmac.data import (Augment, ClipDataset, eth_ucy_dataset, load_sequences, save_sequences,
                           simulated_sequences)
from crowdmac.evaluate import copy_last, evaluate_fns
from crowdmac.forecaster import CrowdMACForecaster, load_checkpoint_model, save_weights
from crowdmac.masking import MaskGenerator, MaskingConfig
from crowdmac.model import CONFIGS, CrowdMAC, CrowdMACConfig, count_params


@dataclass
class Args:
    out: str = "runs/crowdmac"
    """run directory (last.pt, best.pt, best.safetensors, log.csv)"""
    config: str = "small_local"
    """named model config: paper | small | small_res | small_local (shipped) | tiny"""
    data: str = "eth_ucy"
    """training data: eth_ucy (one leave-one-out split) or sim (CrowdNav-v0 clips)"""
    scene: str = "zara1"
    """ETH-UCY test scene whose train/val split is used (data=eth_ucy)"""
    sim_scenarios: str = "crossing,corridor,bottleneck,circle_crossing,square_crossing,plaza"
    """comma-separated CrowdNav-v0 scenarios for data=sim"""
    sim_sequences: int = 600
    """number of simulated training sequences (cached in sim_cache)"""
    sim_frames: int = 60
    """frames per simulated sequence (each gives frames - 19 windows)"""
    sim_cache: str = "runs/sim_cache"
    """prefix of the simulated-clip caches (<prefix>_train.npz, <prefix>_val.npz)"""
    total_samples: int = 100_000
    """training length in samples (the schedule's unit)"""
    batch_size: int = 16
    """per-process batch size"""
    lr: float = 5e-4
    """peak learning rate (paper 5e-4)"""
    min_lr: float = 1e-6
    """final learning rate of the cosine decay"""
    weight_decay: float = 1e-5
    """AdamW weight decay (paper 1e-5)"""
    warmup_samples: int = 5_000
    """linear warm-up length in samples"""
    grad_clip: float = 1.0
    """gradient-norm clip (0 = off)"""
    tasks: str = "future,past,interp"
    """multi-task masking tasks (comma-separated); 'future' alone = future prediction only"""
    temporal: bool = True
    """temporal-aware masking ratio"""
    density: bool = True
    """density-aware token selection"""
    lambda_max: float = 9.0
    """upper bound of lambda ~ U[0, lambda_max]"""
    tau: float = 500.0
    """softmax temperature of density-aware selection"""
    fixed_ratio: float = 0.0
    """observed-token mask ratio when temporal is off"""
    task_schedule: str = "step"
    """choose the task per 'step' (paper) or per 'epoch' (public code)"""
    augment: bool = True
    """rotation / scaling / flip augmentation of trajectories"""
    miss_rate: float = 0.0
    """iid miss-detection on the observed inputs during training (robustness training)"""
    miss_uniform: bool = False
    """draw each clip's miss rate from U[0, miss_rate] instead of using miss_rate itself"""
    miss_mode: str = "iid"
    """how training misses fall: iid (the paper's), track (the env's persistent dropouts; sim data only) or mixed (one of the two per clip)"""
    precision: str = "bf16"
    """bf16 (fp32 master weights) or fp32"""
    eval_every: int = 5_000
    """validate and checkpoint every this many samples"""
    val_limit: int = 0
    """evaluate on an evenly spaced subset of this many val windows (0 = all)"""
    seed: int = 0
    """seed of data order, augmentation and masks"""
    resume: bool = False
    """continue from <out>/last.pt if it exists"""
    init: str = ""
    """initialise model weights (and config) from this checkpoint / safetensors (fine-tuning)"""
    l1_weight: float = -1.0
    """override the config's L1 loss weight (-1 = keep the config's)"""
    out_act: str = ""
    """override the config's training output activation: none | softplus | relu | relu_st ("" = keep the config's)"""
    future_decay: float = -1.0
    """override the config's loss weight decay over future time indices, in [0, 1] (-1 = keep the config's)"""
    visible_weight: float = -1.0
    """override the config's denoising loss weight on the visible tokens, >= 0 (-1 = keep the config's)"""
    threads: int = 2
    """torch intra-op threads per process"""
    max_minutes: float = 0.0
    """stop (with a checkpoint) after this many minutes; 0 = no limit"""
    export: str = ""
    """at the end, write the best weights (fp16 safetensors) to this path too"""


def parse_args(argv: Sequence[str] | None = None) -> Args:
    """argparse from the dataclass: --field-name, bools as --x / --no-x, docstrings as help."""
    return parse_dataclass(Args, argv, __doc__.split("\n")[0])


def lr_at(args: Args, samples: int) -> float:
    """Warm-up + cosine learning rate as a function of samples seen (so resume needs no state)."""
    if samples < args.warmup_samples:
        return args.lr * (samples + 1) / args.warmup_samples
    p = min(1.0, (samples - args.warmup_samples) / max(1, args.total_samples - args.warmup_samples))
    return args.min_lr + 0.5 * (args.lr - args.min_lr) * (1 + math.cos(math.pi * p))


def build_data(args: Args) -> tuple[ClipDataset, ClipDataset]:
    """(train, val) datasets; val never augmented, never the test split."""
    aug = Augment() if args.augment else None
    if args.data == "eth_ucy":
        if args.miss_mode != "iid":
            raise ValueError(f"miss_mode={args.miss_mode!r} needs identities, which the ETH-UCY maps here do not keep; "
                             "use --data sim or --miss-mode iid")
        return (eth_ucy_dataset(args.scene, "train", aug, args.miss_rate, args.seed, args.miss_uniform),
                eth_ucy_dataset(args.scene, "val"))
    if args.data != "sim":
        raise ValueError(f"unknown data {args.data!r}")
    scen = args.sim_scenarios.split(",")
    seqs = {}
    for split, n, seed in (("train", args.sim_sequences, 10_000), ("val", max(12, args.sim_sequences // 20), 900)):
        path = Path(f"{args.sim_cache}_{split}.npz")
        if not path.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
            save_sequences(path, simulated_sequences(scen, n, args.sim_frames, seed))
        seqs[split] = load_sequences(path)
    return (ClipDataset(seqs["train"], aug, args.miss_rate, args.seed, miss_uniform=args.miss_uniform,
                        miss_mode=args.miss_mode),
            ClipDataset(seqs["val"]))


class _LossModule(nn.Module):
    """Makes forward_loss the forward, so DDP can wrap it."""

    def __init__(self, model: CrowdMAC) -> None:
        super().__init__()
        self.model = model

    def forward(self, x_in: torch.Tensor, x_t: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.model.forward_loss(x_in, x_t, mask)


def sample_indices(n: int, seed: int, start: int, count: int) -> list[tuple[int, int]]:
    """(epoch, index) of global samples start..start+count-1 (a fresh permutation per epoch)."""
    out, pos = [], start
    while len(out) < count:
        epoch, k = divmod(pos, n)
        perm = torch.randperm(n, generator=torch.Generator().manual_seed(seed * 100_003 + epoch))
        take = min(count - len(out), n - k)
        out += [(epoch, int(i)) for i in perm[k:k + take]]
        pos += take
    return out


def save_atomic(obj: dict, path: Path) -> None:
    """torch.save to a temp file then os.replace: a kill never leaves a half-written checkpoint."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point (``crowdmac-train``)."""
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    ddp = int(os.environ.get("WORLD_SIZE", "1")) > 1
    if ddp:
        dist.init_process_group("gloo")
    rank, world = (dist.get_rank(), dist.get_world_size()) if ddp else (0, 1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if ddp and rank != 0:
        dist.barrier()  # rank 0 builds any simulated-clip cache first
    train_ds, val_ds = build_data(args)
    if ddp and rank == 0:
        dist.barrier()

    ck = None
    if args.resume and (out / "last.pt").exists():
        ck = torch.load(out / "last.pt", map_location="cpu", weights_only=True)
        cfg = CrowdMACConfig.from_dict(ck["config"])
        master = CrowdMAC(cfg)
        master.load_state_dict(ck["model"])
    elif args.init:
        master = load_checkpoint_model(args.init).train()
        cfg = master.cfg
    else:
        cfg = CONFIGS[args.config]
        torch.manual_seed(args.seed)
        master = CrowdMAC(copy.deepcopy(cfg))
    overrides = {**({"l1_weight": args.l1_weight} if args.l1_weight >= 0 else {}),
                 **({"out_act": args.out_act} if args.out_act else {}),
                 **({"future_decay": args.future_decay} if args.future_decay >= 0 else {}),
                 **({"visible_weight": args.visible_weight} if args.visible_weight >= 0 else {})}
    if overrides and ck is None:  # a resumed run keeps the config it started with
        cfg = dataclasses.replace(cfg, **overrides)  # __post_init__ validates the names
        master.cfg = cfg
    master.train()
    bf16 = args.precision == "bf16"
    work = copy.deepcopy(master).to(torch.bfloat16) if bf16 else master
    net: nn.Module = _LossModule(work)
    if ddp:
        net = nn.parallel.DistributedDataParallel(net)
    opt = torch.optim.AdamW(master.parameters(), lr=args.lr, weight_decay=args.weight_decay,
                            betas=(0.9, 0.95))
    mcfg = MaskingConfig(tasks=tuple(args.tasks.split(",")), temporal=args.temporal,
                         density=args.density, lambda_max=args.lambda_max, tau=args.tau,
                         fixed_ratio=args.fixed_ratio, task_schedule=args.task_schedule)
    masker = MaskGenerator(mcfg, cfg)
    gen = torch.Generator().manual_seed(args.seed * 7919 + rank)
    samples, best = 0, (float("inf"), -1)
    if ck is not None:
        opt.load_state_dict(ck["opt"])
        samples, best = int(ck["samples_seen"]), tuple(ck["best"])
        gen.set_state(ck["gen_states"][rank])
    n_train = len(train_ds)

    log_path = out / "log.csv"
    if rank == 0 and not log_path.exists():
        with open(log_path, "w", newline="") as fh:
            csv.writer(fh).writerow(["samples_seen", "train_loss", "val_ad_js", "val_fd_js",
                                     "val_copy_last_ad", "val_copy_last_fd", "lr", "samples_per_s"])
    val_cl = evaluate_fns({"cl": copy_last}, val_ds, limit=args.val_limit or None)["cl"] if rank == 0 else (0, 0)
    if rank == 0 and (out / "done").exists() and samples >= args.total_samples:
        print("run already complete")
    if rank == 0:
        print(f"config {cfg.to_dict()}\nparams {count_params(master) / 1e6:.2f} M, train windows "
              f"{n_train}, val windows {len(val_ds)}, val copy-last AD/FD {val_cl[0]:.3f}/{val_cl[1]:.3f}",
              flush=True)

    def checkpoint(val: tuple[float, float]) -> None:
        nonlocal best
        states = [None] * world
        if ddp:
            dist.all_gather_object(states, gen.get_state())
        else:
            states = [gen.get_state()]
        if rank != 0:
            return
        if val[0] < best[0]:
            best = (val[0], samples)
        state = {"config": cfg.to_dict(), "args": asdict(args), "model": master.state_dict(),
                 "opt": opt.state_dict(), "samples_seen": samples, "best": list(best),
                 "gen_states": states}
        if best[1] == samples:
            save_atomic(state, out / "best.pt")
            save_weights(master, out / "best.safetensors",
                         extra={"val_ad_js": val[0], "val_fd_js": val[1], "samples_seen": samples,
                                "args": asdict(args)})
        save_atomic(state, out / "last.pt")

    def validate() -> tuple[float, float]:
        fc = CrowdMACForecaster(copy.deepcopy(master), dtype=torch.bfloat16 if bf16 else torch.float32)
        return evaluate_fns({"m": fc.forecast_tensor}, val_ds, limit=args.val_limit or None)["m"]

    from tqdm import tqdm  # noqa: PLC0415

    bar = tqdm(total=args.total_samples, initial=samples, unit="sample", disable=rank != 0,
               mininterval=10, dynamic_ncols=True)
    t0, loss_sum, loss_n, since = time.time(), 0.0, 0, samples
    t_eval = time.time()
    gb = args.batch_size * world
    if samples == 0:  # the starting point is a candidate too (matters when fine-tuning)
        val = validate() if rank == 0 else (0.0, 0.0)
        checkpoint(val)
        if rank == 0:
            with open(log_path, "a", newline="") as fh:
                csv.writer(fh).writerow([0, "", f"{val[0]:.5f}", f"{val[1]:.5f}", f"{val_cl[0]:.5f}",
                                         f"{val_cl[1]:.5f}", f"{lr_at(args, 0):.3e}", ""])
            bar.write(f"samples 0: val AD/FD {val[0]:.4f}/{val[1]:.4f}")
    while samples < args.total_samples:
        idx = sample_indices(n_train, args.seed, samples, gb)[rank * args.batch_size:(rank + 1) * args.batch_size]
        items = []
        for ep, k in idx:
            train_ds.set_epoch(ep)
            items.append(train_ds[k])
        x_in = torch.stack([a for a, _ in items])  # (B, 20, 80, 80)
        x_t = torch.stack([b for _, b in items])
        mask, _ = masker(x_t, gen, epoch=idx[0][0])
        lr = lr_at(args, samples)
        for g in opt.param_groups:
            g["lr"] = lr
        if bf16:
            with torch.no_grad():
                for pw, pm in zip(work.parameters(), master.parameters()):
                    pw.copy_(pm)
        dt = torch.bfloat16 if bf16 else torch.float32
        loss = net(x_in.to(dt), x_t.to(dt), mask)
        loss.backward()
        if bf16:
            for pw, pm in zip(work.parameters(), master.parameters()):
                pm.grad = pw.grad.float()
                pw.grad = None
        if args.grad_clip > 0:
            nn.utils.clip_grad_norm_(master.parameters(), args.grad_clip)
        opt.step()
        opt.zero_grad(set_to_none=True)
        samples += gb
        loss_sum, loss_n = loss_sum + float(loss.detach()), loss_n + 1
        bar.update(gb)
        bar.set_postfix(loss=f"{loss_sum / loss_n:.4f}", best=f"{best[0]:.3f}", refresh=False)
        out_of_time = args.max_minutes > 0 and time.time() - t0 > 60 * args.max_minutes
        if ddp:  # every rank must agree to stop
            flag = torch.tensor([float(out_of_time)])
            dist.all_reduce(flag)
            out_of_time = bool(flag.item() > 0)
        if samples // args.eval_every > (samples - gb) // args.eval_every or samples >= args.total_samples or out_of_time:
            val = validate() if rank == 0 else (0.0, 0.0)
            sps = (samples - since) / max(1e-6, time.time() - t_eval)
            checkpoint(val)
            if rank == 0:
                with open(log_path, "a", newline="") as fh:
                    csv.writer(fh).writerow([samples, f"{loss_sum / max(1, loss_n):.6f}",
                                             f"{val[0]:.5f}", f"{val[1]:.5f}", f"{val_cl[0]:.5f}",
                                             f"{val_cl[1]:.5f}", f"{lr:.3e}", f"{sps:.2f}"])
                bar.write(f"samples {samples}: train loss {loss_sum / max(1, loss_n):.4f}, val AD/FD "
                          f"{val[0]:.4f}/{val[1]:.4f} (copy-last {val_cl[0]:.3f}/{val_cl[1]:.3f}), "
                          f"{sps:.1f} samples/s")
            loss_sum, loss_n, since, t_eval = 0.0, 0, samples, time.time()
            if out_of_time:
                break
    bar.close()
    if rank == 0 and samples >= args.total_samples:
        (out / "done").write_text(f"{samples}\n")
    if rank == 0 and args.export and (out / "best.pt").exists():  # also when stopped by max_minutes
        best_model = load_checkpoint_model(out / "best.pt")
        save_weights(best_model, args.export, extra={"val_ad_js": best[0], "samples_seen": best[1],
                                                      "run": str(out)})
        print(f"exported best (val AD {best[0]:.4f} at {best[1]} samples) to {args.export}")
    if ddp:
        dist.destroy_process_group()


if __name__ == "__main__":
    main()
