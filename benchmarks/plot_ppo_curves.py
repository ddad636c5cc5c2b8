"""PPO learning curves: validation collision and success rates against training steps.

``python benchmarks/plot_ppo_curves.py --runs NAME=DIR ... [--out docs/ppo_learning_curves.png]``
copies each run's ``evaluations.jsonl`` (written by ``agents.train``) to ``docs/curves/ppo/<NAME>.jsonl``
(NAME with anything but letters, digits, ``.`` and ``-`` turned into ``_``),
so the figure can be rebuilt from the repository (``--runs NAME=docs/curves/ppo/NAME.jsonl`` works
too), and plots them. Why a running mean: each point is 50-100 validation episodes, so a single
point's rate has a standard error of ~6 points; the thin line is the raw validation, the thick one
the mean over ``--window`` consecutive checks.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
from pathlib import Path

import numpy as np


def read_curve(path: Path) -> dict[str, np.ndarray]:
    """``evaluations.jsonl`` (or a copy) -> arrays of timesteps, collision and success rates, sorted by step."""
    rows = []
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            r = json.loads(line)
            rows.append((int(r["timesteps"]), float(r["collision_rate"]), float(r["success_rate"])))
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{path}:{i}: not a validation record ({exc})") from None
    if not rows:
        raise ValueError(f"{path}: no validation records")
    rows.sort()
    steps, coll, succ = (np.asarray(c) for c in zip(*rows))
    return {"timesteps": steps, "collision_rate": coll, "success_rate": succ}


def running_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Mean over the last ``window`` values (fewer at the start)."""
    c = np.cumsum(np.insert(np.asarray(x, dtype=np.float64), 0, 0.0))
    n = np.minimum(np.arange(1, len(x) + 1), window)
    return (c[1:] - c[np.arange(1, len(x) + 1) - n]) / n


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", nargs="+", required=True, metavar="NAME=DIR",
                   help="label=run directory (with evaluations.jsonl) or label=.jsonl file")
    p.add_argument("--curves", default="docs/curves/ppo", help="where the jsonl copies go")
    p.add_argument("--out", default="docs/ppo_learning_curves.png")
    p.add_argument("--window", type=int, default=5, help="checks in the running mean")
    p.add_argument("--title", default="PPO validation (seeds 0-49, miss 0.3)")
    args = p.parse_args(argv)
    curves = Path(args.curves)
    curves.mkdir(parents=True, exist_ok=True)
    named = {}
    for spec in args.runs:
        name, sep, src = spec.partition("=")
        if not sep or not name:
            raise SystemExit(f"--runs {spec!r}: expected NAME=DIR")
        src = Path(src)
        log = src / "evaluations.jsonl" if src.is_dir() else src
        if not log.exists():
            raise SystemExit(f"--runs {spec!r}: no {log}")
        dst = curves / (re.sub(r"[^A-Za-z0-9.-]+", "_", name).strip("_") + ".jsonl")
        if log.resolve() != dst.resolve():
            shutil.copyfile(log, dst)
        named[name] = read_curve(dst)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4), sharex=True)
    colours = plt.cm.tab10.colors
    for i, (name, c) in enumerate(named.items()):
        k = c["timesteps"] / 1000
        for ax, key in zip(axes, ("collision_rate", "success_rate")):
            ax.plot(k, c[key], color=colours[i % 10], alpha=0.3, lw=0.8)
            ax.plot(k, running_mean(c[key], args.window), color=colours[i % 10], lw=2, label=name)
    for ax, label in zip(axes, ("collision rate", "success rate")):
        ax.set_xlabel("training env-steps (thousands)")
        ax.set_ylabel(label)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{args.title}; thick: mean of {args.window} checks")
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out} ({len(named)} runs; curves in {curves})")


if __name__ == "__main__":
    main()
