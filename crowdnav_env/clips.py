"""Crowd trajectories without a robot: the simulated training data for density forecasters.

CrowdMAC's ``sim`` weights are trained on clips from here, rasterised by the same
:class:`~crowdnav_env.density.WorldGrid` the env uses, so the forecaster sees at training time
exactly the kind of maps the env shows.
"""

from __future__ import annotations

import numpy as np

from .replay import ReplayCrowd
from .scenarios import SCENARIOS, make_scenario
from .simulation import CrowdSimulation

WARMUP_FRAMES = 10  # frames simulated and dropped so the clip starts in a moving crowd


def simulate_frames(scenario: str, num_frames: int, seed: int, num_pedestrians: int | None = None,
                    replay_scene: str = "zara1") -> list[np.ndarray]:
    """True pedestrian positions ``(N_t, 2)`` (metres, arena centred on 0), one array per 0.4 s frame.

    The crowd evolves exactly as in ``CrowdNav-v0`` with the default invisible robot (which does not
    affect it). ``seed`` fixes everything.
    """
    return simulate_tracks(scenario, num_frames, seed, num_pedestrians, replay_scene)[0]


def simulate_tracks(scenario: str, num_frames: int, seed: int, num_pedestrians: int | None = None,
                    replay_scene: str = "zara1") -> tuple[list[np.ndarray], list[np.ndarray]]:
    """:func:`simulate_frames` and, per frame, each position's identity ``(N_t,)`` int: the crowd's
    slot, the unit the env's ``track`` miss-detection keeps a dropout on (a respawned pedestrian
    keeps their slot, as in the env). Why: persistent dropouts need to know who is who."""
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; valid choices: {sorted(SCENARIOS)}")
    if num_frames < 1:
        raise ValueError(f"num_frames must be >= 1; got {num_frames}")
    rng = np.random.default_rng(seed)
    sc = make_scenario(scenario)
    if sc.is_replay:
        crowd = ReplayCrowd(replay_scene, rng, min_frames=num_frames + WARMUP_FRAMES)
    else:
        n = sc.default_num_pedestrians if num_pedestrians is None else int(num_pedestrians)
        start, goal = sc.robot_start_goal(rng)
        crowd = CrowdSimulation(sc, n, rng, start, goal)
    frames, ids = [], []
    for t in range(WARMUP_FRAMES + num_frames):
        if t >= WARMUP_FRAMES:
            frames.append(crowd.pos[crowd.active].copy())
            ids.append(np.flatnonzero(crowd.active))
        crowd.step_frame(None)
    return frames, ids
