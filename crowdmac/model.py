"""CrowdMAC: a space-time masked autoencoder over crowd density maps (Fujii et al., WACV 2025).

The paper's method (DESIGN §6): 20 maps of 80x80 (8 observed + 12 future) are cut into 4x8x8
space-time cubes -> 5x10x10 = 500 tokens in (time, row, col) order, each of 256 values; a fixed
sine-cosine position table (VideoMAE's 1-D table over the flattened token index); an asymmetric MAE
whose encoder sees visible tokens only and whose decoder fills in mask tokens; a linear head to 256
values per token; MSE on masked tokens only, target = raw map x 100, input = raw map, predictions
divided by 100 at test time. Inference masks all 300 future tokens, one deterministic pass.

As in VideoMAE's public code the decoder gets [visible tokens, mask tokens] (each with its position
embedding) and the head runs on the mask tokens only; attention is permutation invariant, so this
equals scattering them back into place, at less cost.

The deviations from the paper are switches of ``CrowdMACConfig`` (``crowdmac/config.py``, where each
one's reason and measurement are given); all are off in the ``paper`` config.
"""

from __future__ import annotations

from dataclasses import replace

import torch
import torch.nn as nn
import torch.nn.functional as F

from crowdmac.config import ATTN_BIASES, CONFIGS, OUT_ACTS, POS_EMBEDS, CrowdMACConfig  # noqa: F401
from crowdmac.positions import grid_coords, head_slopes, local_bias, position_table, sincos_table  # noqa: F401


def patchify(x: torch.Tensor, cfg: CrowdMACConfig) -> torch.Tensor:
    """(B, T, H, W) maps -> (B, L, tubelet*patch*patch) tokens in (time, row, col) order."""
    b = x.shape[0]
    t, h, w = cfg.grid
    x = x.reshape(b, t, cfg.tubelet, h, cfg.patch, w, cfg.patch)
    return x.permute(0, 1, 3, 5, 2, 4, 6).reshape(b, t * h * w, cfg.patch_dim)


def unpatchify(tokens: torch.Tensor, cfg: CrowdMACConfig) -> torch.Tensor:
    """Inverse of :func:`patchify`: (B, L, P) -> (B, T, H, W)."""
    b = tokens.shape[0]
    t, h, w = cfg.grid
    x = tokens.reshape(b, t, h, w, cfg.tubelet, cfg.patch, cfg.patch)
    return x.permute(0, 1, 4, 2, 5, 3, 6).reshape(b, cfg.frames, cfg.img, cfg.img)


class Block(nn.Module):
    """Pre-norm transformer block using fused scaled-dot-product attention."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float) -> None:
        super().__init__()
        self.heads = heads
        self.norm1 = nn.LayerNorm(dim)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.norm2 = nn.LayerNorm(dim)
        hidden = int(dim * mlp_ratio)
        self.fc1 = nn.Linear(dim, hidden)
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor, bias: torch.Tensor | None = None) -> torch.Tensor:
        b, n, d = x.shape  # (B, N, D); bias (B, h, N, N) added to the attention logits, or None
        qkv = self.qkv(self.norm1(x)).reshape(b, n, 3, self.heads, d // self.heads)
        q, k, v = qkv.permute(2, 0, 3, 1, 4).unbind(0)  # each (B, h, N, d_h)
        a = F.scaled_dot_product_attention(q, k, v, attn_mask=None if bias is None else bias.to(q.dtype))
        x = x + self.proj(a.transpose(1, 2).reshape(b, n, d))
        return x + self.fc2(F.gelu(self.fc1(self.norm2(x))))


def split_ids(mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, L) bool mask (True = masked, same count per row) -> (visible ids, masked ids), sorted."""
    ids = torch.argsort(mask.to(torch.int8), dim=1, stable=True)  # visible first, then masked
    n_vis = int((~mask[0]).sum())
    if not bool(((~mask).sum(1) == n_vis).all()):
        raise ValueError("every sample of a batch must have the same number of masked tokens")
    return ids[:, :n_vis], ids[:, n_vis:]


def _gather(x: torch.Tensor, ids: torch.Tensor) -> torch.Tensor:
    """x (B, L, D), ids (B, K) -> (B, K, D)."""
    return torch.gather(x, 1, ids[..., None].expand(-1, -1, x.shape[-1]))


