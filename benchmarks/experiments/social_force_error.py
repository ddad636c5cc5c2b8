"""Where a trajectory forecast's error comes from: per-person position error 0.4-4.8 s ahead.

    python benchmarks/experiments/social_force_error.py [--crowds 40]

Simulated ``crossing`` crowds without misses; every 3rd frame from 10 to 44, each person who has
been in view for the 8 observed frames and keeps their goal for the next 12 (nobody respawns).
Rows, from the detections only (the forecasters' own tracks) down to the simulator's hidden state:

* ``constant_velocity``, ``social_force`` and ``social_force_fit`` (desired velocities solved from
  the update, ``crowdnav_env.social_force_fit``) on the tracks of ``SocialForceForecaster.tracks``;
* from the true positions (perfect tracks): constant velocity over the last frame;
  ``SocialForceForecaster.future_positions`` heading where the person heads now, and heading along
  their 8-frame mean velocity; the simulator's update with each person's true goal and preferred
  speed.

Then, for the people on the tracks, how far each estimate of where they are going (their mean
velocity; the one solved from the crowd model) is from the direction to their true goal and from
their true preferred speed.

Why: it says which unknown is worth estimating better. The numbers quoted in
``crowdnav_env.social_force_forecast.SocialForceForecaster`` and ``crowdnav_env.social_force_fit``
come from this script.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from crowdnav_env.social_force_fit import SocialForceFitForecaster  # noqa: E402
from crowdnav_env.social_force_forecast import SocialForceForecaster  # noqa: E402
from crowdnav_env.density import WorldGrid  # noqa: E402
from crowdnav_env.scenarios import PED_RADIUS_M, SCENARIOS  # noqa: E402
from crowdnav_env.simulation import FRAME_S, SUBSTEP_S, SUBSTEPS_PER_FRAME, CrowdSimulation  # noqa: E402
from crowdnav_env.social_force import rollout_positions  # noqa: E402

LEADS = (0, 3, 7, 11)  # future frame indices: 0.4, 1.6, 3.2, 4.8 s


def true_goal_rollout(pos: np.ndarray, vel: np.ndarray, goal: np.ndarray, v_pref: np.ndarray) -> np.ndarray:
    """The simulator's own update from (pos m, vel m/s) with everyone's true goal (m) and preferred
    speed (m/s), without contacts: ``(12, N, 2)`` m."""
    out = np.empty((12, len(pos), 2))
    rollout_positions(pos, vel, goal, v_pref, np.zeros((0, 4)), PED_RADIUS_M, SUBSTEP_S, SUBSTEPS_PER_FRAME, out)
    return out


def errors(crowds: int) -> dict[str, np.ndarray]:
    """Per row of the module docstring, the position errors ``(12, people)`` in metres."""
    return measure(crowds)[0]


def record_crossing(seed: int, frames: int = 60) -> tuple[CrowdSimulation, list, list, list]:
    """A simulated ``crossing`` crowd of 20 (``seed``) run for ``frames`` frames: the simulation and,
    per frame, everyone's positions (m), goals (m) and whether they are in the arena."""
    sim = CrowdSimulation(SCENARIOS["crossing"](), 20, np.random.default_rng(seed), np.array([6.5, -6.5]),
                          np.array([-6.5, 6.5]))
    pos, goal, act = [], [], []
    for _ in range(frames):
        sim.step_frame()
        pos.append(sim.pos.copy())
        goal.append(sim.goal.copy())
        act.append(sim.active.copy())
    return sim, pos, goal, act


def desired_error(desired_px: np.ndarray, to_goal_m: np.ndarray, v_pref_mps: np.ndarray,
                  grid: WorldGrid) -> np.ndarray:
    """``(2, people)``: the angle (degrees) between a desired velocity (px/frame) and the direction to
    the true goal (m), and its speed's error (m/s) against the true preferred speed."""
    w = desired_px * np.array([1.0, -1.0]) * grid.resolution_m / FRAME_S  # m/s, the v axis points down
    angle = np.angle(np.exp(1j * (np.arctan2(w[:, 1], w[:, 0]) - np.arctan2(to_goal_m[:, 1], to_goal_m[:, 0]))))
    return np.stack([np.degrees(np.abs(angle)), np.abs(np.hypot(w[:, 0], w[:, 1]) - v_pref_mps)])


