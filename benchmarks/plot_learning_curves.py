"""Learning curves of the shipped CrowdMAC weights: validation AD_JS against samples seen.

``python benchmarks/plot_learning_curves.py [--runs runs/queue] [--out docs/crowdmac_learning_curves.png]``
copies each stage's ``log.csv`` to ``docs/curves/`` (so the figure can be rebuilt from the
repository) and plots every stage with its copy-last level on the same validation windows.
"""

from __future__ import annotations

import argparse
import csv
import shutil
from pathlib import Path


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", nargs="+", default=["runs/queue", "runs/convlstm"])
    p.add_argument("--curves", default="docs/curves")
    p.add_argument("--out", default="docs/crowdmac_learning_curves.png")
    args = p.parse_args(argv)
    curves = Path(args.curves)
    curves.mkdir(parents=True, exist_ok=True)
    for root in args.runs:
        for log in sorted(Path(root).glob("*/log.csv")):
            shutil.copyfile(log, curves / f"{Path(root).name}_{log.parent.name}.csv")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = sorted(curves.glob("*.csv"))
    # two panels: the simulated-clip stages, and the ETH-UCY fine-tunes (+ crossing diagnostics)
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    colours = plt.cm.tab20.colors  # 20 distinct colours: one per curve, not the default 10-cycle
    for ax, title, pick in ((axes[0], "simulated CrowdNav-v0 clips", lambda n: "sim" in n),
                            (axes[1], "ETH-UCY fine-tunes, crossing diagnostics", lambda n: "sim" not in n)):
        for i, f in enumerate(x for x in files if pick(x.stem)):
            rows = [r for r in csv.DictReader(f.open()) if r.get("val_ad_js")]
            if not rows:
                continue
            x = [int(r["samples_seen"]) for r in rows]
            y = [float(r["val_ad_js"]) for r in rows]
            line, = ax.plot(x, y, marker="o", ms=3, label=f.stem, color=colours[i % len(colours)])
            if rows[0].get("val_copy_last_ad"):
                ax.axhline(float(rows[0]["val_copy_last_ad"]), color=line.get_color(), ls=":", lw=1)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("training samples seen (this stage)")
        ax.set_ylabel("validation AD_JS (dotted: copy-last)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5, ncol=2)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out} from {len(files)} curves in {curves}")


if __name__ == "__main__":
    main()
