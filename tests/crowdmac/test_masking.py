"""Masking invariants: counts, uniqueness, monotone gamma, density preference, determinism."""

import math

import pytest
import torch

from crowdmac.masking import (TASKS, MaskGenerator, MaskingConfig, frame_mask, select_tokens,
                              temporal_ratios)
from crowdmac.model import CONFIGS

CFG = CONFIGS["tiny"]


def _clips(b: int = 4, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(b, 20, 80, 80, generator=g) * 0.02


def test_gamma_monotone_and_bounded():
    for lam in (0.0, 0.5, 3.0, 9.0):
        g = temporal_ratios(lam, 5, True)
        assert all(0.0 <= a <= b < 1.0 for a, b in zip(g, g[1:]))
        assert temporal_ratios(lam, 5, False) == g[::-1]
    assert temporal_ratios(9.0, 2, True)[0] == pytest.approx(1 - math.exp(-3.0))


def test_exact_count_per_time_index_and_no_duplicates():
    g = torch.Generator().manual_seed(1)
    mg = MaskGenerator(MaskingConfig(), CFG)
    x = _clips()
    for task in TASKS:
        for _ in range(5):
            state = g.get_state()
            m, _ = mg(x, g, task=task)
            per_t = m.reshape(4, 5, 100).sum(2)  # (B, T')
            assert (per_t == per_t[0]).all(), "same count for every sample"
            # recompute the expected counts from the same lambda draw
            g2 = torch.Generator()
            g2.set_state(state)
            lam = float(torch.rand((), generator=g2, dtype=torch.float64)) * 9.0
            if task == "future":
                exp = [math.floor(r * 100) for r in temporal_ratios(lam, 2, True)] + [100] * 3
            elif task == "past":
                exp = [100, 100] + [math.floor(r * 100) for r in temporal_ratios(lam, 3, False)]
            else:
                exp = [math.floor(r * 100) for r in temporal_ratios(lam, 5, True)]
                if sum(exp) == 0:
                    exp[-1] = 1
            assert per_t[0].tolist() == exp


def test_select_tokens_without_replacement():
    g = torch.Generator().manual_seed(0)
    d = torch.rand(8, 100, generator=g) * 1000
    for k in (0, 1, 37, 99, 100):
        m = select_tokens(d, k, 500.0, True, g)
        assert (m.sum(1) == k).all()  # a bool mask cannot hold duplicates; counts prove k distinct


def test_density_aware_prefers_dense_at_small_tau_uniform_at_large():
    g = torch.Generator().manual_seed(0)
    d = torch.zeros(2000, 100)
    d[:, :10] = 1000.0  # ten dense tokens
    dense_small = select_tokens(d, 10, 50.0, True, g)[:, :10].float().mean()
    dense_large = select_tokens(d, 10, 1e7, True, g)[:, :10].float().mean()
    uniform = select_tokens(d, 10, 50.0, False, g)[:, :10].float().mean()
    assert dense_small > 0.99
    assert abs(dense_large - 0.1) < 0.02 and abs(uniform - 0.1) < 0.02


def test_determinism_from_generator():
    mg = MaskGenerator(MaskingConfig(), CFG)
    x = _clips()
    a, ta = mg(x, torch.Generator().manual_seed(5))
    b, tb = mg(x, torch.Generator().manual_seed(5))
    assert ta == tb and torch.equal(a, b)


def test_ablation_switches():
    x = _clips()
    g = torch.Generator().manual_seed(0)
    m, t = MaskGenerator(MaskingConfig(tasks=("future",), temporal=False, fixed_ratio=0.0), CFG)(x, g)
    assert t == "future" and m.reshape(4, 5, 100).sum(2)[0].tolist() == [0, 0, 100, 100, 100]
    m, _ = MaskGenerator(MaskingConfig(tasks=("future",), temporal=False, fixed_ratio=0.3), CFG)(x, g)
    assert m.reshape(4, 5, 100).sum(2)[0].tolist() == [30, 30, 100, 100, 100]
    m, _ = MaskGenerator(MaskingConfig(tasks=("future",), frame_mask_prob=1.0), CFG)(x, g)
    assert m.reshape(4, 5, 100)[:, 0].all()  # first observed index hidden, last kept visible
    mg = MaskGenerator(MaskingConfig(task_schedule="epoch"), CFG)
    assert [mg.pick_task(g, e) for e in range(3)] == list(TASKS)
    assert frame_mask(CFG, 2, [2, 3, 4]).sum().item() == 600
    with pytest.raises(ValueError):
        MaskGenerator(MaskingConfig(tasks=("nope",)), CFG)
