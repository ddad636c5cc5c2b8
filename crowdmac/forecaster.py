"""Shipped-weights I/O and the ``Forecaster`` wrapper around a trained CrowdMAC.

Weights are safetensors (fp16 by default: half the size, and the model runs in bf16/fp32 anyway)
with the ``CrowdMACConfig`` as JSON metadata, so a file is self-describing and loading it never
unpickles anything. A corrupt, truncated or mismatched file raises ``ValueError`` with the path.
"""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path

import numpy as np
import torch

from crowdmac.model import CrowdMAC, CrowdMACConfig, future_mask
from crowdmac.shared_base import SharedBase
from crowdnav_env.forecasters import check_past

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"


def write_safetensors(tensors: dict[str, torch.Tensor], path: str | Path, meta: dict[str, str]) -> None:
    """Atomic safetensors write (temp file, then rename), creating the parent folder."""
    from safetensors.torch import save_file  # noqa: PLC0415

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    save_file(tensors, str(tmp), metadata=meta)
    tmp.replace(path)


def read_safetensors(path: str | Path) -> tuple[dict[str, str], dict[str, torch.Tensor]]:
    """(metadata, tensors) of a safetensors file; ValueError naming the file if it is unreadable."""
    from safetensors import safe_open  # noqa: PLC0415

    try:
        with safe_open(str(path), framework="pt") as f:
            return dict(f.metadata() or {}), {k: f.get_tensor(k) for k in f.keys()}
    except Exception as exc:  # safetensors raises its own error types for corrupt headers
        raise ValueError(f"{path}: not a readable safetensors file ({exc})") from None


def save_weights(model: CrowdMAC, path: str | Path, dtype: torch.dtype = torch.float16,
                 extra: dict | None = None) -> None:
    """Write ``model`` as safetensors with its config (and ``extra`` info) in the metadata."""
    tensors = {k: v.detach().to(dtype).contiguous() for k, v in model.state_dict().items()}
    meta = {"config": json.dumps(model.cfg.to_dict()), "format": "crowdmac-v1"}
    if extra:
        meta["info"] = json.dumps(extra)
    write_safetensors(tensors, path, meta)


QUANT_SUFFIX = ".__scale"  # per-row fp16 scale of an int8-quantised tensor


def quantize_weights(src: str | Path, dst: str | Path) -> None:
    """Rewrite shipped weights with row-wise symmetric int8 for the large matrices (half of fp16).

    Why: the six shipped models plus the ablations must stay within the 30 MB budget; int8 with one
    scale per output row changes forecasts far below the metric's resolution (checked in tests).
    """
    meta, tensors = read_safetensors(src)
    out = {}
    for k, v in tensors.items():
        if v.ndim >= 2 and v.numel() >= 4096 and v.is_floating_point():
            rows = v.float().reshape(v.shape[0], -1)
            scale = rows.abs().amax(dim=1).clamp_min(1e-12) / 127.0  # (rows,)
            out[k] = torch.round(rows / scale[:, None]).to(torch.int8).reshape(v.shape)
            out[k + QUANT_SUFFIX] = scale.to(torch.float16)
        else:
            out[k] = v
    meta["quant"] = "int8-rowwise"
    write_safetensors(out, dst, meta)


