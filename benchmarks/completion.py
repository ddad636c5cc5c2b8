"""Does ``CrowdMAC.complete()`` bring missed-detection maps closer to the true ones?

    python benchmarks/completion.py [--weights sim] [--miss-rate 0.3] [--episodes 40]

For CrowdNav-v0 resets on held-out seeds (1000 + i), compares JS(observed past maps, true past
maps) with JS(completed past maps, true past maps), paper metric (DESIGN §7), mean over every
(window, frame); also with ``keep_observed=False`` (the raw reconstruction).
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def measure(weights: str = "sim", miss_rate: float = 0.3, episodes: int = 40, scenario: str = "crossing",
            warmup_steps: int = 5) -> dict[str, float]:
    import torch

    import crowdmac
    from crowdmac.metrics import js_divergence
    from crowdnav_env import CrowdNavEnv

    torch.set_num_threads(1)
    f = crowdmac.load_pretrained(weights)
    env = CrowdNavEnv(scenario=scenario, miss_rate=miss_rate)
    observed, true = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=1000 + i)
        for _ in range(warmup_steps):  # a few steps in, so the robot has moved and the crowd mixed
            obs, *_ = env.step(np.zeros(2, np.float32))
        observed.append(obs["density"])
        true.append(env.true_density())
    obs_a, true_a = np.stack(observed), np.stack(true)
    res = {"weights": weights, "miss_rate": miss_rate, "episodes": episodes, "scenario": scenario,
           "js_observed": float(js_divergence(obs_a, true_a).mean()),
           "js_completed": float(js_divergence(f.complete(obs_a), true_a).mean()),
           "js_reconstruction": float(js_divergence(f.complete(obs_a, keep_observed=False), true_a).mean())}
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", default="sim")
    ap.add_argument("--miss-rate", type=float, default=0.3)
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--scenario", default="crossing")
    a = ap.parse_args()
    print(json.dumps(measure(a.weights, a.miss_rate, a.episodes, a.scenario), indent=1))


if __name__ == "__main__":
    main()
