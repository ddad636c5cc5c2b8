"""ConvLSTM: the learned spatio-temporal baseline (Shi et al., NeurIPS 2015), on the same clips.

A strided conv encodes each 80x80 map to a 20x20 feature map, a ConvLSTM cell runs over the 8
observed frames and then rolls out 12 future frames feeding back its own predictions, and a
transposed-conv decoder turns the hidden state into a non-negative map (softplus). Inputs and
targets use CrowdMAC's scaling (x100) and loss (MSE), trained on the same data pipeline
(``crowdmac.data``), so the comparison isolates the architecture.

``python -m crowdmac.convlstm --out runs/convlstm_zara1 --data eth_ucy --scene zara1 --total-samples N``
trains (atomic checkpoints, ``--resume``, val selection); ``load_pretrained("eth_ucy/zara1")`` loads
shipped weights (``crowdmac/weights/convlstm_<name>.safetensors``) as a Forecaster.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
SCALE = 100.0  # CrowdMAC's target scaling


@dataclass
class ConvLSTMConfig:
    t_obs: int = 8
    t_pred: int = 12
    img: int = 80
    feat: int = 16  # encoder channels
    hidden: int = 48  # ConvLSTM state channels
    stride: int = 4  # 80 px -> 20 px


class ConvLSTMCell(nn.Module):
    def __init__(self, cin: int, hidden: int) -> None:
        super().__init__()
        self.hidden = hidden
        self.gates = nn.Conv2d(cin + hidden, 4 * hidden, 3, padding=1)

    def forward(self, x, h, c):
        i, f, o, g = self.gates(torch.cat([x, h], 1)).chunk(4, 1)  # each (B, hid, h, w)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        return h, c


class ConvLSTM(nn.Module):
    def __init__(self, cfg: ConvLSTMConfig) -> None:
        super().__init__()
        self.cfg = cfg
        s = cfg.stride
        self.enc = nn.Sequential(nn.Conv2d(1, cfg.feat, s, stride=s), nn.GELU(),
                                 nn.Conv2d(cfg.feat, cfg.feat, 3, padding=1), nn.GELU())
        self.cell = ConvLSTMCell(cfg.feat, cfg.hidden)
        self.dec = nn.Sequential(nn.ConvTranspose2d(cfg.hidden, cfg.feat, s, stride=s), nn.GELU(),
                                 nn.Conv2d(cfg.feat, 1, 3, padding=1))

    def forward(self, past: torch.Tensor) -> torch.Tensor:
        """past (B, t_obs, H, W) in x100 units -> future (B, t_pred, H, W) in x100 units, >= 0."""
        b, t, hh, ww = past.shape
        side = hh // self.cfg.stride
        h = past.new_zeros(b, self.cfg.hidden, side, side)
        c = torch.zeros_like(h)
        for k in range(t):
            h, c = self.cell(self.enc(past[:, k:k + 1]), h, c)
        outs = []
        prev = past[:, -1:]
        for _ in range(self.cfg.t_pred):
            h, c = self.cell(self.enc(prev), h, c)
            prev = prev + self.dec(h)  # predict the change from the previous frame
            prev = F.softplus(prev, beta=5.0)
            outs.append(prev)
        return torch.cat(outs, 1)  # (B, t_pred, H, W)


class ConvLSTMForecaster:
    """Forecaster protocol wrapper: (B, 8, 80, 80) -> (B, 12, 80, 80) float32 density units."""

    def __init__(self, model: ConvLSTM, name: str = "convlstm") -> None:
        self.model = model.eval()
        self.t_obs, self.t_pred, self.name = model.cfg.t_obs, model.cfg.t_pred, name

    @torch.inference_mode()
    def __call__(self, past: np.ndarray) -> np.ndarray:
        from crowdnav_env.forecasters import check_past

        past = check_past(past, self.t_obs)
        x = torch.from_numpy(np.ascontiguousarray(past)) * SCALE
        return (self.model(x) / SCALE).numpy().astype(np.float32)


def save(model: ConvLSTM, path: Path) -> None:
    from safetensors.torch import save_file

    tensors = {k: v.detach().to(torch.float16).contiguous() for k, v in model.state_dict().items()}
    tmp = path.with_suffix(".tmp")
    save_file(tensors, str(tmp), metadata={"config": json.dumps(asdict(model.cfg)), "kind": "convlstm"})
    os.replace(tmp, path)


def load(path: str | Path) -> ConvLSTM:
    from safetensors import safe_open

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"ConvLSTM weights not found: {path}")
    try:
        with safe_open(str(path), "pt") as f:
            meta = f.metadata() or {}
            tensors = {k: f.get_tensor(k).float() for k in f.keys()}
        cfg = ConvLSTMConfig(**json.loads(meta["config"]))
        model = ConvLSTM(cfg)
        model.load_state_dict(tensors)
    except Exception as exc:  # corrupt header, missing config, wrong tensors
        raise ValueError(f"{path}: not valid ConvLSTM weights ({exc})") from exc
    return model


def load_pretrained(name: str) -> ConvLSTMForecaster:
    """Shipped weights: "sim" or "eth_ucy/<scene>"."""
    return ConvLSTMForecaster(load(WEIGHTS_DIR / f"convlstm_{name.replace('/', '_')}.safetensors"),
                              name=f"convlstm/{name}")


def main(argv: Sequence[str] | None = None) -> None:
    from tqdm import tqdm

    from crowdmac.metrics import ad_fd_js
    from crowdmac.train import Args, build_data, sample_indices, save_atomic

    ap = argparse.ArgumentParser(description="Train the ConvLSTM baseline on CrowdMAC's clips.")
    ap.add_argument("--out", default="runs/convlstm")
    ap.add_argument("--data", default="eth_ucy", choices=["eth_ucy", "sim"])
    ap.add_argument("--scene", default="zara1")
    ap.add_argument("--total-samples", type=int, default=50_000)
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--eval-every", type=int, default=5_000)
    ap.add_argument("--val-limit", type=int, default=400, help="evenly spaced val windows (0 = all)")
    ap.add_argument("--hidden", type=int, default=48)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--export", default="", help="write the best weights here at the end")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    torch.set_flush_denormal(True)
    torch.manual_seed(a.seed)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    train_ds, val_ds = build_data(Args(data=a.data, scene=a.scene, seed=a.seed))
    vidx = np.arange(len(val_ds)) if not a.val_limit else np.linspace(0, len(val_ds) - 1, a.val_limit).astype(int)
    model = ConvLSTM(ConvLSTMConfig(hidden=a.hidden))
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=1e-4)
    state = {"samples": 0, "best": math.inf}
    if a.resume and (out / "last.pt").exists():
        ck = torch.load(out / "last.pt", weights_only=True)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        state = ck["state"]
    log = out / "log.csv"
    if not log.exists():
        log.write_text("samples_seen,train_loss,val_ad_js,val_fd_js\n")
    bar = tqdm(total=a.total_samples, initial=state["samples"], unit="sample", desc="convlstm")
    losses = []
    while state["samples"] < a.total_samples:
        picks = sample_indices(len(train_ds), a.seed, state["samples"], a.batch_size)
        batch = []
        for epoch, k in picks:
            train_ds.set_epoch(epoch)
            batch.append(train_ds[k])
        x = torch.stack([b[0] for b in batch]) * SCALE  # (B, 20, H, W)
        y = torch.stack([b[1] for b in batch]) * SCALE
        lr = a.lr * min(1.0, (state["samples"] + 1) / 2000) * 0.5 * (1 + math.cos(math.pi * state["samples"] / a.total_samples))
        for g in opt.param_groups:
            g["lr"] = lr
        loss = F.mse_loss(model(x[:, :8]), y[:, 8:])
        opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        losses.append(loss.item())
        state["samples"] += a.batch_size
        bar.update(a.batch_size)
        if state["samples"] % a.eval_every < a.batch_size or state["samples"] >= a.total_samples:
            model.eval()
            with torch.no_grad():
                vx = torch.stack([val_ds[int(i)][0] for i in vidx])
                vy = torch.stack([val_ds[int(i)][1] for i in vidx])
                pred = torch.cat([model(vx[i:i + 64, :8] * SCALE) / SCALE for i in range(0, len(vx), 64)])
            model.train()
            ad, fd = ad_fd_js(pred, vy[:, 8:])
            with log.open("a") as f:
                f.write(f"{state['samples']},{np.mean(losses):.6f},{ad:.5f},{fd:.5f}\n")
            losses = []
            bar.set_postfix(val_ad=f"{ad:.3f}", best=f"{min(ad, state['best']):.3f}")
            if ad < state["best"]:
                state["best"] = ad
                save(model, out / "best.safetensors")
            save_atomic({"model": model.state_dict(), "opt": opt.state_dict(), "state": state}, out / "last.pt")
    bar.close()
    if a.export:
        Path(a.export).parent.mkdir(parents=True, exist_ok=True)
        save(load(out / "best.safetensors"), Path(a.export))
    print(f"done: best val AD_JS {state['best']:.4f} ({time.strftime('%H:%M')})")


if __name__ == "__main__":
    main()
