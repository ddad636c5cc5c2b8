"""CrowdMAC: masked crowd density completion for robust crowd density forecasting (WACV 2025).

``load_pretrained(name)`` returns a forecaster satisfying ``crowdnav_env``'s ``Forecaster``
protocol: ``(B, 8, 80, 80)`` past maps -> ``(B, 12, 80, 80)`` future maps, float32, density units,
plus ``.complete(past)`` (the reconstruction of the observed maps). Names: ``"sim"`` (trained on
CrowdNav-v0 scenarios) and ``"eth_ucy/<scene>"`` for the five leave-one-out ETH-UCY splits.
"""

from __future__ import annotations

from crowdmac.forecaster import WEIGHTS_DIR, CrowdMACForecaster, load_weights, save_weights
from crowdmac.model import CONFIGS, CrowdMAC, CrowdMACConfig

PRETRAINED = ("sim", "eth_ucy/eth", "eth_ucy/hotel", "eth_ucy/univ", "eth_ucy/zara1",
              "eth_ucy/zara2")
# the zara1 fine-tune without masking of observed tokens (the ablation's "future-only" row, same
# init and budget as eth_ucy/zara1): what masking buys
ABLATIONS = ("eth_ucy/zara1_nomask",)


def weights_path(name: str):
    """File of the shipped weights ``name`` ("eth_ucy/zara1" -> weights/eth_ucy_zara1.safetensors)."""
    if name not in PRETRAINED + ABLATIONS:
        raise ValueError(f"unknown pretrained CrowdMAC {name!r}; choose from {PRETRAINED + ABLATIONS}")
    return WEIGHTS_DIR / (name.replace("/", "_") + ".safetensors")


def refiner_path(name: str, tracks: bool = False, dropouts: bool = False, online: bool = False):
    """File of the refinement head shipped for weights ``name`` ("sim" -> weights/sim_refiner.safetensors;
    with ``tracks``, the head that also reads a tracker's forecast: sim_refiner_tracks.safetensors;
    with ``dropouts``, that head fine-tuned on persistent dropouts too: sim_refiner_tracks_dropouts;
    with ``online``, that head fine-tuned beside the online tracker: sim_refiner_tracks_online)."""
    if dropouts and online:
        raise ValueError("no head is fine-tuned both on dropouts and beside the online tracker")
    w = weights_path(name)
    suffix = ("_refiner_tracks_dropouts" if dropouts else "_refiner_tracks_online" if online
              else "_refiner_tracks" if tracks else "_refiner")
    return w.with_name(w.stem + suffix + ".safetensors")


# load_pretrained's switches per CrowdMAC variant, by forecaster name: the conv refinement head
# (crowdmac.refine), the head that also reads a tracker's forecast, and that head fine-tuned on
# persistent dropouts too (sim only); ``crowdmac_tracks_given_online`` is the first tracks head given
# the online tracker's forecast (crowdnav_env.online_tracker) instead of the coasting one it was
# trained beside, and ``crowdmac_tracks_online`` that head fine-tuned beside the online tracker. The
# env's forecasters and the robustness benchmark read it.
HEADS: dict[str, dict[str, bool | str]] = {
    "crowdmac": {}, "crowdmac_refined": {"refined": True}, "crowdmac_tracks": {"tracks": True},
    "crowdmac_tracks_dropouts": {"dropouts": True},
    "crowdmac_tracks_given_online": {"tracks": True, "tracker": "constant_velocity_online"},
    "crowdmac_tracks_online": {"online": True}}


def _head_file(name: str, refined: bool = False, tracks: bool = False, dropouts: bool = False,
               online: bool = False):
    """The refinement head that :func:`load_pretrained`'s switches load for weights ``name``, or None."""
    tracks = tracks or dropouts or online
    return refiner_path(name, tracks=tracks, dropouts=dropouts, online=online) if refined or tracks else None


def head_shipped(forecaster: str, name: str = "sim") -> bool:
    """Whether the files that CrowdMAC variant ``forecaster`` (a key of :data:`HEADS`) loads from weights
    ``name`` are shipped: the weights, and the refinement head its switches name."""
    switches = {k: bool(v) for k, v in HEADS[forecaster].items() if k != "tracker"}
    head = _head_file(name, **switches)
    return weights_path(name).exists() and (head is None or head.exists())


def load_pretrained(name: str = "sim", refined: bool = False, tracks: bool = False, share_base: bool = False,
                    dropouts: bool = False, online: bool = False, **kwargs) -> CrowdMACForecaster:
    """A ready forecaster from shipped weights; kwargs go to :class:`CrowdMACForecaster`.

    ``refined``: add the shipped convolutional refinement head (``crowdmac.refine``, an extension
    of the paper's model; ``sim`` only). ``tracks``: the refinement head that also reads a coasting
    constant-velocity forecast of the detections (implies ``refined``; the forecaster then wants
    the detector's points, see :meth:`CrowdMACForecaster.forecast_with_points`). ``dropouts``: that
    head fine-tuned on iid and persistent (``track``) misses alike (implies ``tracks``). ``online``: the
    tracks head fine-tuned beside the online tracker, which it then reads (implies ``tracks``). ``share_base``:
    every forecaster of this process loaded so from weights ``name`` (at one dtype) runs one model
    and computes each base forecast once (``crowdmac.shared_base``; the same numbers)."""
    refiner, tracks = None, tracks or dropouts or online
    path = _head_file(name, refined, tracks, dropouts, online)
    if path is not None:
        from crowdmac.refine import load_refiner  # noqa: PLC0415

        if not path.exists():
            raise ValueError(f"no refiner is shipped for CrowdMAC {name!r} (looked for {path.name})")
        refiner, base = load_refiner(path)
        if base != name:
            raise ValueError(f"{path.name} refines {base!r}, not {name!r}")
    suffix = ("+refiner+tracks" + ("+dropouts" if dropouts else "+online" if online else "") if tracks
              else "+refiner" if refined else "")
    if kwargs.get("tracker") not in (None, getattr(getattr(refiner, "cfg", None), "tracker", None)):
        suffix += f"[{kwargs['tracker']}]"  # a tracker other than the one the head was trained beside
    if not share_base:
        return CrowdMACForecaster(load_weights(weights_path(name)), name=f"crowdmac/{name}{suffix}", refiner=refiner,
                                  **kwargs)
    from crowdmac.forecaster import default_dtype  # noqa: PLC0415
    from crowdmac.shared_base import shared_base  # noqa: PLC0415

    kwargs["dtype"] = kwargs.get("dtype") or default_dtype()
    base = shared_base(weights_path(name), load_weights, kwargs["dtype"])
    return CrowdMACForecaster(base.model, name=f"crowdmac/{name}{suffix}", refiner=refiner, base=base, **kwargs)


__all__ = ["ABLATIONS", "CONFIGS", "PRETRAINED", "CrowdMAC", "CrowdMACConfig", "CrowdMACForecaster",
           "head_shipped", "load_pretrained", "load_weights", "refiner_path", "save_weights", "weights_path"]
