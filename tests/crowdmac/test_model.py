"""Model shapes, loss on masked tokens only, residual baseline, weights I/O, input validation."""

import numpy as np
import pytest
import torch

import crowdmac
from crowdmac.forecaster import CrowdMACForecaster, load_weights, save_weights
from crowdmac.model import (CONFIGS, CrowdMAC, CrowdMACConfig, future_mask, local_bias, patchify, position_table,
                           unpatchify)


def _model(name: str = "tiny", **kw) -> CrowdMAC:
    torch.manual_seed(0)
    cfg = CrowdMACConfig(**{**CONFIGS[name].to_dict(), **kw})
    return CrowdMAC(cfg)


def test_patchify_roundtrip_and_order():
    cfg = CONFIGS["tiny"]
    x = torch.rand(2, 20, 80, 80)
    tok = patchify(x, cfg)  # (B, 500, 256)
    assert tok.shape == (2, 500, 256)
    assert torch.equal(unpatchify(tok, cfg), x)
    # token 0 = frames 0-3, rows 0-7, cols 0-7; token 1 = next column; token 100 = next time slab
    assert torch.equal(tok[0, 1].reshape(4, 8, 8), x[0, :4, :8, 8:16])
    assert torch.equal(tok[0, 10].reshape(4, 8, 8), x[0, :4, 8:16, :8])
    assert torch.equal(tok[0, 100].reshape(4, 8, 8), x[0, 4:8, :8, :8])


def test_shapes():
    m = _model()
    x = torch.rand(3, 20, 80, 80)
    mask = future_mask(m.cfg, 3)
    pred, ids = m(x, mask)
    assert pred.shape == (3, 300, 256) and ids.shape == (3, 300)
    assert m.reconstruct(x, mask).shape == (3, 20, 80, 80)
    fc = CrowdMACForecaster(m, dtype=torch.float32)
    past = np.random.rand(2, 8, 80, 80).astype(np.float32) * 0.01
    out = fc(past)
    assert out.shape == (2, 12, 80, 80) and out.dtype == np.float32 and (out >= 0).all()
    done, raw = fc.complete(past), fc.complete(past, keep_observed=False)
    assert done.shape == raw.shape == (2, 8, 80, 80)
    np.testing.assert_array_equal(done, np.maximum(raw, past))  # imputation only adds density
    assert fc.t_obs == 8 and fc.t_pred == 12


@pytest.mark.parametrize("kw", [{}, {"residual": True, "attn_bias": "local", "out_act": "relu_st"}])
def test_visible_weight_adds_a_denoising_loss_on_the_visible_tokens(kw):
    from crowdmac.model import _gather, split_ids

    x_in, x_clean = torch.rand(2, 20, 80, 80) * 0.01, torch.rand(2, 20, 80, 80) * 0.01
    mask = future_mask(CONFIGS["tiny"], 2)
    plain, denoise = _model("tiny", **kw).eval(), _model("tiny", visible_weight=0.5, **kw).eval()
    vis_ids, _ = split_ids(mask)
    with torch.no_grad():
        pred_all, ids = denoise(x_in, mask, visible=True)  # visible first, then masked
        assert torch.equal(ids[:, :vis_ids.shape[1]], vis_ids)
        target = _gather(patchify(x_clean, denoise.cfg), ids) * denoise.cfg.target_scale
        n_vis = vis_ids.shape[1]
        want_vis = torch.nn.functional.mse_loss(pred_all[:, :n_vis], target[:, :n_vis])
        want = plain.forward_loss(x_in, x_clean, mask) + 0.5 * want_vis
        assert torch.allclose(denoise.forward_loss(x_in, x_clean, mask), want, rtol=1e-5)
        # the masked predictions do not depend on whether the visible ones are decoded too
        assert torch.allclose(pred_all[:, n_vis:], plain(x_in, mask)[0], atol=1e-6)
        # forecast(observed=True): same future, and the decoded observed maps
        fut, seen = denoise.forecast(x_in[:, :8], observed=True)
        assert torch.allclose(fut, denoise.forecast(x_in[:, :8]), atol=1e-6)
        want_seen = unpatchify(torch.clamp(pred_all[:, :n_vis] / 100, min=0), CrowdMACConfig(frames=8))
        assert seen.shape == (2, 8, 80, 80) and torch.allclose(seen, want_seen, atol=1e-6)
    fc = CrowdMACForecaster(denoise, dtype=torch.float32)
    past = x_in[:, :8].numpy()
    np.testing.assert_allclose(fc.complete(past, keep_observed=False), seen.numpy(), atol=1e-6)  # one pass
    assert fc.complete(past[:0]).shape == (0, 8, 80, 80)
    by_groups = fc.complete(past, keep_observed=False, method="groups")  # the masking route still runs
    assert by_groups.shape == seen.shape and not np.allclose(by_groups, seen.numpy())
    with pytest.raises(ValueError, match="visible_weight"):
        CrowdMACForecaster(plain, dtype=torch.float32).complete(past, method="decode")
    with pytest.raises(ValueError, match="method"):
        fc.complete(past, method="magic")
    if kw:  # residual: a visible token's output is its own content plus a correction
        tdm = torch.rand(2, 500) < 0.7  # an arbitrary mask with the same count per row
        tdm[1] = tdm[0]
        with torch.no_grad():
            pred_v, ids_v = denoise(x_in, tdm, visible=True)
            pred_m, ids_m = denoise(x_in, tdm)
        assert torch.equal(ids_v[:, -ids_m.shape[1]:], ids_m)
        assert torch.allclose(pred_v[:, -ids_m.shape[1]:], pred_m, atol=1e-5)
    with pytest.raises(ValueError, match="visible_weight"):
        CrowdMACConfig(visible_weight=-1.0)


