"""Paired comparison of two evaluated agents from their per-episode files (issue 5's check).

    python -m agents.evaluate --agent ppo_crowdmac_tracks --miss-rate 0.3 --per-episode a.json
    python -m agents.evaluate --agent ppo_past --miss-rate 0.3 --per-episode b.json
    python -m agents.evaluate --agent ppo_oracle --miss-rate 0.3 --per-episode o.json
    python -m agents.compare a.json b.json --oracle o.json
    python -m agents.compare a_s0.json b_s0.json a_s1.json b_s1.json   # per seed, then pooled
    python -m agents.compare --records docs/records/navigation_500.json \
        ppo_crowdmac_tracks_s0:0.3 ppo_past_s0:0.3 --oracle ppo_oracle_s0:0.3   # the committed records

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
        if not isinstance(e["seed"], int) or isinstance(e["seed"], bool):
            raise ValueError(f"{path}: record {i} has seed {e['seed']!r}; seeds are integers")
        if e["outcome"] not in OUTCOMES:
            raise ValueError(f"{path}: record {i} has outcome {e['outcome']!r}; valid: {list(OUTCOMES)}")
    seeds = [e["seed"] for e in eps]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{path}: {len(seeds) - len(set(seeds))} seeds appear twice")
    return eps


# the one-letter outcome codes of a records file's ``outcomes`` string (scripts/collect_navigation_records.py)
OUTCOME_CODES = {"S": "success", "C": "collision", "T": "timeout"}


def record_key(rec: dict[str, Any]) -> str:
    """A records entry's name for ``--records``: ``AGENT[_sSEED]:MISS_RATE`` (``ppo_past_s0:0.3``)."""
    seed = rec.get("training_seed")
    return f"{rec['agent']}{'' if seed is None else f'_s{seed}'}:{rec['miss_rate']:g}"


def episodes_from_records(path: str | Path, spec: str) -> list[dict[str, Any]]:
    """``AGENT[_sSEED]:MISS_RATE`` in a records file (``docs/records/navigation_500.json``, written by
    ``scripts/collect_navigation_records.py``) -> that evaluation's per-episode records (seed,
    outcome, steps), checked as ``load_episodes`` checks a ``--per-episode`` file."""
    path = Path(path)
    name, sep, rate = spec.rpartition(":")
    if not sep or not name:
        raise ValueError(f"{spec!r}: expected AGENT[_sSEED]:MISS_RATE, e.g. ppo_past_s0:0.3")
    try:
        spec_key = f"{name}:{float(rate):g}"
    except ValueError:
        raise ValueError(f"{spec!r}: miss rate {rate!r} is not a number") from None
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not JSON ({e})") from None
    recs = doc.get("records") if isinstance(doc, dict) else None
    if not isinstance(recs, list) or not all(isinstance(r, dict) and {"agent", "miss_rate"} <= set(r) for r in recs):
        raise ValueError(f"{path}: not a records file (expected {{'records': [{{'agent': ..., 'miss_rate': ...}}, ...]}})")
    hits = [r for r in recs if record_key(r) == spec_key]  # the same key both ways: it round-trips
    if len(hits) != 1:
        if hits:
            raise ValueError(f"{path}: {len(hits)} records are {spec_key!r}")
        have = ", ".join(sorted(record_key(r) for r in recs))
        raise ValueError(f"{path}: no record {spec_key!r}; there are: {have}")
    rec = hits[0]
    outcomes, steps = rec.get("outcomes"), rec.get("steps")
    if not isinstance(outcomes, str) or not isinstance(steps, list) or len(outcomes) != len(steps) or not steps:
        raise ValueError(f"{path}: record {spec_key!r} needs an 'outcomes' string and a 'steps' list of one length")
    if set(outcomes) - set(OUTCOME_CODES):
        raise ValueError(f"{path}: record {spec_key!r} has outcome codes {sorted(set(outcomes) - set(OUTCOME_CODES))}; "
                         f"valid: {sorted(OUTCOME_CODES)}")
    first = int(rec.get("first_seed", 1000))
    return [{"seed": first + i, "outcome": OUTCOME_CODES[c], "steps": int(n)}
            for i, (c, n) in enumerate(zip(outcomes, steps))]


def _by_seed(eps: list[dict[str, Any]]) -> dict[int, dict[str, Any]]:
    return {int(e["seed"]): e for e in eps}


