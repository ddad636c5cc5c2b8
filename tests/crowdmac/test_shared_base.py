import gc
import pickle

import numpy as np
import pytest
import torch

import crowdmac
from crowdmac.model import CONFIGS, CrowdMAC, CrowdMACConfig
from crowdmac.shared_base import SharedBase


def _maps(b=2, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.random((b, 8, 80, 80)) * 0.02).astype(np.float32)


def _denoising_model() -> CrowdMAC:
    torch.manual_seed(0)
    return CrowdMAC(CrowdMACConfig(**{**CONFIGS["tiny"].to_dict(), "visible_weight": 0.5}))


def test_the_plain_future_is_the_one_the_heads_read():
    """Every variant takes its base future from forecast(x, observed=True): it must be forecast(x)."""
    for dtype in (torch.float32, torch.bfloat16):
        model = _denoising_model().eval().to(dtype)
        with torch.inference_mode():
            for b in (1, 3):
                x = torch.from_numpy(_maps(b, seed=b)).to(dtype)
                assert torch.equal(model.forecast(x), model.forecast(x, observed=True)[0])


def test_shared_base_remembers_only_while_shared_and_evicts_oldest():
    model = _denoising_model()
    base = SharedBase(model, torch.float32, max_bytes=2 * (12 + 8) * 80 * 80 * 4)  # two batch-1 answers
    a = crowdmac.CrowdMACForecaster(model, dtype=torch.float32, base=base)
    past = [_maps(1, seed=s) for s in range(3)]
    alone = [a(p) for p in past]
    assert base.hits == base.misses == 0 and base.bytes == 0  # one user: nothing remembered
    b = crowdmac.CrowdMACForecaster(model, dtype=torch.float32, base=base, mass="last")
    assert base.users == 2
    for p, want in zip(past, alone):
        np.testing.assert_array_equal(a(p), want)
    assert base.misses == 3 and base.remembered == 2 and base.bytes <= base.max_bytes  # the oldest went
    np.testing.assert_array_equal(b(past[2]), crowdmac.CrowdMACForecaster(model, dtype=torch.float32, mass="last")(past[2]))
    assert base.hits == 1
    b(past[0])
    assert base.misses == 4
    out = a(past[0])
    out[:] = 1.0  # a caller's copy: the remembered answer is untouched
    np.testing.assert_array_equal(a(past[0]), alone[0])
    with pytest.raises(ValueError, match="SharedBase"):
        crowdmac.CrowdMACForecaster(_denoising_model(), dtype=torch.float32, base=base)
    copy = pickle.loads(pickle.dumps(b))  # e.g. sent to a subprocess: its own model, nothing shared
    assert copy.base.users == 0 and copy.base.model is copy.model
    np.testing.assert_array_equal(copy(past[1]), b(past[1]))
    del b
    gc.collect()
    assert base.users == 1 and base.remembered == 0  # alone again: nothing kept


def test_shipped_variants_share_one_model_and_give_the_same_forecasts():
    try:
        shared = [crowdmac.load_pretrained("sim", share_base=True, **k) for k in ({}, {"refined": True})]
    except (ValueError, FileNotFoundError) as exc:
        pytest.skip(f"no shipped sim weights or refiner ({exc})")
    base = shared[0].base  # the process's: other live forecasters (the env's named ones) may share it too
    assert shared[0].model is shared[1].model and shared[1].base is base and base.users >= 2
    past = _maps(2, seed=7)
    hits, misses = base.hits, base.misses
    for k, f in zip(({}, {"refined": True}), shared):
        np.testing.assert_array_equal(f(past), crowdmac.load_pretrained("sim", **k)(past))
    assert (base.hits - hits, base.misses - misses) == (1, 1)
    assert crowdmac.load_pretrained("sim").model is not shared[0].model  # without share_base, a model of its own


def test_crowdmac_dtype_environment_variable(monkeypatch):
    # CROWDMAC_DTYPE=fp32 makes a bf16 CPU compute what a CPU without native bf16 computes
    from crowdmac.forecaster import default_dtype

    for value, want in (("fp32", torch.float32), ("BF16", torch.bfloat16), ("float32", torch.float32)):
        monkeypatch.setenv("CROWDMAC_DTYPE", value)
        assert default_dtype() == want
    monkeypatch.setenv("CROWDMAC_DTYPE", "auto")
    by_cpu = default_dtype()
    monkeypatch.delenv("CROWDMAC_DTYPE")
    assert default_dtype() == by_cpu in (torch.float32, torch.bfloat16)
    monkeypatch.setenv("CROWDMAC_DTYPE", "fp16")
    with pytest.raises(ValueError, match="CROWDMAC_DTYPE='fp16': expected fp32, bf16 or auto"):
        default_dtype()