def test_loss_only_on_masked_tokens():
    m = _model()
    x = torch.rand(2, 20, 80, 80) * 0.01
    mask = future_mask(m.cfg, 2)
    target = x.clone()
    l1 = m.forward_loss(x, target, mask)
    target2 = target.clone()
    target2[:, :8] += 1.0  # visible tokens: must not matter
    assert torch.allclose(l1, m.forward_loss(x, target2, mask))
    target3 = target.clone()
    target3[:, 8:] += 1.0  # masked tokens: must matter
    assert not torch.allclose(l1, m.forward_loss(x, target3, mask))
    # the encoder never sees masked input values
    x2 = x.clone()
    x2[:, 8:] = 5.0
    assert torch.allclose(l1, m.forward_loss(x2, target, mask))


def test_residual_starts_at_copy_last_and_does_not_leak():
    m = _model(residual=True, out_act="relu")
    torch.nn.init.zeros_(m.head.weight)
    torch.nn.init.zeros_(m.head.bias)
    x = torch.rand(2, 20, 80, 80) * 0.01
    rec = m.reconstruct(x, future_mask(m.cfg, 2))
    assert torch.allclose(rec[:, 8:], x[:, 7:8].expand(-1, 12, -1, -1), atol=1e-6)
    # past prediction (future visible): each past token copies the first future frame at its place
    mask = torch.ones(2, 500, dtype=torch.bool)
    mask[:, 200:] = False
    rec = m.reconstruct(x, mask)
    assert torch.allclose(rec[:, :8], x[:, 8:9].expand(-1, 8, -1, -1), atol=1e-6)
    # a masked token never copies itself: hide the last observed token at one place only, and
    # its baseline is the latest earlier visible frame (frame 3), not frame 7
    mask = future_mask(m.cfg, 2)
    mask[:, 100] = True
    x2 = x.clone()
    x2[:, 4:8] = 7.0  # the hidden token's content, wherever it is
    rec = m.reconstruct(x2, mask)
    assert torch.allclose(rec[:, 4:8, :8, :8], x[:, 3:4, :8, :8].expand(-1, 4, -1, -1), atol=1e-6)
    assert torch.allclose(rec[:, 8:, :8, :8], x[:, 3:4, :8, :8].expand(-1, 12, -1, -1), atol=1e-6)
    # nothing visible anywhere at a place -> baseline 0
    mask = torch.zeros(2, 500, dtype=torch.bool)
    mask[:, [0, 100, 200, 300, 400]] = True
    x3 = x.clone()
    x3[:, :, :8, :8] = 9.0
    pred, _ = m(x3, mask)
    assert float(pred.detach().abs().max()) == 0.0


def test_weights_round_trip_and_errors(tmp_path):
    m = _model()
    p = tmp_path / "w.safetensors"
    save_weights(m, p, dtype=torch.float32)
    m2 = load_weights(p)
    assert m2.cfg == m.cfg
    for (k, a), (_, b) in zip(m.state_dict().items(), m2.state_dict().items()):
        assert torch.equal(a, b), k
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(p.read_bytes()[:100])
    with pytest.raises(ValueError, match="bad.safetensors"):
        load_weights(bad)
    other = _model(enc_dim=48)
    mism = tmp_path / "mism.safetensors"
    save_weights(other, mism)
    raw = mism.read_bytes().replace(b'"enc_dim\\": 48', b'"enc_dim\\": 32')
    mism.write_bytes(raw)
    with pytest.raises(ValueError, match="do not match"):
        load_weights(mism)


