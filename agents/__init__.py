"""Navigation agents for CrowdNav-v0: classical planners and trained SB3 policies.

``agents.load(name)`` returns an object with ``reset()``, ``predict(raw_obs) -> action`` and a
``forecaster`` attribute (the forecaster name the env must be made with, or None):

* planners: ``straight``, ``reactive``, ``forecast_mpc`` (CrowdMAC forecasts) and
  ``forecast_mpc_<forecaster>`` (e.g. ``forecast_mpc_oracle``, ``forecast_mpc_constant_velocity_coast``,
  ``forecast_mpc_crowdmac_refined``, ``forecast_mpc_crowdmac_tracks``,
  ``forecast_mpc_crowdmac_tracks_dropouts``), and
  the ``*_tuned`` planners (the tracks planner and the two trackers, each with its caution tuned
  for its own forecaster; the dropouts head's borrows the tracks planner's, and
  ``forecast_mpc_crowdmac_tracks_dropouts_retuned`` has its own; so has
  ``forecast_mpc_crowdmac_tracks_dropouts_max_coast_tuned``, on the cell-wise larger of that head's
  and the coasting tracker's forecasts; these two by name only: not in :func:`available`, which
  the default benchmark run drives);
* shipped policies: ``agents/trained/<name>.zip`` (+ ``<name>.json`` with the training command);
  ``"ppo_past"`` loads ``ppo_past_s<lowest seed>``, :func:`seeds_of` lists every seed;
* a path to any ``.zip`` saved by ``python -m agents.train``.

Security: SB3 ``.zip`` files contain pickled parts and unpickling can run code, so only load files
shipped in this package or created by you.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

TRAINED_DIR = Path(__file__).resolve().parent / "trained"
PLANNERS = ("straight", "reactive", "forecast_mpc")


def shipped() -> list[str]:
    """Names of the trained agents shipped in ``agents/trained``."""
    return sorted(p.stem for p in TRAINED_DIR.glob("*.zip")) if TRAINED_DIR.exists() else []


def _split_seed(stem: str) -> tuple[str, int | None]:
    """``"ppo_past_s1"`` -> ``("ppo_past", 1)``; a name without a ``_s<digits>`` suffix -> ``(name, None)``."""
    base, sep, seed = stem.rpartition("_s")
    return (base, int(seed)) if sep and seed.isdigit() else (stem, None)


# The planners on each CrowdMAC variant, listed by available() when its files are shipped
CROWDMAC_PLANNERS: dict[str, tuple[str, ...]] = {
    "crowdmac": ("forecast_mpc",),
    "crowdmac_refined": ("forecast_mpc_crowdmac_refined",),
    "crowdmac_tracks": ("forecast_mpc_crowdmac_tracks", "forecast_mpc_crowdmac_tracks_tuned"),
    "crowdmac_tracks_dropouts": ("forecast_mpc_crowdmac_tracks_dropouts", "forecast_mpc_crowdmac_tracks_dropouts_tuned"),
    "crowdmac_tracks_online": ("forecast_mpc_crowdmac_tracks_online",),
}


def available(crowdmac: bool | None = None) -> list[str]:
    """Every loadable agent name: planners (``forecast_mpc*`` with the forecasters worth comparing)
    and shipped policies by base name (``ppo_past``, ...). ``crowdmac=None``: include what needs
    a CrowdMAC variant only when its weights and refinement head exist (``crowdmac.head_shipped``);
    a shipped policy needs the forecaster named in its sidecar."""
    if crowdmac is None:
        try:
            import crowdmac as cm

            ready = {fc: cm.head_shipped(fc) for fc in CROWDMAC_PLANNERS}
        except ImportError:
            ready = dict.fromkeys(CROWDMAC_PLANNERS, False)
    else:
        ready = dict.fromkeys(CROWDMAC_PLANNERS, crowdmac)
    names = ["straight", "reactive", "forecast_mpc_persistence", "forecast_mpc_constant_velocity",
             "forecast_mpc_constant_velocity_tuned", "forecast_mpc_constant_velocity_coast",
             "forecast_mpc_constant_velocity_coast_tuned", "forecast_mpc_constant_velocity_online",
             "forecast_mpc_constant_velocity_online_tuned", "forecast_mpc_social_force", "forecast_mpc_social_force_tuned",
             "forecast_mpc_social_force_fit", "forecast_mpc_social_force_fit_tuned",
             "forecast_mpc_social_force_fit_online", "forecast_mpc_social_force_fit_online_tuned",
             "forecast_mpc_oracle"]
    names += [planner for fc, planners in CROWDMAC_PLANNERS.items() if ready[fc] for planner in planners]
    bases = sorted({_split_seed(s)[0] for s in shipped()})
    return names + [b for b in bases if ready.get(_shipped_forecaster(b), True)]


def _shipped_forecaster(name: str) -> str | None:
    """The forecaster a shipped policy was trained with (from its lowest seed's sidecar), or None
    for policies that see no forecast (their sidecar's obs mode is not ``forecast``)."""
    import json

    stem = (seeds_of(name) or [name])[0]
    return _sidecar_forecaster(json.loads((TRAINED_DIR / f"{stem}.json").read_text()))


def _sidecar_forecaster(meta: dict) -> str | None:
    """A saved policy's forecaster from its sidecar: None unless its obs mode is ``forecast``."""
    return meta.get("forecaster") if meta.get("obs", {}).get("mode") == "forecast" else None


def forecaster_of(name: str) -> str | None:
    """The forecaster agent ``name`` (planner, shipped base name or seed stem, or a saved ``.zip``)
    makes its env with, read from its definition or sidecar without loading a policy."""
    import json

    if name in PLANNERS or name.startswith("forecast_mpc_"):
        from .planners import make_planner

        return make_planner(name).forecaster
    if name in shipped() or seeds_of(name):
        return _shipped_forecaster(name)
    path = Path(name)
    if path.suffix == ".zip" or path.exists():
        from .policy_agent import meta_path

        if not meta_path(path).exists():
            raise FileNotFoundError(f"{path} has no {meta_path(path).name} beside it (obs config and forecaster)")
        return _sidecar_forecaster(json.loads(meta_path(path).read_text()))
    raise ValueError(f"unknown agent {name!r}: not a planner, not shipped ({shipped()}), and no such file")


def seeds_of(name: str) -> list[str]:
    """Shipped files of agent ``name`` across training seeds: ``["ppo_past_s0", "ppo_past_s1"]``."""
    mine = [s for s in shipped() if _split_seed(s)[0] == name and _split_seed(s)[1] is not None]
    return sorted(mine, key=lambda s: _split_seed(s)[1])  # numeric: s2 before s10


def load(name: str) -> Any:
    """A planner, a shipped agent, or a saved ``.zip`` by path (see the module docstring)."""
    from .planners import make_planner

    if name in PLANNERS or name.startswith("forecast_mpc_"):
        return make_planner(name)
    from .policy_agent import PolicyAgent

    path = Path(name)
    if path.suffix == ".zip" or path.exists():
        return PolicyAgent.load(path)
    candidate = TRAINED_DIR / f"{name}.zip"
    if candidate.exists():
        return PolicyAgent.load(candidate, name=name)
    seeds = seeds_of(name)
    if seeds:  # "ppo_past" -> its lowest training seed
        return PolicyAgent.load(TRAINED_DIR / f"{seeds[0]}.zip", name=name)
    raise ValueError(f"unknown agent {name!r}: not a planner ({list(PLANNERS)} or forecast_mpc_<forecaster>), "
                     f"not shipped ({shipped()}), and no such file")


__all__ = ["load", "available", "forecaster_of", "seeds_of", "shipped", "PLANNERS", "TRAINED_DIR"]
