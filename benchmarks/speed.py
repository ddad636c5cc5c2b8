"""Speed of the project's parts, measured on this machine, with ratios taken within one run.

``python benchmarks/speed.py [--part env|forecast|ppo|all] [--seconds S] [--json OUT]``

* env: steps/s of the default ``CrowdNav-v0`` without a forecaster; pedestrian-updates/s of the
  crowd at 60 and 200 pedestrians against JuPedSim 1.4 on the same agent count, the same 0.05 s
  update and the same 16 m square (agents circulate between waypoints so nobody leaves). One
  pedestrian-update = one pedestrian's behaviour *and* physics advanced by 0.05 s; our behaviour
  model runs at every physics substep, so both counts are the same.
* forecast: CrowdMAC forecasts/s at batch 1 and 16 and achieved FLOP/s against a plain matmul
  measured in the same run (needs torch; ``benchmarks/speed_forecast.py``).
* ppo: PPO training env-steps/s with CrowdMAC ``forecast`` observations (plain and refined, new
  crowds every episode, then crowd pools whose forecasts are remembered) against ``past`` ones,
  back to back in one process: the forecasting overhead (needs stable-baselines3; ~4 min). The same
  for the plan policy on CrowdMAC + tracker forecasts (``--plan-forecaster`` another), new crowds and
  the shipped agents' pool ratio (``--ppo-policy cnn|plans|both``).

Numbers depend on what else the machine is doing: the JSON records the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _timed(fn, seconds: float) -> tuple[int, float]:
    fn()  # warm-up (numba compilation, caches)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    return n, time.perf_counter() - t0


def env_steps_per_s(seconds: float) -> float:
    from crowdnav_env import CrowdNavEnv

    env = CrowdNavEnv()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (4096, 2))
    state = {"k": 0}

    def step():
        _, _, term, trunc, _ = env.step(actions[state["k"] % 4096])
        state["k"] += 1
        if term or trunc:
            env.reset()

    for _ in range(200):
        step()
    n, dt = _timed(step, seconds)
    return n / dt


def ours_ped_updates_per_s(n_peds: int, seconds: float) -> float:
    from crowdnav_env.scenarios import make_scenario
    from crowdnav_env.simulation import CrowdSimulation

    sc = make_scenario("plaza")  # random goals in the open square: everyone stays inside
    sim = CrowdSimulation(sc, n_peds, np.random.default_rng(0), *sc.robot_start_goal(np.random.default_rng(0)))
    n, dt = _timed(sim.step_frame, seconds)
    return n * sim.substeps * n_peds / dt


def jupedsim_ped_updates_per_s(n_peds: int, seconds: float, model: str = "cfsm") -> float:
    import jupedsim as jps
    from shapely import Polygon

    area = Polygon([(-8, -8), (8, -8), (8, 8), (-8, 8)])
    if model == "cfsm":
        sim = jps.Simulation(model=jps.CollisionFreeSpeedModel(), geometry=area, dt=0.05)
    else:
        sim = jps.Simulation(model=jps.SocialForceModel(), geometry=area, dt=0.05)
    corners = [(-6, -6), (6, -6), (6, 6), (-6, 6)]
    stages = [sim.add_waypoint_stage(c, 1.0) for c in corners]
    journey = jps.JourneyDescription(stages)
    for k, s in enumerate(stages):
        journey.set_transition_for_stage(s, jps.Transition.create_fixed_transition(stages[(k + 1) % 4]))
    jid = sim.add_journey(journey)
    positions = jps.distribute_by_number(polygon=Polygon([(-7.5, -7.5), (7.5, -7.5), (7.5, 7.5), (-7.5, 7.5)]),
                                         number_of_agents=n_peds, distance_to_agents=0.7,
                                         distance_to_polygon=0.3, seed=1)
    for k, p in enumerate(positions):
        stage = stages[k % 4]
        if model == "cfsm":
            params = jps.CollisionFreeSpeedModelAgentParameters(position=p, journey_id=jid, stage_id=stage,
                                                                 radius=0.3, desired_speed=1.2)
        else:
            params = jps.SocialForceModelAgentParameters(position=p, journey_id=jid, stage_id=stage, radius=0.3,
                                                         desired_speed=1.2)
        sim.add_agent(params)

    def frame():  # 8 iterations of 0.05 s, like one env step
        for _ in range(8):
            sim.iterate()

    frame()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        try:
            frame()
        except RuntimeError as exc:  # JuPedSim can push an agent out of the walkable area when dense
            print(f"  (JuPedSim {model} stopped after {n} frames: {exc}; rate over those frames)")
            break
        n += 1
    dt = time.perf_counter() - t0
    assert sim.agent_count() == n_peds, "agents left the square: the comparison would be inflated"
    return n * 8 * n_peds / dt


def env_part(seconds: float) -> dict:
    res = {"env_steps_per_s": env_steps_per_s(seconds)}
    print(f"CrowdNav-v0 default (crossing, 20 pedestrians, no forecaster): {res['env_steps_per_s']:,.0f} steps/s")
    for n in (20, 60, 200):
        ours = ours_ped_updates_per_s(n, seconds)
        row = {"ours": ours}
        try:
            for model in ("cfsm", "sfm"):
                row[f"jupedsim_{model}"] = jupedsim_ped_updates_per_s(n, seconds, model)
        except ImportError:
            print("  (jupedsim not installed: `make speed` or pip install -e '.[bench]')")
        res[f"ped_updates_per_s_{n}"] = row
        msg = f"{n:4d} pedestrians: ours {ours:,.0f} ped-updates/s"
        for model in ("cfsm", "sfm"):
            if f"jupedsim_{model}" in row:
                theirs = row[f"jupedsim_{model}"]
                msg += f" | JuPedSim {model.upper()} {theirs:,.0f} (ours/theirs {ours / theirs:.2f}x)"
        print(msg)
    return res


def main(argv: list[str] | None = None) -> None:
    from crowdnav_env.forecasters import FORECASTERS, forecast_every_arg

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--part", choices=["env", "forecast", "ppo", "all"], default="all")
    p.add_argument("--seconds", type=float, default=3.0, help="measuring time per figure")
    p.add_argument("--json", default=None, help="write the figures here")
    p.add_argument("--ppo-policy", choices=["cnn", "plans", "both"], default="both",
                   help="which policies the ppo part trains: the CNN, the plan policy, or both")
    p.add_argument("--plan-repeats", type=int, default=3,
                   help="rounds of past-obs / pooled forecast-obs runs of the plan policy (the median overhead)")
    p.add_argument("--plan-forecast-every", type=forecast_every_arg, nargs="+", default=[1],
                   help="with the plan policy, time the pooled forecast-obs runs with the forecaster run every K env "
                        "steps, for each K given (agents.train --forecast-every)")
    p.add_argument("--plan-forecast-between", default=None,
                   help="with --plan-forecast-every K > 1: also time each such K with this cheaper forecaster fused in "
                        "at the steps between (agents.train --forecast-between), e.g. constant_velocity_coast")
    p.add_argument("--plan-forecaster", default="crowdmac_tracks",
                   help="the plan policy's forecast obs: crowdmac_tracks (what ppo_plan_crowdmac_tracks trains on), or "
                        "any other forecaster name, e.g. constant_velocity_online (ppo_plan_constant_velocity_online)")
    p.add_argument("--plan-pools", type=int, nargs="+", default=[0, 4],
                   help="crowd pools of the plan policy's forecast-obs runs (0: a new crowd every episode)")
    p.add_argument("--plan-prefill", action="store_true",
                   help="also time each pooled run of the plan policy (each K, with and without the between "
                        "forecaster) with its forecasts computed up front in batches (agents.train --prefill-pool; "
                        "the prefill's seconds count)")
    args = p.parse_args(argv)
    if args.plan_forecast_between and max(args.plan_forecast_every) == 1:
        p.error("--plan-forecast-between is fused in at the steps between forecasts: give a --plan-forecast-every K > 1")
    if args.plan_forecaster not in FORECASTERS:
        p.error(f"--plan-forecaster {args.plan_forecaster!r}: unknown; valid: {sorted(FORECASTERS)}")
    if args.plan_prefill and not any(args.plan_pools):
        p.error("--plan-prefill forecasts a crowd pool up front: give a --plan-pools size > 0")
    out = {"load_average_1min": os.getloadavg()[0], "cpu_count": os.cpu_count()}
    if args.part in ("env", "all"):
        out["env"] = env_part(args.seconds)
    if args.part in ("forecast", "all"):
        try:
            from benchmarks.speed_forecast import forecast_part
        except ImportError as exc:
            print(f"forecast part unavailable: {exc}")
        else:
            out["forecast"] = forecast_part(args.seconds)
    if args.part in ("ppo", "all"):
        try:
            import stable_baselines3  # noqa: F401
        except ImportError as exc:
            print(f"ppo part unavailable: {exc}")
        else:
            from benchmarks.speed_forecast import ppo_part
            out["ppo"] = ppo_part(policies=("cnn", "plans") if args.ppo_policy == "both" else (args.ppo_policy,),
                                  plan_forecaster=args.plan_forecaster,
                                  plan_repeats=args.plan_repeats, plan_forecast_every=tuple(args.plan_forecast_every),
                                  plan_forecast_between=args.plan_forecast_between,
                                  plan_pools=tuple(args.plan_pools), plan_prefill=args.plan_prefill)
    print(f"(load average at start: {out['load_average_1min']:.2f} on {out['cpu_count']} cores)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