def _rates(eps: list[dict[str, Any]]) -> dict[str, float]:
    out = {f"{o}_rate": float(np.mean([e["outcome"] == o for e in eps])) for o in OUTCOMES}
    nav = [e["steps"] * FRAME_S for e in eps if e["outcome"] == "success"]
    out["nav_time_s"] = float(np.mean(nav)) if nav else math.nan
    return out


def _reduction_and_gap(ca: float, cb: float, co: float | None) -> tuple[float, float]:
    """(b - a) / b and (b - a) / (b - oracle) for collision rates; NaN where the denominator is not positive."""
    reduction = (cb - ca) / cb if cb > 0 else math.nan
    gap = (cb - ca) / (cb - co) if co is not None and cb > co else math.nan
    return reduction, gap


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
    if eps_oracle is not None:
        o = _by_seed(eps_oracle)
        if set(o) != set(a):
            raise ValueError(f"the oracle run is not paired with the others: {len(set(o) ^ set(a))} seeds differ")
        res["oracle"] = _rates([o[s] for s in seeds])
    res["collision_reduction"], res["gap_closed"] = _reduction_and_gap(
        res["a"]["collision_rate"], res["b"]["collision_rate"], res.get("oracle", {}).get("collision_rate"))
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


def pooled(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Several paired comparisons (e.g. one per training seed) as one: the discordant counts are
    summed and tested with the same exact McNemar (under the null each discordant seed of every
    comparison is a fair coin), the rates are over all their episodes."""
    n = sum(r["n"] for r in results)
    out: dict[str, Any] = {"n": n, "comparisons": len(results)}
    for key in ("a", "b", "oracle"):
        if all(key in r for r in results):
            out[key] = {f"{o}_rate": sum(r[key][f"{o}_rate"] * r["n"] for r in results) / n for o in OUTCOMES}
            arrived = [r[key]["success_rate"] * r["n"] for r in results]  # successes per comparison
            out[key]["nav_time_s"] = (sum(w * r[key]["nav_time_s"] for w, r in zip(arrived, results) if w) / sum(arrived)
                                      if sum(arrived) else math.nan)  # the mean over every successful episode
    for key in ("collisions", "successes"):
        a_only, b_only = sum(r[key]["a_only"] for r in results), sum(r[key]["b_only"] for r in results)
        out[key] = mcnemar_exact([True] * a_only + [False] * b_only, [False] * a_only + [True] * b_only)
    out["collision_reduction"], out["gap_closed"] = _reduction_and_gap(
        out["a"]["collision_rate"], out["b"]["collision_rate"], out.get("oracle", {}).get("collision_rate"))
    return out


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+", metavar="A B",
                    help="per-episode files (agents.evaluate --per-episode) in pairs: agent a, then its reference b "
                         "(e.g. ppo_past); several pairs (one per training seed) are also pooled")
    ap.add_argument("--oracle", nargs="*", default=[], help="the oracle's per-episode file for each pair, for the gap closed")
    ap.add_argument("--json", default=None, help="also write the comparison here")
    ap.add_argument("--records", default=None,
                    help="read AGENT[_sSEED]:MISS_RATE entries of this records file instead of per-episode files "
                         "(docs/records/navigation_500.json: the README's 500-episode evaluations)")
    args = ap.parse_args(argv)
    if len(args.files) % 2:
        ap.error(f"files come in pairs (a b); got {len(args.files)}")
    pairs = list(zip(args.files[::2], args.files[1::2]))
    if args.oracle and len(args.oracle) != len(pairs):
        ap.error(f"--oracle needs one file per pair: {len(pairs)} pairs, {len(args.oracle)} oracle files")
    oracles = args.oracle or [None] * len(pairs)

    def load(f: str) -> list[dict[str, Any]]:
        try:
            return episodes_from_records(args.records, f) if args.records else load_episodes(f)
        except (ValueError, OSError) as e:  # a bad file or entry: a one-line CLI error, not a traceback
            ap.error(str(e))

    results = []
    for (a, b), o in zip(pairs, oracles):
        try:
            res = compare(load(a), load(b), load(o) if o else None)
        except ValueError as e:  # runs that are not paired
            ap.error(f"{a} against {b}: {e}")
        names = [f if args.records else Path(f).name.removesuffix(".json").removesuffix(".episodes")
                 for f in (a, b, o or "oracle")]
        print(report(res, names))
        results.append(res)
    out = {"pairs": results, "pooled": pooled(results) if len(results) > 1 else None}
    if out["pooled"] is not None:
        print(report(out["pooled"], ("a (pooled)", "b (pooled)", "oracle (pooled)")).replace(
            "paired episodes", f"paired episodes pooled over {len(results)} comparisons"))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
