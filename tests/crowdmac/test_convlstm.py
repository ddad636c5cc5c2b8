import numpy as np
import pytest
import torch

from crowdmac.convlstm import ConvLSTM, ConvLSTMConfig, ConvLSTMForecaster, load, save


def test_forecaster_shapes_non_negative_and_round_trip(tmp_path):
    torch.manual_seed(0)
    model = ConvLSTM(ConvLSTMConfig(hidden=8))
    f = ConvLSTMForecaster(model)
    past = np.random.default_rng(0).random((2, 8, 80, 80)).astype(np.float32) * 0.01
    out = f(past)
    assert out.shape == (2, 12, 80, 80) and out.dtype == np.float32 and (out >= 0).all()
    save(model, tmp_path / "w.safetensors")
    again = ConvLSTMForecaster(load(tmp_path / "w.safetensors"))(past)
    np.testing.assert_allclose(again, out, atol=2e-3 * max(1.0, np.abs(out).max()))
    with pytest.raises(ValueError, match="shape"):
        f(past[:, :3])


def test_corrupt_weights_give_a_clear_error(tmp_path):
    p = tmp_path / "bad.safetensors"
    p.write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match="not valid ConvLSTM weights"):
        load(p)
    with pytest.raises(FileNotFoundError):
        load(tmp_path / "missing.safetensors")


def test_training_cli_resumes(tmp_path):
    from crowdmac.convlstm import main

    args = ["--out", str(tmp_path), "--total-samples", "32", "--batch-size", "8", "--eval-every", "16",
            "--val-limit", "8", "--hidden", "8", "--threads", "1"]
    main(args)
    rows = (tmp_path / "log.csv").read_text().strip().splitlines()
    assert len(rows) == 3
    main(args[:3] + ["64"] + args[4:] + ["--resume"])
    rows = (tmp_path / "log.csv").read_text().strip().splitlines()
    assert rows[-1].startswith("64,") and len(rows) == 5