def _dequantize(tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    out = {}
    for k, v in tensors.items():
        if k.endswith(QUANT_SUFFIX):
            continue
        scale = tensors.get(k + QUANT_SUFFIX)
        if scale is not None:
            v = (v.float().reshape(v.shape[0], -1) * scale.float()[:, None]).reshape(v.shape)
        out[k] = v.float()
    return out


def load_weights(path: str | Path) -> CrowdMAC:
    """Load a CrowdMAC from a safetensors file written by :func:`save_weights` (fp32, eval mode)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no CrowdMAC weights at {path}")
    meta, tensors = read_safetensors(path)
    if "config" not in meta:
        raise ValueError(f"{path}: no CrowdMAC config in the metadata")
    try:
        cfg = CrowdMACConfig.from_dict(json.loads(meta["config"]))
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{path}: bad CrowdMAC config ({exc})") from None
    model = CrowdMAC(cfg)
    try:
        model.load_state_dict(_dequantize(tensors), strict=True)
    except RuntimeError as exc:
        raise ValueError(f"{path}: weights do not match their config ({exc})") from None
    return model.eval()


def load_checkpoint_model(path: str | Path) -> CrowdMAC:
    """A model from a training checkpoint (``.pt``, loaded with ``weights_only=True``) or weights."""
    path = Path(path)
    if path.suffix == ".safetensors":
        return load_weights(path)
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
        model = CrowdMAC(CrowdMACConfig.from_dict(ck["config"]))
        model.load_state_dict(ck["model"])
    except Exception as exc:
        raise ValueError(f"{path}: not a usable CrowdMAC checkpoint ({exc})") from None
    return model.eval()


DTYPE_ENV = "CROWDMAC_DTYPE"
_DTYPE_NAMES = {"bf16": torch.bfloat16, "bfloat16": torch.bfloat16, "fp32": torch.float32, "float32": torch.float32}


def default_dtype() -> torch.dtype:
    """bf16 where the CPU has native bf16 matmuls (AMX / AVX512-BF16), else fp32 (emulated bf16
    would be slower than fp32); the environment variable ``CROWDMAC_DTYPE`` (``fp32`` / ``bf16``,
    empty or ``auto`` = by CPU) overrides it. Why: bf16 and fp32 forecasts differ by rounding, and
    episodes driven by them diverge, so the published fp32 records can reproduce seed for seed on a
    bf16 CPU only with ``CROWDMAC_DTYPE=fp32`` (the three planners checked did; spawned evaluation
    workers inherit the variable)."""
    choice = os.environ.get(DTYPE_ENV, "").strip().lower()
    if choice not in ("", "auto"):
        if choice not in _DTYPE_NAMES:
            raise ValueError(f"{DTYPE_ENV}={os.environ[DTYPE_ENV]!r}: expected fp32, bf16 or auto")
        return _DTYPE_NAMES[choice]
    amx = getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)()
    avx = getattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)()
    return torch.bfloat16 if (amx or avx) else torch.float32


def _check_past(past: np.ndarray, t_obs: int, img: int) -> np.ndarray:
    """The env's validation (shape, dtype, finite) plus this model's map size."""
    arr = check_past(past, t_obs)
    if arr.shape[2:] != (img, img):
        raise ValueError(f"past maps must have shape (B, {t_obs}, {img}, {img}); got {arr.shape}")
    return arr


TRACKS_INPUT = "constant_velocity_coast"  # the tracker the first tracks heads were trained beside (RefinerConfig's default)


@functools.lru_cache(maxsize=8)
def tracker_forecaster(name: str):
    """The forecaster ``name`` of ``crowdnav_env.forecasters.FORECASTERS``, built once per process
    (the tracks heads' input: :func:`crowdmac.refine.track_forecast`)."""
    from crowdnav_env.forecasters import resolve_forecaster  # noqa: PLC0415

    return resolve_forecaster(name)


def check_tracker(name: str) -> str:
    """``name`` if it is a forecaster of ``crowdnav_env.forecasters.FORECASTERS`` on the detector's
    points (``from_points``, the route ``run_forecast`` takes for them: what a tracks head reads),
    else ValueError."""
    from crowdnav_env.forecasters import FORECASTERS  # noqa: PLC0415

    if name not in FORECASTERS or not hasattr(tracker_forecaster(name), "from_points"):
        raise ValueError(f"tracker={name!r}: the tracks input must be a forecaster of the detector's points "
                         "(with from_points), e.g. constant_velocity_coast or constant_velocity_online")
    return name


class CrowdMACForecaster:
    """(B, 8, 80, 80) past maps -> (B, 12, 80, 80) forecast, float32 density units.

    Args:
        model: a trained CrowdMAC.
        dtype: compute dtype (default: bf16 on CPUs with native bf16, else fp32); bf16 is ~2-3x
            faster on the project's AMX CPU.
        mass: "none" (paper) or "last": rescale each forecast frame to the last observed frame's
            mass (a switchable post-processing; the metric punishes wrong total mass).
        max_batch: chunk size for very large batches.
        refiner: optional :class:`crowdmac.refine.ConvRefiner` trained on top of ``model`` (needs a
            denoising model, ``visible_weight`` > 0): it redraws the forecast at full resolution.
        base: optional :class:`crowdmac.shared_base.SharedBase` holding ``model``, shared with other
            forecasters on the same weights so that each base forecast is computed once.
        tracker: with a refiner that reads a tracker's forecast, which forecaster of
            ``crowdnav_env.forecasters.FORECASTERS`` supplies it (default: the one the refiner was
            trained beside, ``RefinerConfig.tracker``).
    """

    def __init__(self, model: CrowdMAC, dtype: torch.dtype | None = None, mass: str = "none",
                 max_batch: int = 64, name: str = "crowdmac", refiner: torch.nn.Module | None = None,
                 base: "SharedBase | None" = None, tracker: str | None = None) -> None:
        dtype = default_dtype() if dtype is None else dtype
        if mass not in ("none", "last"):
            raise ValueError(f"mass must be 'none' or 'last', got {mass!r}")
        if base is not None and (base.model is not model or base.dtype != dtype):
            raise ValueError("a SharedBase must hold this forecaster's model at its dtype")
        self.base = base
        if base is not None:
            base.attach(self)
        self.model = model.eval().to(dtype)
        self.cfg = model.cfg
        self.dtype, self.mass, self.max_batch, self.name = dtype, mass, max_batch, name
        self.t_obs = self.cfg.t_obs
        self.t_pred = self.cfg.frames - self.cfg.t_obs
        if refiner is not None and self.cfg.visible_weight <= 0:
            raise ValueError("a refiner needs a CrowdMAC trained with visible_weight > 0 (it reads the decoded past)")
        self.refiner = None if refiner is None else refiner.eval().to(dtype)
        if tracker is not None and not self.needs_points:
            raise ValueError(f"tracker={tracker!r} is the input of a refiner that reads a tracker; this forecaster has none")
        # the forecaster of the detections whose forecast the refiner reads (None: it reads none)
        trained_beside = getattr(getattr(self.refiner, "cfg", None), "tracker", TRACKS_INPUT)
        self.tracker = check_tracker(tracker or trained_beside) if self.needs_points else None

    @torch.inference_mode()
    def _run(self, past: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """past (B, 8, H, W) float32 -> full reconstruction (B, 20, H, W) float32."""
        b = past.shape[0]
        x = torch.zeros(b, self.cfg.frames, self.cfg.img, self.cfg.img, dtype=self.dtype)
        x[:, :self.t_obs] = past.to(self.dtype)
        return self.model.reconstruct(x, mask)

    def _chunks(self, past: np.ndarray):
        for i in range(0, past.shape[0], self.max_batch):
            yield torch.from_numpy(np.ascontiguousarray(past[i:i + self.max_batch]))

    @property
    def needs_points(self) -> bool:
        """Whether the refiner reads a tracker's forecast, i.e. wants the detector's points."""
        return self.refiner is not None and bool(getattr(self.refiner, "reads_tracks", False))

    def forecast_tensor(self, past: torch.Tensor, tracks: torch.Tensor | None = None) -> torch.Tensor:
        """Torch in, torch out (no validation): (B, 8, H, W) [+ tracker forecast (B, 12, H, W)] -> (B, 12, H, W)."""
        with torch.inference_mode():
            x = past.to(self.dtype)
            if self.base is not None and self.base.users >= 2:  # one remembered call for every variant
                fut, dec = self.base.forecast(past)  # (B, 12, H, W), (B, 8, H, W) float32
            elif self.refiner is not None:
                fut, dec = self.model.forecast(x, observed=True)
            else:
                fut = self.model.forecast(x)
            if self.refiner is None:
                out = fut  # (B, 12, H, W) float32
            else:
                trk = None if tracks is None else tracks.to(self.dtype)
                out = self.refiner(x, dec.to(self.dtype), fut.to(self.dtype), trk).float()  # (B, 12, H, W)
        if self.mass == "last":
            want = past[:, -1:].float().sum((-2, -1), keepdim=True)  # (B, 1, 1, 1)
            have = out.sum((-2, -1), keepdim=True).clamp_min(1e-8)
            out = out * (want / have)
        return out

    def __call__(self, past: np.ndarray) -> np.ndarray:
        past = _check_past(past, self.t_obs, self.cfg.img)
        if past.shape[0] == 0:
            return np.zeros((0, self.t_pred, self.cfg.img, self.cfg.img), np.float32)
        if self.needs_points:  # maps only: the tracker finds people as map peaks (weaker than detections)
            from crowdnav_env.baselines import find_people  # noqa: PLC0415

            return self.forecast_with_points(past, [[find_people(m)[0] for m in sample] for sample in past])
        return np.concatenate([self.forecast_tensor(c).numpy() for c in self._chunks(past)])

    def forecast_with_points(self, past: np.ndarray, points: list) -> np.ndarray:
        """Forecast from maps and, per sample, the detections of each observed frame (``(M_t, 2)``
        map pixels, as ``CrowdNavEnv.detections_px``): the route of a refiner that reads a tracker."""
        past = _check_past(past, self.t_obs, self.cfg.img)
        if len(points) != past.shape[0]:
            raise ValueError(f"points for {len(points)} samples, maps for {past.shape[0]}")
        if not self.needs_points or past.shape[0] == 0:
            return self(past)
        from crowdmac.refine import track_forecast  # noqa: PLC0415

        return np.concatenate([self.forecast_tensor(c, track_forecast(points[i:i + len(c)], c, self.tracker)).numpy()
                               for i, c in zip(range(0, past.shape[0], self.max_batch), self._chunks(past))])

    def complete(self, past: np.ndarray, groups: int = 4, keep_observed: bool = True,
                 method: str = "auto") -> np.ndarray:
        """The model's reconstruction of the 8 observed maps (imputation of missed detections).

        A model trained with ``visible_weight`` > 0 (the shipped ``sim``) learnt to output the clean
        maps at its visible tokens: one inference pass decodes them. Otherwise each observed token
        is predicted from the others: the past tokens are split into
        ``groups`` interleaved spatial groups, and pass g masks group g at the first observed time
        index and group g+2 at the second (plus the whole future), so every token is predicted
        once while its spatial and temporal neighbours are visible.

        ``keep_observed`` (default): the result is the pixelwise max of the observed map and the
        reconstruction. Why: a missed detection only ever *removes* a person, so the observed map
        is a lower bound of the true one, and imputation should add what is missing, not redraw
        (and blur) the people that were seen. Turn it off when the detector also invents people
        (``false_positive_rate > 0``) or to inspect the raw reconstruction.
        ``method``: "auto" (decode if the model was trained for it, else groups), "decode" or "groups".
        Returns (B, 8, H, W) float32.
        """
        if method not in ("auto", "decode", "groups"):
            raise ValueError(f"complete(method={method!r}); valid: 'auto', 'decode', 'groups'")
        if method == "decode" and self.cfg.visible_weight == 0:
            raise ValueError("complete(method='decode') needs a model trained with visible_weight > 0")
        if groups < 1:
            raise ValueError(f"complete(groups={groups}) must be >= 1")
        decode = method == "decode" or (method == "auto" and self.cfg.visible_weight > 0)
        past = _check_past(past, self.t_obs, self.cfg.img)
        if past.shape[0] == 0:
            return np.zeros((0, self.t_obs, self.cfg.img, self.cfg.img), np.float32)
        outs = []
        for chunk in self._chunks(past):
            if decode:
                with torch.inference_mode():
                    rec = self.model.forecast(chunk.to(self.dtype), observed=True)[1]  # (B, 8, H, W)
            else:
                rec = self._complete_by_groups(chunk, groups)
            if keep_observed:
                rec = torch.maximum(rec, torch.as_tensor(chunk, dtype=rec.dtype))
            outs.append(rec.numpy())
        return np.concatenate(outs)

    def _complete_by_groups(self, chunk: torch.Tensor, groups: int) -> torch.Tensor:
        """(B, 8, H, W) -> each observed token predicted with its group masked, (B, 8, H, W)."""
        n_o, n_s, side = self.cfg.obs_time_tokens, self.cfg.tokens_per_time, self.cfg.grid[1]
        rc = torch.arange(n_s)
        gid = ((rc // side) % 2) * 2 + (rc % side) % 2 if groups == 4 else rc % groups  # (N_s,)
        b = chunk.shape[0]
        rec = torch.zeros(b, self.t_obs, self.cfg.img, self.cfg.img)
        for g in range(groups):
            m = future_mask(self.cfg, b).reshape(b, self.cfg.grid[0], n_s)
            for t in range(n_o):  # time indices get different groups: a masked token's
                m[:, t] = (gid == (g + 2 * t) % groups)[None, :]  # temporal neighbour is seen
            full = self._run(chunk, m.reshape(b, -1))[:, :self.t_obs]  # (B, 8, H, W)
            pix = (m[:, :n_o].reshape(b, n_o, side, side)
                   .repeat_interleave(self.cfg.tubelet, 1)
                   .repeat_interleave(self.cfg.patch, 2).repeat_interleave(self.cfg.patch, 3))
            rec = torch.where(pix, full, rec)
        return rec
