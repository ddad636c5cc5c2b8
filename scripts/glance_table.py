"""The README's table at a glance, written from docs/records so that its numbers cannot drift.

    python scripts/glance_table.py            # print the Markdown table
    python scripts/glance_table.py --check    # exit 1 unless README.md contains it verbatim

Each row is one agent or planner on the 500 test episodes of ``crossing`` (seeds 1000-1499, ``iid``
misses), read from the records file named beside it. A learned agent trained from several seeds
shows the range over its shipped seeds.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RECORDS = ROOT / "docs/records"

# (what it is, agent, records file)
ROWS: list[tuple[str, str, str]] = [
    ("heads for the goal, avoids nobody", "straight", "navigation_500.json"),
    ("avoids the density seen now", "reactive", "navigation_500.json"),
    ("sampling MPC + constant velocity on the detections", "forecast_mpc_constant_velocity", "navigation_500.json"),
    ("sampling MPC + CrowdMAC (the paper's model, maps only)", "forecast_mpc", "navigation_500.json"),
    ("sampling MPC + CrowdMAC reading the coasting tracker", "forecast_mpc_crowdmac_tracks",
     "navigation_500.json"),
    ("sampling MPC + the online tracker, its caution tuned",
     "forecast_mpc_constant_velocity_online_tuned", "online_tracker_tuned.json"),
    ("the same tracks moved by the social force (the simulator's crowd model), its caution tuned",
     "forecast_mpc_social_force_fit_online_tuned", "social_force_online.json"),
    ("sampling MPC + the true future (oracle)", "forecast_mpc_oracle", "navigation_500.json"),
    ("CNN PPO on past maps", "ppo_past", "navigation_500.json"),
    ("CNN PPO on past maps + CrowdMAC reading the coasting tracker", "ppo_crowdmac_tracks",
     "navigation_500.json"),
    ("CNN PPO on past maps + the true future", "ppo_oracle", "navigation_500.json"),
    ("plan policy, imitation then PPO, on the current map held still", "dagger_ppo_plan_past",
     "plan_dagger_fp32.json"),
    ("the same on CrowdMAC reading the coasting tracker", "dagger_ppo_plan_crowdmac_tracks", "plan_dagger_fp32.json"),
    ("the same on the online tracker's forecast", "dagger_ppo_plan_constant_velocity_online", "dagger_online.json"),
    ("the same on those tracks moved by the social force", "dagger_ppo_plan_social_force_fit_online",
     "dagger_social_force_online.json"),
    ("the same on the true future", "dagger_ppo_plan_oracle", "plan_dagger_fp32.json"),
]
RATES = (0.0, 0.3)


def _load(file: str) -> list[dict]:
    path = RECORDS / file
    try:
        return json.loads(path.read_text())["records"]
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{path}: not a records file ({exc})") from None


def _records(recs: list[dict], file: str, agent: str, miss_rate: float) -> list[dict]:
    """``agent``'s shipped 500-episode records at iid ``miss_rate`` on the test seeds, by training seed."""
    path = RECORDS / file
    out = [r for r in recs if r["agent"] == agent and r["miss_rate"] == miss_rate and r["miss_mode"] == "iid"
           and r.get("first_seed", 1000) == 1000 and r["episodes"] == 500 and r.get("shipped", True)]
    if not out:
        raise ValueError(f"{path}: no shipped 500-episode record of {agent!r} at iid miss {miss_rate:g}")
    return sorted(out, key=lambda r: r.get("training_seed") or 0)


def _pct(values: list[float]) -> str:
    lo, hi = min(values), max(values)
    return f"{100 * lo:.1f}%" if lo == hi else f"{100 * lo:.1f}–{100 * hi:.1f}%"


def _training_seeds(file: str, agent: str, recs: list[dict]) -> list:
    """The training seeds of an agent's records at one miss rate; ValueError if one is listed twice."""
    seeds = [r.get("training_seed") for r in recs]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{RECORDS / file}: {agent!r} has two records of one training seed at one miss rate")
    return seeds


def table() -> str:
    """The Markdown table (header, separator, one line per :data:`ROWS` entry)."""
    header = ("agent or planner", "name", "training seeds", "collisions, miss 0", "collisions, miss 0.3",
              "arrivals, miss 0")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    loaded = {file: _load(file) for file in {file for _, _, file in ROWS}}  # each file read once
    for label, agent, file in ROWS:
        by_rate = {rate: _records(loaded[file], file, agent, rate) for rate in RATES}
        seeds = {rate: _training_seeds(file, agent, recs) for rate, recs in by_rate.items()}
        if len({tuple(s) for s in seeds.values()}) > 1:
            raise ValueError(f"{RECORDS / file}: {agent!r} has other training seeds at other miss rates: {seeds}")
        n = len(seeds[RATES[0]])
        cells = [_pct([r["collision_rate"] for r in by_rate[rate]]) for rate in RATES]
        arrivals = _pct([r["success_rate"] for r in by_rate[0.0]])
        lines.append(f"| {label} | `{agent}` | {n if n > 1 else '–'} | {cells[0]} | {cells[1]} | {arrivals} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 unless README.md contains the table verbatim")
    args = ap.parse_args(argv)
    text = table()
    if args.check:
        if text not in (ROOT / "README.md").read_text():
            print("README.md does not contain the table of scripts/glance_table.py; paste its output", file=sys.stderr)
            return 1
        return 0
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
