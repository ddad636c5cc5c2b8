"""CrowdMAC's masks: temporal-aware ratio, density-aware selection (together TDM), frame masking
and the three tasks of multi-task masking. Every random draw comes from a passed torch.Generator,
so a resumed run reproduces its masks.

Conventions (following the public code, ``masking_generator.py``):
* A mask is (B, 500) bool over tokens in (time, row, col) order, True = masked (hidden from the
  encoder, predicted by the decoder, scored by the loss).
* Temporal-aware ratio for the i-th token time index (i = 0..n-1) of the region being thinned:
  gamma = 1 - exp(-lambda * (i + 1) / (n + 1)), lambda ~ U[0, lambda_max]; increasing toward the
  future for future prediction (recent observations are hidden more often, as missed detections
  compound), mirrored (decreasing) for past prediction. ``floor(gamma * N_s)`` tokens per index.
* Density-aware selection: per time index, tokens are drawn without replacement with probability
  softmax(d / tau), d = the token's summed density. d is measured on the x100 maps the model
  regresses (``density_scale``), because on raw maps (a few people per token) tau = 500 would make
  the softmax uniform whatever the crowd.
* One lambda (hence one masked count) per batch, so a batch has one visible-token count.
* Tasks: "future" (all future tokens + TDM on the past), "past" (all past tokens + mirrored TDM on
  the future), "interp" (TDM over all time indices). The paper picks the task per step; the public
  code per epoch (``task_schedule``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from crowdmac.model import CrowdMACConfig, patchify

TASKS = ("future", "past", "interp")


@dataclass
class MaskingConfig:
    """Switches for the masking ablations (defaults = the paper's TDM + multi-task)."""

    tasks: tuple[str, ...] = TASKS
    """tasks to sample from; ("future",) = future prediction only (the fine-tuning / ablation setting)"""
    temporal: bool = True
    """temporal-aware ratio gamma(t); if False every thinned time index uses ``fixed_ratio``"""
    density: bool = True
    """density-aware token selection; if False tokens are chosen uniformly"""
    lambda_max: float = 9.0
    tau: float = 500.0
    fixed_ratio: float = 0.0
    """ratio used when ``temporal`` is False (0 = observed tokens never masked)"""
    frame_mask_prob: float = 0.0
    """probability per observed time index of hiding it entirely (frame masking)"""
    density_scale: float = 100.0
    task_schedule: str = "step"
    """"step" (paper) or "epoch" (public code: epoch mod number of tasks)"""


def temporal_ratios(lam: float, n: int, increasing: bool = True) -> list[float]:
    """gamma for n time indices: 1 - exp(-lam (i+1)/(n+1)), reversed when not increasing."""
    g = [1.0 - math.exp(-lam * (i + 1) / (n + 1)) for i in range(n)]
    return g if increasing else g[::-1]


def select_tokens(density: torch.Tensor, k: int, tau: float, density_aware: bool,
                  gen: torch.Generator) -> torch.Tensor:
    """Pick k of N_s tokens per row without replacement.

    Args:
        density: (B, N_s) summed density per token.
        k: how many to pick per row.
    Returns:
        (B, N_s) bool, exactly k True per row.
    """
    b, n = density.shape
    out = torch.zeros(b, n, dtype=torch.bool)
    if k <= 0:
        return out
    if k >= n:
        return ~out
    if density_aware:
        probs = torch.softmax(density.double() / tau, dim=1)  # (B, N_s)
    else:
        probs = torch.ones(b, n, dtype=torch.float64)
    idx = torch.multinomial(probs, k, replacement=False, generator=gen)  # (B, k)
    out.scatter_(1, idx, True)
    return out


class MaskGenerator:
    """Draws training masks for a batch of clips."""

    def __init__(self, cfg: MaskingConfig, model_cfg: CrowdMACConfig) -> None:
        for t in cfg.tasks:
            if t not in TASKS:
                raise ValueError(f"unknown masking task {t!r}; choose from {TASKS}")
        if not cfg.tasks:
            raise ValueError("MaskingConfig.tasks is empty")
        self.cfg, self.mcfg = cfg, model_cfg

    def token_density(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 20, 80, 80) maps -> (B, T', H'W') summed density per token (x density_scale)."""
        t, h, w = self.mcfg.grid
        return patchify(x.float(), self.mcfg).sum(-1).reshape(x.shape[0], t, h * w) * \
            self.cfg.density_scale

    def pick_task(self, gen: torch.Generator, epoch: int = 0) -> str:
        """The task of this step (or of this epoch, with ``task_schedule="epoch"``)."""
        tasks = self.cfg.tasks
        if self.cfg.task_schedule == "epoch":
            return tasks[epoch % len(tasks)]
        return tasks[int(torch.randint(len(tasks), (1,), generator=gen))]

    def _thin(self, dens: torch.Tensor, ratios: list[float], gen: torch.Generator) -> torch.Tensor:
        """TDM over a region: dens (B, n, N_s), ratios length n -> (B, n, N_s) bool."""
        n_s = dens.shape[2]
        slabs = [select_tokens(dens[:, i], int(math.floor(r * n_s)), self.cfg.tau,
                               self.cfg.density, gen) for i, r in enumerate(ratios)]
        return torch.stack(slabs, dim=1)

    def _ratios(self, lam: float, n: int, increasing: bool) -> list[float]:
        if self.cfg.temporal:
            return temporal_ratios(lam, n, increasing)
        return [self.cfg.fixed_ratio] * n

    def __call__(self, x: torch.Tensor, gen: torch.Generator, task: str | None = None,
                 epoch: int = 0) -> tuple[torch.Tensor, str]:
        """x (B, 20, 80, 80) clean clips -> (mask (B, 500) bool, task name)."""
        task = task or self.pick_task(gen, epoch)
        b = x.shape[0]
        n_t, n_s, n_o = self.mcfg.grid[0], self.mcfg.tokens_per_time, self.mcfg.obs_time_tokens
        dens = self.token_density(x)  # (B, T', N_s)
        lam = float(torch.rand((), generator=gen, dtype=torch.float64)) * self.cfg.lambda_max
        mask = torch.zeros(b, n_t, n_s, dtype=torch.bool)
        if task == "future":
            mask[:, n_o:] = True
            mask[:, :n_o] = self._thin(dens[:, :n_o], self._ratios(lam, n_o, True), gen)
            if self.cfg.frame_mask_prob > 0:
                hide = torch.rand(n_o, generator=gen) < self.cfg.frame_mask_prob
                if bool(hide.all()):  # keep at least one observed index visible
                    hide[-1] = False
                mask[:, :n_o][:, hide] = True
        elif task == "past":
            mask[:, :n_o] = True
            mask[:, n_o:] = self._thin(dens[:, n_o:], self._ratios(lam, n_t - n_o, False), gen)
        else:  # interp
            mask[:] = self._thin(dens, self._ratios(lam, n_t, True), gen)
            if not bool(mask.any()):  # lambda ~ 0: hide one token so the loss is defined
                mask[:, -1, 0] = True
        mask = mask.reshape(b, n_t * n_s)
        if bool(mask.all()):
            mask[:, 0] = False
        return mask, task


def frame_mask(model_cfg: CrowdMACConfig, batch: int, hidden_time_indices: list[int]) -> torch.Tensor:
    """(B, 500) mask hiding whole token time indices (e.g. the future, or dropped frames)."""
    n_s = model_cfg.tokens_per_time
    m = torch.zeros(batch, model_cfg.grid[0], n_s, dtype=torch.bool)
    m[:, hidden_time_indices] = True
    return m.reshape(batch, -1)