def measure(crowds: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """:func:`errors`, and for the two estimates of where each tracked person is going (their mean
    velocity, ``social_force``; solved from the crowd model, ``social_force_fit``) the direction and
    speed errors ``(2, people)`` of :func:`desired_error`."""
    grid, sf, fit = WorldGrid(), SocialForceForecaster(), SocialForceFitForecaster()
    ahead = np.arange(1, 13)[:, None, None]
    out: dict[str, list[np.ndarray]] = {}
    desired: dict[str, list[np.ndarray]] = {}
    for seed in range(crowds):
        sim, pos, goal, act = record_crossing(seed)
        for t in range(10, 45, 3):
            who = np.array([i for i in range(sim.n) if all(act[t + f][i] and np.allclose(goal[t + f][i], goal[t][i])
                                                           for f in range(-7, 13))], dtype=np.int64)
            truth = np.stack([pos[t + f][who] for f in range(1, 13)])  # (12, n, 2) m
            frames = [grid.world_to_px(pos[k][act[k]]) for k in range(t - 7, t + 1)]
            tp, tv, _ = sf.tracks(frames)  # no misses: the first rows are the last frame's people, in order
            rows = np.searchsorted(np.flatnonzero(act[t]), who)
            want = sf.desired_velocities(frames, tp, tv)
            p = pos[t][who]
            v_last = (pos[t][who] - pos[t - 1][who]) / FRAME_S  # m/s
            v_mean = (pos[t][who] - pos[t - 7][who]) / (7 * FRAME_S)
            p_px = grid.world_to_px(p)
            last_px, mean_px = (v * np.array([1.0, -1.0]) * FRAME_S / grid.resolution_m for v in (v_last, v_mean))
            preds = {
                "constant_velocity (tracks)": grid.px_to_world(tp[rows][None] + ahead * tv[rows][None]),
                "social_force (tracks)": grid.px_to_world(sf.future_positions(tp, tv, want)[:, rows]),
                "social_force_fit (tracks)": grid.px_to_world(fit.move(frames, tp, tv)[:, rows]),
                "true positions: constant velocity": p[None] + ahead * v_last[None] * FRAME_S,
                "true positions: social force, heading now": grid.px_to_world(sf.future_positions(p_px, last_px)),
                "true positions: social force, 8-frame mean heading": grid.px_to_world(
                    sf.future_positions(p_px, last_px, mean_px)),
                "true positions: social force, true goal and speed": true_goal_rollout(p, v_last, goal[t][who],
                                                                                        sim.v_pref[who]),
            }
            for name, q in preds.items():
                out.setdefault(name, []).append(np.hypot(*(q - truth).transpose(2, 0, 1)))  # (12, n)
            for name, w in (("mean velocity (social_force)", want[rows]),
                            ("solved from the model (social_force_fit)", fit.inferred_desired(frames, tp, tv)[0][rows])):
                desired.setdefault(name, []).append(desired_error(w, goal[t][who] - p, sim.v_pref[who], grid))
    return ({name: np.concatenate(e, axis=1) for name, e in out.items()},
            {name: np.concatenate(e, axis=1) for name, e in desired.items()})


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--crowds", type=int, default=40, help="simulated crowds (seeds 0..N-1)")
    a = ap.parse_args(argv)
    if a.crowds < 1:
        ap.error("--crowds must be >= 1")
    errs, desired = measure(a.crowds)
    n = next(iter(errs.values())).shape[1]
    print(f"mean position error (m) of {n} person forecasts, {a.crowds} crowds, no misses")
    print(f"{'':55s} " + " ".join(f"{0.4 * (f + 1):5.1f} s" for f in LEADS))
    for name, e in errs.items():
        print(f"{name:55s} " + " ".join(f"{e[f].mean():7.3f}" for f in LEADS))
    print("where the tracked people are going, against their true goal and preferred speed (mean error)")
    for name, e in desired.items():
        print(f"{name:55s} direction {e[0].mean():5.2f} deg, speed {e[1].mean():.3f} m/s")


if __name__ == "__main__":
    main()
