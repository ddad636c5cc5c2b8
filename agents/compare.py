"""Paired comparison of two evaluated agents from their per-episode files (issue 5's check).

    python -m agents.evaluate --agent ppo_crowdmac_tracks --miss-rate 0.3 --per-episode a.json
    python -m agents.evaluate --agent ppo_past --miss-rate 0.3 --per-episode b.json
    python -m agents.evaluate --agent ppo_oracle --miss-rate 0.3 --per-episode o.json
    python -m agents.compare a.json b.json --oracle o.json

Prints, for agent a against agent b on the seeds they share (it refuses runs that are not paired):
each one's collision / success / timeout rate and time to goal, exact McNemar tests on per-seed
collisions and on per-seed successes, the relative reduction of collisions (b - a) / b and, with
``--oracle``, the share of the gap to the oracle that a closes, (b - a) / (b - oracle). Why a
tool: the closing numbers of a comparison should come from a command anyone can rerun on the
files, not from a notebook.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from crowdnav_env.simulation import FRAME_S

from .evaluate import mcnemar_exact

OUTCOMES = ("success", "collision", "timeout")


def load_episodes(path: str | Path) -> list[dict[str, Any]]:
    """A ``--per-episode`` file -> its records, checked: each needs an int ``seed``, an ``outcome``
    in :data:`OUTCOMES` and ``steps``; seeds must not repeat."""
    path = Path(path)
    try:
        eps = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not JSON ({e})") from None
    if not isinstance(eps, list) or not eps:
        raise ValueError(f"{path}: expected a non-empty list of per-episode records (agents.evaluate --per-episode)")
    for i, e in enumerate(eps):
        if not isinstance(e, dict) or not {"seed", "outcome", "steps"} <= set(e):
            raise ValueError(f"{path}: record {i} lacks seed / outcome / steps: {e!r:.120}")
        if e["outcome"] not in OUTCOMES:
            raise ValueError(f"{path}: record {i} has outcome {e['outcome']!r}; valid: {list(OUTCOMES)}")
    seeds = [e["seed"] for e in eps]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{path}: {len(seeds) - len(set(seeds))} seeds appear twice")
    return eps


def _by_seed(eps: list[dict[str, Any]]) -> dict[int, dict[str, Any]]:
    return {int(e["seed"]): e for e in eps}


def _rates(eps: list[dict[str, Any]]) -> dict[str, float]:
    out = {f"{o}_rate": float(np.mean([e["outcome"] == o for e in eps])) for o in OUTCOMES}
    nav = [e["steps"] * FRAME_S for e in eps if e["outcome"] == "success"]
    out["nav_time_s"] = float(np.mean(nav)) if nav else math.nan
    return out


def compare(eps_a: list[dict[str, Any]], eps_b: list[dict[str, Any]],
            eps_oracle: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """a against b (and the oracle), paired by seed. Keys: ``n``, ``a`` / ``b`` / ``oracle`` rates,
    ``collisions`` and ``successes`` (McNemar: ``a_only``, ``b_only``, ``p_value``),
    ``collision_reduction`` = (b - a) / b and ``gap_closed`` = (b - a) / (b - oracle); each is NaN
    where its denominator is not positive (nothing to reduce, or an oracle no better than b)."""
    a, b = _by_seed(eps_a), _by_seed(eps_b)
    if set(a) != set(b):
        raise ValueError(f"the runs are not paired: {len(set(a) ^ set(b))} seeds appear in only one")
    seeds = sorted(a)
    res: dict[str, Any] = {"n": len(seeds), "a": _rates([a[s] for s in seeds]), "b": _rates([b[s] for s in seeds])}
    for key, outcome in (("collisions", "collision"), ("successes", "success")):
        res[key] = mcnemar_exact([a[s]["outcome"] == outcome for s in seeds], [b[s]["outcome"] == outcome for s in seeds])
    ca, cb = res["a"]["collision_rate"], res["b"]["collision_rate"]
    res["collision_reduction"] = (cb - ca) / cb if cb > 0 else math.nan
    res["gap_closed"] = math.nan
    if eps_oracle is not None:
        o = _by_seed(eps_oracle)
        if set(o) != set(a):
            raise ValueError(f"the oracle run is not paired with the others: {len(set(o) ^ set(a))} seeds differ")
        res["oracle"] = _rates([o[s] for s in seeds])
        co = res["oracle"]["collision_rate"]
        res["gap_closed"] = (cb - ca) / (cb - co) if cb > co else math.nan
    return res


def report(res: dict[str, Any], names: Sequence[str] = ("a", "b", "oracle")) -> str:
    """The comparison as a few lines of text (absolute rates beside every relative number)."""
    lines = [f"{res['n']} paired episodes"]
    for key, name in zip(("a", "b", "oracle"), names):
        if key in res:
            r = res[key]
            lines.append(f"  {name}: collision {r['collision_rate']:.1%}, success {r['success_rate']:.1%}, "
                         f"timeout {r['timeout_rate']:.1%}, time to goal {r['nav_time_s']:.1f} s")
    for key in ("collisions", "successes"):
        t = res[key]
        lines.append(f"  {key}: {names[0]} only {t['a_only']}, {names[1]} only {t['b_only']}, "
                     f"McNemar exact p = {t['p_value']:.3g}")
    lines.append(f"  collision reduction (b - a) / b: {res['collision_reduction']:+.1%}")
    if "oracle" in res:
        lines.append(f"  gap to the oracle closed (b - a) / (b - oracle): {res['gap_closed']:+.1%}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", help="per-episode file of agent a (agents.evaluate --per-episode)")
    ap.add_argument("b", help="per-episode file of agent b, the reference (e.g. ppo_past)")
    ap.add_argument("--oracle", default=None, help="per-episode file of the oracle agent, for the gap closed")
    ap.add_argument("--json", default=None, help="also write the comparison here")
    args = ap.parse_args(argv)
    res = compare(load_episodes(args.a), load_episodes(args.b), load_episodes(args.oracle) if args.oracle else None)
    names = [Path(p).name.removesuffix(".json").removesuffix(".episodes") for p in (args.a, args.b, args.oracle or "oracle")]
    print(report(res, names))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
