"""Jensen-Shannon metrics for density forecasts, exactly as the public CrowdMAC code computes them.

DESIGN §7: each 80x80 map x is normalised as x' = clamp((x+eps)/(sum(x+eps)+eps), eps, 1-eps),
eps = 1e-10; KL(a, b) = sum a' (log a' - log(b' + eps)). The public code's JS builds the mixture
m = (p + q) / 2 from the *un-normalised* maps (a quirk: the mixture then leans toward the heavier
map, so a forecast with the wrong total mass is punished). That quirk is the default so numbers
compare with the paper; ``textbook=True`` builds m from the normalised maps instead.

Note the normalisation does not clamp negative inputs before dividing: a map with near-zero or
negative mass produces huge/negative normalised values, and JS can exceed ln 2. Forecasters should
therefore emit non-negative maps with the right total mass.
"""

from __future__ import annotations

import numpy as np
import torch

EPS = 1e-10


def _normalise(x: torch.Tensor) -> torch.Tensor:
    """(..., H, W) -> same shape, each map normalised and clamped as in the public code."""
    x = x + EPS
    s = x.sum(dim=(-2, -1), keepdim=True) + EPS
    return torch.clamp(x / s, EPS, 1.0 - EPS)


def _kl(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """KL(a || b) per map, both already-prepared inputs of shape (..., H, W) -> (...)."""
    a_n = _normalise(a)
    b_n = _normalise(b)
    return (a_n * (torch.log(a_n) - torch.log(b_n + EPS))).sum(dim=(-2, -1))


def js_divergence(pred: torch.Tensor | np.ndarray, target: torch.Tensor | np.ndarray,
                  textbook: bool = False) -> torch.Tensor:
    """Per-map JS divergence, (..., H, W) x (..., H, W) -> (...), float64.

    Args:
        pred, target: density maps (density units, any scale; the metric normalises).
        textbook: if True the mixture is built from normalised maps (true JS, <= ln 2).
    """
    p = torch.as_tensor(pred, dtype=torch.float64)
    q = torch.as_tensor(target, dtype=torch.float64)
    if p.shape != q.shape:
        raise ValueError(f"js_divergence: shape mismatch {tuple(p.shape)} vs {tuple(q.shape)}")
    if textbook:
        p = _normalise(p)
        q = _normalise(q)
    m = 0.5 * (p + q)
    return 0.5 * (_kl(p, m) + _kl(q, m))


def ad_fd_js(pred: torch.Tensor | np.ndarray, target: torch.Tensor | np.ndarray,
             textbook: bool = False) -> tuple[float, float]:
    """AD_JS and FD_JS of a batch of forecasts.

    Args:
        pred, target: (B, T_pred, H, W).
    Returns:
        (AD_JS = mean over all window x future-frame pairs, FD_JS = mean over windows of the last
        frame).
    """
    js = js_divergence(pred, target, textbook)  # (B, T)
    if js.ndim != 2:
        raise ValueError(f"ad_fd_js expects (B, T, H, W) inputs, got {tuple(js.shape)} + (H, W)")
    return float(js.mean()), float(js[:, -1].mean())


class JSAccumulator:
    """Streams AD/FD_JS over many batches without keeping every forecast in memory."""

    def __init__(self, textbook: bool = False) -> None:
        self.textbook = textbook
        self.sum_all = 0.0
        self.n_all = 0
        self.sum_last = 0.0
        self.n_last = 0

    def update(self, pred: torch.Tensor | np.ndarray, target: torch.Tensor | np.ndarray) -> None:
        """Add a batch (B, T, H, W)."""
        js = js_divergence(pred, target, self.textbook)  # (B, T)
        self.sum_all += float(js.sum())
        self.n_all += js.numel()
        self.sum_last += float(js[:, -1].sum())
        self.n_last += js.shape[0]

    def result(self) -> tuple[float, float]:
        """(AD_JS, FD_JS); NaN when empty."""
        if self.n_all == 0:
            return float("nan"), float("nan")
        return self.sum_all / self.n_all, self.sum_last / self.n_last
