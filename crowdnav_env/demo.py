"""A short demo: one go-to-goal episode to a GIF, and (``--frames-dir``) one rendered frame per scenario.

``python -m crowdnav_env.demo --out demo.gif [--scenario crossing] [--miss-rate 0.3] [--frames-dir docs]``

The README's animation of planners side by side comes from ``agents.demo`` instead.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import crowdnav_env  # noqa: F401  (registers CrowdNav-v0)
from crowdnav_env.rendering import record_episode
from crowdnav_env.scenarios import SCENARIOS


def go_to_goal(obs: dict) -> np.ndarray:
    """Head straight for the goal at full speed: no avoidance (the `straight` baseline)."""
    g = obs["robot"][:2]
    return (g / max(1e-6, float(np.hypot(*g)))).astype(np.float32)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="demo.gif", help="episode video (.gif or .mp4)")
    p.add_argument("--scenario", default="crossing", choices=sorted(SCENARIOS))
    p.add_argument("--miss-rate", type=float, default=0.3)
    p.add_argument("--forecaster", default="oracle", help="forecast shown as contours")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--frames-dir", default=None, help="also write one PNG per scenario here")
    args = p.parse_args(argv)
    env = gym.make("CrowdNav-v0", scenario=args.scenario, miss_rate=args.miss_rate, forecaster=args.forecaster,
                   render_mode="rgb_array")
    info = record_episode(env, go_to_goal, args.out, seed=args.seed)
    print(f"wrote {args.out}: {info}")
    if args.frames_dir:
        out = Path(args.frames_dir)
        out.mkdir(parents=True, exist_ok=True)
        for name in SCENARIOS:
            env = gym.make("CrowdNav-v0", scenario=name, miss_rate=args.miss_rate, forecaster=args.forecaster,
                           render_mode="rgb_array")
            obs, _ = env.reset(seed=args.seed)
            for _ in range(6):
                obs, *_ = env.step(go_to_goal(obs))
            path = out / f"scenario_{name}.png"
            cv2.imwrite(str(path), cv2.cvtColor(env.render(), cv2.COLOR_RGB2BGR))
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