def test_bad_input_raises():
    fc = CrowdMACForecaster(_model(), dtype=torch.float32)
    ok = np.zeros((1, 8, 80, 80), np.float32)
    for bad in (np.zeros((1, 7, 80, 80), np.float32), np.zeros((8, 80, 80), np.float32),
                ok.astype(np.int32), np.full_like(ok, np.nan), np.full_like(ok, np.inf)):
        with pytest.raises(ValueError):
            fc(bad)
    with pytest.raises(ValueError):
        fc.complete(np.zeros((1, 8, 40, 40), np.float32))
    with pytest.raises(ValueError):
        crowdmac.load_pretrained("nope")


def test_bf16_close_to_fp32():
    m = _model()
    past = np.random.rand(4, 8, 80, 80).astype(np.float32) * 0.01
    a = CrowdMACForecaster(_model(), dtype=torch.float32)(past)
    b = CrowdMACForecaster(m, dtype=torch.bfloat16)(past)
    assert np.abs(a - b).max() < 0.05 * max(1e-6, np.abs(a).max()) + 1e-4


@pytest.mark.parametrize("name", crowdmac.PRETRAINED)
def test_shipped_weights_load(name):
    path = crowdmac.weights_path(name)
    if not path.exists():
        pytest.skip(f"{path.name} not shipped yet")
    fc = crowdmac.load_pretrained(name)
    out = fc(np.zeros((2, 8, 80, 80), np.float32))
    assert out.shape == (2, 12, 80, 80) and np.isfinite(out).all()


def test_shipped_weights_size():
    total = sum(p.stat().st_size for p in crowdmac.WEIGHTS_DIR.glob("*.safetensors"))
    assert total <= 30e6


def test_int8_weights_are_half_the_size_and_forecast_the_same(tmp_path):
    import numpy as np

    from crowdmac.forecaster import CrowdMACForecaster, load_weights, quantize_weights, save_weights
    from crowdmac.model import CONFIGS, CrowdMAC

    torch.manual_seed(0)
    model = CrowdMAC(CONFIGS["tiny"]).eval()
    save_weights(model, tmp_path / "w.safetensors")
    quantize_weights(tmp_path / "w.safetensors", tmp_path / "q.safetensors")
    assert (tmp_path / "q.safetensors").stat().st_size < 0.8 * (tmp_path / "w.safetensors").stat().st_size
    x = np.random.default_rng(0).random((2, 8, 80, 80)).astype(np.float32) * 0.02
    a = CrowdMACForecaster(load_weights(tmp_path / "w.safetensors"), dtype=torch.float32)(x)
    b = CrowdMACForecaster(load_weights(tmp_path / "q.safetensors"), dtype=torch.float32)(x)
    assert np.abs(a - b).max() <= 0.02 * max(np.abs(a).max(), 1e-6)


def test_relu_st_is_nonnegative_but_passes_gradient_to_empty_pixels():
    m = _model(residual=True, out_act="relu_st")
    torch.nn.init.zeros_(m.head.weight)
    torch.nn.init.constant_(m.head.bias, -1.0)  # every pre-activation negative where the baseline is 0
    x = torch.zeros(2, 20, 80, 80)
    target = torch.zeros(2, 20, 80, 80)
    target[:, 8:, 40, 40] = 0.01  # someone walks into empty ground
    mask = future_mask(m.cfg, 2)
    pred, _ = m(x, mask)
    assert float(pred.detach().min()) >= 0.0
    m.forward_loss(x, target, mask).backward()
    assert float(m.head.bias.grad.abs().sum()) > 0  # a plain ReLU would give exactly zero here
    m2 = _model(residual=True, out_act="relu")
    m2.load_state_dict(m.state_dict())
    m2.forward_loss(x, target, mask).backward()
    assert float(m2.head.bias.grad.abs().sum()) == 0.0


def test_unknown_output_activation_is_rejected():
    with pytest.raises(ValueError, match="out_act"):
        CrowdMACConfig(out_act="gelu")


