"""Where the tokens are: CrowdMAC's fixed position tables and its local attention bias.

Split from ``model.py`` because both are functions of the token grid alone (no parameters), and
the inference fast path caches the bias per mask pattern.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from crowdmac.config import CrowdMACConfig


def sincos_table(n: int, d: int) -> torch.Tensor:
    """VideoMAE's fixed 1-D sinusoid table, (n, d)."""
    pos = torch.arange(n, dtype=torch.float64)[:, None]
    j = torch.arange(d, dtype=torch.float64)[None, :]
    angle = pos / torch.pow(10000.0, 2 * torch.div(j, 2, rounding_mode="floor") / d)
    table = torch.where(j.long() % 2 == 0, torch.sin(angle), torch.cos(angle))
    return table.float()


def position_table(cfg: CrowdMACConfig, d: int) -> torch.Tensor:
    """(L, d) fixed position embedding of the token grid, in (time, row, col) order.

    ``"1d"`` is the paper's table over the flat index. ``"3d"`` concatenates three 1-D tables of
    the time, row and column index (d split into even parts), so two tokens' spatial offset is the
    same feature whatever their time or row; why: the flat index puts a row neighbour 1 apart, a
    column neighbour 10 and a time neighbour 100, which attention must untangle before it can
    learn local motion.
    """
    if cfg.pos_embed == "1d":
        return sincos_table(cfg.num_tokens, d)
    d_s = (d // 3) // 2 * 2
    coords = grid_coords(cfg).long()  # (L, 3)
    parts = [sincos_table(n, dim)[coords[:, axis]]
             for axis, (n, dim) in enumerate(zip(cfg.grid, (d - 2 * d_s, d_s, d_s)))]
    return torch.cat(parts, dim=1)  # (L, d)


def grid_coords(cfg: CrowdMACConfig) -> torch.Tensor:
    """(L, 3) float (time, row, col) index of every token, in token order."""
    t, h, w = cfg.grid
    tt, rr, cc = torch.meshgrid(torch.arange(t), torch.arange(h), torch.arange(w), indexing="ij")
    return torch.stack([tt, rr, cc], dim=-1).reshape(-1, 3).float()


def head_slopes(heads: int) -> torch.Tensor:
    """Per-head distance penalties of ``attn_bias="local"``: 2, 0.5, 0.125, ... and 0 (global) last."""
    s = 2.0 * 0.25 ** torch.arange(heads, dtype=torch.float32)
    s[-1] = 0.0
    return s


def local_bias(cfg: CrowdMACConfig, ids: torch.Tensor, heads: int) -> torch.Tensor:
    """Additive attention bias (B or 1, heads, N, N) = -slope_h x token-grid distance between ids (B, N).

    Why (measured, see the module docstring): with the paper's content-free attention at init, a
    mask token attends almost uniformly to all 500 tokens, so it receives nothing about the
    people near its own place; the residual model then sits at copy-last (it could not fit
    even 16 clips in 300 steps). A fixed ALiBi-style penalty on the (time, row, col) distance,
    strong in the first heads and zero in the last, lets local content through from step 0
    while the last head stays global.
    """
    if ids.shape[0] > 1 and bool((ids == ids[:1]).all()):  # inference: one mask for the batch
        ids = ids[:1]  # -> (1, h, N, N), broadcast by the attention
    coords = grid_coords(cfg).to(ids.device)[ids]  # (B, N, 3)
    dist = torch.cdist(coords, coords)  # (B, N, N)
    return -head_slopes(heads).to(ids.device)[None, :, None, None] * dist[:, None]  # (B, h, N, N)
