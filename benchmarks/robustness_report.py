"""Tables and plots of the robustness benchmark's records (kept apart so tests can use them)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

ORDER = ("crowdmac", "crowdmac_refined", "crowdmac_tracks", "crowdmac_tracks_dropouts", "crowdmac_tracks_online", "crowdmac_nomask", "convlstm", "pdfn_st", "constant_velocity",
         "constant_velocity_coast", "constant_velocity_online", "social_force", "social_force_fit", "flow", "mean", "persistence")


def slope(rates, values) -> float:
    """Least-squares slope of ``values`` against ``rates``."""
    r = np.asarray(rates, dtype=float)
    v = np.asarray(values, dtype=float)
    if len(r) < 2:
        return float("nan")
    return float(np.polyfit(r, v, 1)[0])


def _groups(records):
    """(dataset, mode) -> forecaster -> rate -> list of (ad, fd) over scenes."""
    g: dict = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    for rec in records:
        g[(rec["dataset"], rec["miss_mode"])][rec["forecaster"]][rec["miss_rate"]].append((rec["ad_js"], rec["fd_js"]))
    return g


def _sorted_names(names):
    return sorted(names, key=lambda n: (ORDER.index(n) if n in ORDER else len(ORDER), n))


def forecast_table(records: list[dict]) -> str:
    """Markdown: per (dataset, miss mode), AD_JS at each miss rate averaged over scenes, and the slope.

    A forecaster whose weights exist for only some scenes is labelled with them, and the same
    dataset is also tabulated on each such scene alone, so no average compares unlike sets.
    """
    lines = []
    partial = sorted({r["scene"] for r in records if r["forecaster"] in ("crowdmac_nomask", "convlstm")
                      and r["dataset"] == "eth_ucy"})
    for scene in partial:
        sub = [dict(r, miss_mode=f"{r['miss_mode']} ({scene} alone)") for r in records
               if r["dataset"] == "eth_ucy" and r["scene"] == scene]
        records = records + sub
    for (dataset, mode), by_f in sorted(_groups(records).items()):
        scenes = sorted({r["scene"] for r in records if r["dataset"] == dataset and r["miss_mode"] == mode})
        rates = sorted({rate for f in by_f.values() for rate in f})
        lines.append(f"### {dataset}, {mode} misses: AD_JS (mean over {', '.join(scenes)})\n")
        lines.append("| forecaster | " + " | ".join(f"{r:.1f}" for r in rates) + " | slope | FD_JS @0 |")
        lines.append("|---" * (len(rates) + 3) + "|")
        best = {r: min(np.mean([x[0] for x in by_f[f][r]]) for f in by_f if r in by_f[f]) for r in rates}
        covered = defaultdict(set)
        for r in records:
            if r["dataset"] == dataset and r["miss_mode"] == mode:
                covered[r["forecaster"]].add(r["scene"])
        for name in _sorted_names(by_f):
            ads = [np.mean([x[0] for x in by_f[name][r]]) for r in rates]
            cells = [f"**{a:.3f}**" if np.isclose(a, best[r]) else f"{a:.3f}" for a, r in zip(ads, rates)]
            fd0 = np.mean([x[1] for x in by_f[name][rates[0]]])
            label = name if covered[name] == set(scenes) else f"{name} ({', '.join(sorted(covered[name]))} only)"
            lines.append(f"| {label} | " + " | ".join(cells) + f" | {slope(rates, ads):+.3f} | {fd0:.3f} |")
        lines.append("")
    return "\n".join(lines)


def plot_forecast(records: list[dict], path: str | Path) -> None:
    """AD_JS against miss rate, one line per forecaster, one panel per (dataset, miss mode)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = _groups(records)
    keys = sorted(groups)
    # one colour per forecaster in every panel, and one legend for all: panels hold different sets
    # (ETH-UCY has no refinement heads but has crowdmac_nomask), so per-panel colour cycles would disagree
    names = sorted({name for by_f in groups.values() for name in by_f})
    if len(names) <= 20:  # tab20's ten hues first, then their light twins: neighbours in name order differ in hue
        palette = plt.get_cmap("tab20").colors
        palette = [palette[i] for i in (*range(0, 20, 2), *range(1, 20, 2))]
    else:
        palette = plt.get_cmap("turbo")(np.linspace(0, 1, len(names)))
    colours = dict(zip(names, palette))
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.8), squeeze=False)
    for ax, key in zip(axes[0], keys):
        by_f = groups[key]
        for name in _sorted_names(by_f):
            rates = sorted(by_f[name])
            ads = [np.mean([x[0] for x in by_f[name][r]]) for r in rates]
            style = dict(lw=2.5, marker="o") if name.startswith("crowdmac") else dict(lw=1.3, marker=".")
            ax.plot(rates, ads, label=name, color=colours[name], **style)
        ax.set_title(f"{key[0]} ({key[1]} misses)")
        ax.set_xlabel("miss-detection rate")
        ax.set_ylabel("AD_JS (lower is better)")
        ax.grid(alpha=0.3)
    handles = {}
    for ax in axes[0]:
        for line in ax.get_lines():
            handles.setdefault(line.get_label(), line)
    ordered = [n for n in names if n in handles]
    fig.legend([handles[n] for n in ordered], ordered, fontsize=8, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")  # the legend stands right of the panels
    plt.close(fig)
