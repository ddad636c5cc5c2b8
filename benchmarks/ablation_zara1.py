"""The zara1 masking ablation: each row's val-selected checkpoint on every zara1 test window.

    python -m crowdmac.schedule --root runs/queue --ablation --ft-samples 8000   # train the rows
    python benchmarks/ablation_zara1.py --root runs/queue                       # this table

The rows start from ROOT/sim/best.pt, so ROOT is the schedule root whose sim stage has run.

Rows (crowdmac/schedule.py ``ABLATION``): future-only masking (observed tokens never masked),
+ TM (temporal-aware ratio, uniform selection), + DM (density-aware selection, fixed ratio), TDM,
TDM + multi-task. Clean inputs and 30% iid misses on the inputs (targets clean), paper metric.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROWS = {"future_only": "future-only masking", "tm": "+ TM", "dm": "+ DM", "tdm": "TDM",
        "tdm_multitask": "TDM + multi-task"}


def main() -> None:
    import torch

    from crowdmac.data import eth_ucy_dataset
    from crowdmac.evaluate import copy_last, evaluate_fns
    from crowdmac.forecaster import CrowdMACForecaster, load_checkpoint_model

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", default="runs/abl")
    ap.add_argument("--miss-rate", type=float, default=0.3)
    ap.add_argument("--json", default=None, help="also write the rows here")
    a = ap.parse_args()
    torch.set_num_threads(1)
    sets = {"clean": eth_ucy_dataset("zara1", "test"),
            "missed": eth_ucy_dataset("zara1", "test", miss_rate=a.miss_rate, seed=0)}
    rows = []
    fns = {"copy-last": copy_last}
    for key in ROWS:
        ck = Path(a.root) / f"ab_{key}" / "best.pt"
        if ck.exists():
            fns[key] = CrowdMACForecaster(load_checkpoint_model(ck).eval()).forecast_tensor
        else:
            print(f"skip {key}: {ck} not found")
    res = {name: evaluate_fns(fns, ds) for name, ds in sets.items()}
    print(f"| zara1 test (all windows) | AD / FD | AD / FD, {a.miss_rate:.0%} misses | rise in AD |")
    print("|---|---|---|---|")
    for key in fns:
        (ad, fd), (adm, fdm) = res["clean"][key], res["missed"][key]
        label = ROWS.get(key, key)
        print(f"| {label} | {ad:.3f} / {fd:.3f} | {adm:.3f} / {fdm:.3f} | {100 * (adm / ad - 1):+.0f}% |")
        rows.append({"row": key, "ad": ad, "fd": fd, "ad_missed": adm, "fd_missed": fdm})
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
