"""Vendor the ETH-UCY test recordings (metres) into crowdnav_env/data/eth_ucy_m.npz for the replay.

Run once by a maintainer: `python scripts/vendor_eth_ucy_m.py ../shared/data/eth_ucy`. ETH uses the
rebuilt true-2.5 fps file (the standard one steps 0.667 s, DESIGN §8), so replay runs at real speed.
"""

import sys
from pathlib import Path

import numpy as np

SOURCES = {
    "eth": ["eth/variant_true_2.5fps/biwi_eth_2.5fps.txt"],
    "hotel": ["hotel/test/biwi_hotel.txt"],
    "univ": ["univ/test/students001.txt", "univ/test/students003.txt"],
    "zara1": ["zara1/test/crowds_zara01.txt"],
    "zara2": ["zara2/test/crowds_zara02.txt"],
}


def main(root: str) -> None:
    out = {}
    for scene, files in SOURCES.items():
        for k, rel in enumerate(files):
            raw = np.loadtxt(Path(root) / rel, dtype=np.float64)
            frames = np.unique(raw[:, 0])
            step = np.median(np.diff(frames))
            key = scene if len(files) == 1 else f"{scene}{k}"
            out[f"{key}/frame"] = np.round((raw[:, 0] - frames[0]) / step).astype(np.int32)
            out[f"{key}/ped"] = raw[:, 1].astype(np.int32)
            out[f"{key}/xy"] = raw[:, 2:4].astype(np.float32)
    dest = Path(__file__).resolve().parents[1] / "crowdnav_env" / "data" / "eth_ucy_m.npz"
    np.savez_compressed(dest, **out)
    print(f"wrote {dest} ({dest.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "../shared/data/eth_ucy")