class CrowdMAC(nn.Module):
    """The masked autoencoder. Inputs are raw density maps (B, 20, 80, 80)."""

    def __init__(self, cfg: CrowdMACConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.embed = nn.Linear(cfg.patch_dim, cfg.enc_dim)  # == Conv3d with stride = kernel
        self.register_buffer("pos_enc", position_table(cfg, cfg.enc_dim), persistent=False)
        self.register_buffer("pos_dec", position_table(cfg, cfg.dec_dim), persistent=False)
        self.enc_blocks = nn.ModuleList(Block(cfg.enc_dim, cfg.enc_heads, cfg.mlp_ratio)
                                        for _ in range(cfg.enc_depth))
        self.enc_norm = nn.LayerNorm(cfg.enc_dim)
        self.enc_to_dec = nn.Linear(cfg.enc_dim, cfg.dec_dim, bias=False)
        self.mask_token = nn.Parameter(torch.zeros(1, 1, cfg.dec_dim))
        self.dec_blocks = nn.ModuleList(Block(cfg.dec_dim, cfg.dec_heads, cfg.mlp_ratio)
                                        for _ in range(cfg.dec_depth))
        self.dec_norm = nn.LayerNorm(cfg.dec_dim)
        self.head = nn.Linear(cfg.dec_dim, cfg.patch_dim)
        self.apply(self._init)
        nn.init.trunc_normal_(self.mask_token, std=0.02)

    @staticmethod
    def _init(m: nn.Module) -> None:
        if isinstance(m, nn.Linear):
            nn.init.xavier_uniform_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.LayerNorm):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)

    def forward_encoder(self, x: torch.Tensor, vis_ids: torch.Tensor) -> torch.Tensor:
        """x (B, 20, 80, 80) raw maps, vis_ids (B, Nv) -> latent (B, Nv, enc_dim)."""
        tok = self.embed((patchify(x, self.cfg) * self.cfg.input_scale).to(self.embed.weight.dtype))  # (B, L, D)
        tok = tok + self.pos_enc.to(tok.dtype)
        h = _gather(tok, vis_ids)  # (B, Nv, D)
        bias = None
        if self.cfg.attn_bias == "local":  # built once per forward, shared by the blocks
            bias = local_bias(self.cfg, vis_ids, self.cfg.enc_heads)
        for blk in self.enc_blocks:
            h = blk(h, bias)
        return self.enc_norm(h)

    def forward_decoder(self, latent: torch.Tensor, vis_ids: torch.Tensor, mask_ids: torch.Tensor,
                        baseline: torch.Tensor | None = None, bias: torch.Tensor | None = None,
                        visible: bool = False) -> torch.Tensor:
        """latent (B, Nv, enc_dim) -> predictions for the masked tokens (B, Nm, 256) [or all, see
        ``visible``], scaled x100.

        ``baseline`` (B, Nm, 256) is added before the output activation (``residual`` configs).
        ``bias``: a precomputed attention bias for these ids (``forecast`` caches it), else built here.
        ``visible``: also decode the visible tokens (their denoised content, see ``visible_weight``):
        the output is then (B, Nv + Nm, 256), visible first, and ``baseline`` must cover both."""
        b = latent.shape[0]
        vis = self.enc_to_dec(latent)  # (B, Nv, Dd)
        pos = self.pos_dec.to(vis.dtype).expand(b, -1, -1)  # (B, L, Dd)
        vis = vis + _gather(pos, vis_ids)
        msk = self.mask_token.to(vis.dtype) + _gather(pos, mask_ids)  # (B, Nm, Dd)
        h = torch.cat([vis, msk], dim=1)  # (B, L, Dd)
        if bias is None and self.cfg.attn_bias == "local":
            bias = local_bias(self.cfg, torch.cat([vis_ids, mask_ids], dim=1), self.cfg.dec_heads)
        for blk in self.dec_blocks:
            h = blk(h, bias)
        out = self.head(self.dec_norm(h if visible else h[:, vis.shape[1]:]))  # (B, [Nv +] Nm, 256)
        if baseline is not None:
            out = out + baseline.to(out.dtype)
        if self.cfg.out_act == "softplus":
            out = F.softplus(out)
        elif self.cfg.out_act == "relu":
            out = F.relu(out)
        elif self.cfg.out_act == "relu_st":  # ReLU forward, identity backward (straight-through)
            out = out + (F.relu(out) - out).detach()
        return out  # "none"; CrowdMACConfig rejects any other name

    def baseline(self, x: torch.Tensor, mask: torch.Tensor, mask_ids: torch.Tensor) -> torch.Tensor:
        """Nearest-visible copy baseline for the masked tokens (B, Nm, 256), x target_scale."""
        cfg = self.cfg
        b, (t_tok, _, _), n_hw = x.shape[0], cfg.grid, cfg.tokens_per_time
        p2 = cfg.patch * cfg.patch
        tok = patchify(x, cfg).reshape(b, t_tok, n_hw, cfg.tubelet, p2)  # (B, T', HW, 4, 64)
        vis = (~mask).reshape(b, t_tok, n_hw, 1)  # (B, T', HW, 1)
        fill, have = torch.zeros_like(tok[:, 0, :, 0]), torch.zeros_like(vis[:, 0])  # (B, HW, 64)
        earlier = []  # per time index: last frame of the latest visible earlier token (or 0)
        for k in range(t_tok):
            earlier.append((fill, have))
            fill, have = torch.where(vis[:, k], tok[:, k, :, -1], fill), have | vis[:, k]
        fill = torch.zeros_like(fill)
        per_time = [fill] * t_tok  # zeros where neither an earlier nor a later token is visible
        for k in reversed(range(t_tok)):  # fill = first frame of the earliest visible later token
            per_time[k] = torch.where(earlier[k][1], earlier[k][0], fill)
            fill = torch.where(vis[:, k], tok[:, k, :, 0], fill)
        base = torch.stack(per_time, dim=1)  # (B, T', HW, 64)
        base = base[:, :, :, None].expand(-1, -1, -1, cfg.tubelet, -1)  # (B, T', HW, 4, 64)
        base = base.reshape(b, cfg.num_tokens, cfg.patch_dim) * cfg.target_scale
        return _gather(base, mask_ids)  # (B, Nm, 256)

    def forward(self, x: torch.Tensor, mask: torch.Tensor,
                visible: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """x (B, 20, 80, 80), mask (B, 500) bool -> (pred (B, Nm, 256), masked ids (B, Nm)) [or all].

        ``visible``: predictions and ids cover the visible tokens too, visible first (B, L, .)."""
        vis_ids, mask_ids = split_ids(mask)
        base = self.baseline(x, mask, mask_ids) if self.cfg.residual else None
        if visible and base is not None:  # a visible token's baseline is its own (observed) content
            base = torch.cat([_gather(patchify(x, self.cfg), vis_ids) * self.cfg.target_scale, base], dim=1)
        latent = self.forward_encoder(x, vis_ids)  # (B, Nv, D)
        ids = torch.cat([vis_ids, mask_ids], dim=1) if visible else mask_ids
        return self.forward_decoder(latent, vis_ids, mask_ids, base, visible=visible), ids

    def forward_loss(self, x_in: torch.Tensor, x_target: torch.Tensor,
                     mask: torch.Tensor) -> torch.Tensor:
        """MSE on masked tokens only; target = raw target maps x target_scale.

        ``x_in`` is what the model sees (possibly with missed detections), ``x_target`` the clean
        maps; both (B, 20, 80, 80). With ``visible_weight`` > 0 the decoded visible tokens are also
        pulled towards the clean maps (denoising: a missed person is absent from the input token
        but present in its target), which is what ``complete()`` then reads out.
        """
        w_vis = self.cfg.visible_weight
        pred, mask_ids = self(x_in, mask, visible=w_vis > 0)  # (B, [Nv +] Nm, 256)
        target = _gather(patchify(x_target, self.cfg), mask_ids) * self.cfg.target_scale
        vis_loss = None
        if w_vis > 0:
            n_vis = int((~mask[0]).sum())
            vis_loss = F.mse_loss(pred[:, :n_vis].float(), target[:, :n_vis].float())
            pred, target, mask_ids = pred[:, n_vis:], target[:, n_vis:], mask_ids[:, n_vis:]
        if self.cfg.future_decay < 1.0:  # weighted mean over masked tokens; observed times weigh 1
            k = (mask_ids // self.cfg.tokens_per_time - self.cfg.obs_time_tokens).clamp_min(0)  # (B, Nm)
            w = (self.cfg.future_decay ** k.float())[..., None]  # (B, Nm, 1); 0**0 = 1
            err = (pred.float() - target.float()) ** 2
            loss = (err * w).sum() / (w.sum() * err.shape[-1])
        else:
            loss = F.mse_loss(pred.float(), target.float())
        if self.cfg.l1_weight > 0:
            loss = loss + self.cfg.l1_weight * F.l1_loss(pred.float(), target.float())
        if vis_loss is not None:
            loss = loss + w_vis * vis_loss
        return loss

    @torch.no_grad()
    def reconstruct(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Fill masked tokens with predictions (density units, clamped >= 0): (B, 20, 80, 80)."""
        pred, mask_ids = self(x, mask)
        pred = torch.clamp(pred.float() / self.cfg.target_scale, min=0.0)
        tok = patchify(x.float(), self.cfg).clone()
        tok.scatter_(1, mask_ids[..., None].expand(-1, -1, tok.shape[-1]), pred)
        return unpatchify(tok, self.cfg)


    @torch.no_grad()
    def forecast(self, past: torch.Tensor,
                 observed: bool = False) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """Inference fast path: raw past maps (B, t_obs, H, W) -> future (B, frames - t_obs, H, W), >= 0.

        ``observed``: return (future, decoded observed maps (B, t_obs, H, W)), the latter being the
        denoised past of a ``visible_weight`` > 0 model.

        Equals ``reconstruct(x, future_mask(cfg, B))[:, t_obs:]`` (tested) at less cost: under the
        inference mask the visible tokens are exactly the observed ones, in order, so nothing is
        gathered into the encoder, only the observed frames are cut into tokens, the copy-last
        baseline is the last observed frame of each patch, and the two attention biases are built
        once per dtype (the decoder is ``forward_decoder`` itself).
        """
        cfg = self.cfg
        b, n_vis, p2 = past.shape[0], cfg.obs_time_tokens * cfg.tokens_per_time, cfg.patch * cfg.patch
        dtype = self.embed.weight.dtype
        tok = patchify(past, replace(cfg, frames=cfg.t_obs))  # (B, Nv, 256)
        h = self.embed((tok * cfg.input_scale).to(dtype)) + self.pos_enc[:n_vis].to(dtype)  # (B, Nv, D)
        enc_bias, dec_bias = self._inference_biases(dtype, past.device)
        for blk in self.enc_blocks:
            h = blk(h, enc_bias)
        ids = torch.arange(cfg.num_tokens, device=past.device).expand(b, -1)  # visible first, in order
        base = None
        if cfg.residual:  # copy-last: the last observed frame of each patch, over every future frame
            last = tok.reshape(b, cfg.obs_time_tokens, cfg.tokens_per_time, cfg.tubelet, p2)[:, -1, :, -1]
            n_fut_t = cfg.grid[0] - cfg.obs_time_tokens
            base = last[:, None, :, None].expand(-1, n_fut_t, -1, cfg.tubelet, -1)  # (B, T'f, HW, 4, 64)
            base = base.reshape(b, -1, cfg.patch_dim) * cfg.target_scale  # (B, Nm, 256)
            if observed:
                base = torch.cat([tok * cfg.target_scale, base], dim=1)  # (B, L, 256)
        out = self.forward_decoder(self.enc_norm(h), ids[:, :n_vis], ids[:, n_vis:], base, dec_bias,
                                   visible=observed)
        out = torch.clamp(out.float() / cfg.target_scale, min=0.0)  # (B, [Nv +] Nm, 256), as reconstruct()
        future = unpatchify(out[:, -(cfg.num_tokens - n_vis):], replace(cfg, frames=cfg.frames - cfg.t_obs))
        if not observed:
            return future
        return future, unpatchify(out[:, :n_vis], replace(cfg, frames=cfg.t_obs))

    def _inference_biases(self, dtype: torch.dtype, device: torch.device):
        """(encoder, decoder) attention biases of the inference mask, cached per (dtype, device)."""
        if self.cfg.attn_bias == "none":
            return None, None
        key = (dtype, device)
        cache = self.__dict__.setdefault("_bias_cache", {})
        if key not in cache:
            n_vis = self.cfg.obs_time_tokens * self.cfg.tokens_per_time
            ids = torch.arange(self.cfg.num_tokens, device=device)[None]  # visible first, in order
            cache[key] = (local_bias(self.cfg, ids[:, :n_vis], self.cfg.enc_heads).to(dtype),
                          local_bias(self.cfg, ids, self.cfg.dec_heads).to(dtype))
        return cache[key]


def future_mask(cfg: CrowdMACConfig, batch: int, device: torch.device | None = None) -> torch.Tensor:
    """(B, 500) inference mask: every future token masked, every observed token visible."""
    m = torch.zeros(batch, cfg.num_tokens, dtype=torch.bool, device=device)
    m[:, cfg.obs_time_tokens * cfg.tokens_per_time:] = True
    return m


def count_params(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def forecast_flops(cfg: CrowdMACConfig) -> float:
    """Approximate matmul FLOPs of one forecast (why: to report achieved FLOP/s vs a matmul)."""
    n_vis = cfg.obs_time_tokens * cfg.tokens_per_time
    n_all = cfg.num_tokens
    n_m = n_all - n_vis

    def block(n: int, d: int) -> float:
        return 2 * n * d * d * (4 + 2 * cfg.mlp_ratio) + 4 * n * n * d

    return (2 * n_all * cfg.patch_dim * cfg.enc_dim + cfg.enc_depth * block(n_vis, cfg.enc_dim)
            + 2 * n_vis * cfg.enc_dim * cfg.dec_dim + cfg.dec_depth * block(n_all, cfg.dec_dim)
            + 2 * n_m * cfg.dec_dim * cfg.patch_dim)


__all__ = ["CONFIGS", "CrowdMAC", "CrowdMACConfig", "count_params", "forecast_flops",
           "future_mask", "patchify", "unpatchify", "split_ids"]