def test_separable_position_table_encodes_offsets_independently_of_place():
    cfg = CrowdMACConfig(**{**CONFIGS["small_res"].to_dict(), "pos_embed": "3d"})
    table = position_table(cfg, cfg.dec_dim)  # (L, D)
    assert table.shape == (cfg.num_tokens, cfg.dec_dim)
    assert torch.unique(table, dim=0).shape[0] == cfg.num_tokens  # every token has its own code
    t, h, w = cfg.grid
    grid = table.reshape(t, h, w, -1)
    d_s = (cfg.dec_dim // 3) // 2 * 2
    col_part = grid[..., -d_s:]  # the column table: the same for every time and row
    assert torch.equal(col_part[0, 0], col_part[t - 1, h - 1])
    # the paper's flat table has no such structure
    flat = position_table(CONFIGS["small_res"], cfg.dec_dim).reshape(t, h, w, -1)
    assert not torch.equal(flat[0, 0], flat[1, 1])
    with pytest.raises(ValueError, match="pos_embed"):
        CrowdMACConfig(pos_embed="2d")


def test_local_attention_bias_penalises_distance_per_head():
    cfg = CONFIGS["small_local"]
    ids = torch.tensor([[0, 1, 11, 100 + 0]])  # (t,r,c) = (0,0,0), (0,0,1), (0,1,1), (1,0,0)
    bias = local_bias(cfg, ids, heads=4)  # (1, 4, 4, 4)
    assert bias.shape == (1, 4, 4, 4)
    assert torch.all(torch.diagonal(bias, dim1=-2, dim2=-1) == 0)
    assert torch.allclose(bias[0, 0, 0, 1], torch.tensor(-2.0))  # one column apart, steepest head
    assert torch.allclose(bias[0, 0, 0, 3], torch.tensor(-2.0))  # one time index apart
    assert torch.allclose(bias[0, 0, 0, 2], torch.tensor(-2.0 * 2 ** 0.5))
    assert torch.all(bias[0, -1] == 0)  # the last head stays global
    with pytest.raises(ValueError, match="attn_bias"):
        CrowdMACConfig(attn_bias="global")


def test_small_local_forecast_depends_on_its_input():
    # the failure local_bias fixes: the paper's init makes a forecast almost input-independent
    torch.manual_seed(0)
    x = torch.zeros(2, 20, 80, 80)
    x[0, :, 20:26, 20:26] = 0.018  # a person-sized blob in one sample only
    outs = {}
    for name in ("small_res", "small_local"):
        cfg = CrowdMACConfig(**{**CONFIGS[name].to_dict(), "residual": False, "out_act": "none"})
        torch.manual_seed(0)
        m = CrowdMAC(cfg)
        with torch.no_grad():
            pred, _ = m(x, future_mask(cfg, 2))
        outs[name] = (pred[0] - pred[1]).abs().mean().item()
    assert outs["small_local"] > 10 * outs["small_res"]


def test_local_bias_batch_forecast_equals_one_by_one():
    m = _model("tiny", attn_bias="local", pos_embed="3d", input_scale=100.0).eval()
    x = torch.rand(3, 20, 80, 80) * 0.02
    mask = future_mask(m.cfg, 3)
    with torch.no_grad():
        batch, _ = m(x, mask)
        single = torch.cat([m(x[i:i + 1], mask[i:i + 1])[0] for i in range(3)])
        mixed = mask.clone()
        mixed[1] = torch.roll(mask[1], 7)  # rows differ -> the per-sample bias path
        m(x, mixed)
    assert torch.allclose(batch, single, atol=1e-5)


@pytest.mark.parametrize("name,changes", [("tiny", {}), ("tiny", {"residual": True, "out_act": "relu_st",
                                           "attn_bias": "local", "pos_embed": "3d", "input_scale": 100.0}),
                                          ("tiny", {"out_act": "softplus"})])
def test_forecast_fast_path_equals_reconstruct_under_the_inference_mask(name, changes):
    m = _model(name, **changes).eval()
    past = torch.rand(3, 8, 80, 80) * 0.02
    x = torch.zeros(3, 20, 80, 80)
    x[:, :8] = past
    ref = m.reconstruct(x, future_mask(m.cfg, 3))[:, 8:]
    fast = m.forecast(past)
    assert fast.shape == (3, 12, 80, 80)
    assert torch.allclose(fast, ref, atol=1e-6), (fast - ref).abs().max()
    assert torch.equal(m.forecast(past), fast)  # the cached biases give the same answer again


def test_future_decay_weights_the_loss_by_future_time_index():
    from crowdmac.model import _gather

    x = torch.rand(2, 20, 80, 80) * 0.02
    mask = future_mask(CONFIGS["tiny"], 2)
    uniform, near = _model("tiny").eval(), _model("tiny", future_decay=0.0).eval()
    with torch.no_grad():
        pred, ids = uniform(x, mask)  # same weights: both built from seed 0
        target = _gather(patchify(x, uniform.cfg), ids) * uniform.cfg.target_scale
        first = slice(0, uniform.cfg.tokens_per_time)  # masked ids are sorted: first future time first
        want = torch.nn.functional.mse_loss(pred[:, first], target[:, first])
        assert torch.allclose(near.forward_loss(x, x, mask), want, rtol=1e-5)
        assert torch.allclose(uniform.forward_loss(x, x, mask), torch.nn.functional.mse_loss(pred, target))
    with pytest.raises(ValueError, match="future_decay"):
        CrowdMACConfig(future_decay=1.5)
