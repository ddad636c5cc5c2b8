"""Collision rate of every 500-episode evaluation, at miss rates 0 and 0.3, in one figure.

``python benchmarks/plot_navigation_records.py [--records docs/records/navigation_500.json]
[--out docs/records/navigation_500.png]``

One row per agent, planners first. Each training seed of a PPO agent is its own point, so seed to
seed spread is visible beside the 95% Wilson interval of each evaluation. The records come from
``scripts/collect_navigation_records.py``; the README's navigation table quotes the same numbers.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RATE_STYLE = {0.0: ("o", "#1f77b4", "miss 0"), 0.3: ("s", "#d62728", "miss 0.3")}


def agent_order(records: list[dict]) -> list[str]:
    """Planners, then PPO agents, each group sorted by mean collision rate at miss 0.3 (best on top)."""
    def mean_at(agent: str, rate: float) -> float:
        vals = [r["collision_rate"] for r in records if r["agent"] == agent and abs(r["miss_rate"] - rate) < 1e-9]
        return sum(vals) / len(vals) if vals else 1.0

    agents = sorted({r["agent"] for r in records})
    planners = sorted((a for a in agents if not a.startswith("ppo_")), key=lambda a: mean_at(a, 0.3))
    ppo = sorted((a for a in agents if a.startswith("ppo_")), key=lambda a: mean_at(a, 0.3))
    return planners + ppo


def plot(records: list[dict], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    order = agent_order(records)
    fig, ax = plt.subplots(figsize=(8.0, 0.36 * len(order) + 1.4))
    for rate, (marker, colour, label) in RATE_STYLE.items():
        first = True
        for row, agent in enumerate(order):
            recs = sorted((r for r in records if r["agent"] == agent and abs(r["miss_rate"] - rate) < 1e-9),
                          key=lambda r: r["training_seed"] or 0)
            for k, r in enumerate(recs):
                y = row + (-0.18 if rate == 0.0 else 0.18) + 0.08 * (k - (len(recs) - 1) / 2)
                lo, hi = r["collision_rate_ci"]
                ax.errorbar(100 * r["collision_rate"], y, xerr=[[100 * (r["collision_rate"] - lo)], [100 * (hi - r["collision_rate"])]],
                            fmt=marker, color=colour, ms=4, lw=1, capsize=2, label=label if first else None)
                first = False
    labels = []
    for agent in order:
        seeds = sorted({r["training_seed"] for r in records if r["agent"] == agent} - {None})
        shipped = all(r["shipped"] for r in records if r["agent"] == agent)
        labels.append(agent + (f" (seeds {', '.join(map(str, seeds))})" if seeds else "") + ("" if shipped else ", not shipped"))
    ax.set_yticks(range(len(order)), labels, fontsize=8)
    ax.invert_yaxis()
    n_planners = sum(not a.startswith("ppo_") for a in order)
    ax.axhline(n_planners - 0.5, color="0.6", lw=0.8)
    ax.set_xlim(0, 100)
    ax.set_xlabel("collision rate (%), 500 paired test episodes, 95% Wilson interval")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)  # the planners rows are empty there
    ax.set_title("CrowdNav-v0 crossing: planners (top) and PPO agents (bottom)", fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--records", default=str(ROOT / "docs/records/navigation_500.json"))
    ap.add_argument("--out", default=str(ROOT / "docs/records/navigation_500.png"))
    a = ap.parse_args(argv)
    records = json.loads(Path(a.records).read_text())["records"]
    print(f"wrote {plot(records, Path(a.out))}")


if __name__ == "__main__":
    main()
