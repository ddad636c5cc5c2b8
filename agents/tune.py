"""Grid-tune a planner's :class:`agents.planners.MPCParams` on validation seeds (never test seeds).

    python -m agents.tune --planner forecast_mpc --episodes 100 --miss-rates 0,0.3 \
        --grid '{"threshold": [0.25, 0.35, 0.5], "w_density": [0, 2]}' --out runs/agents/tune/mpc.jsonl

Why: a planner's safety margin interacts with how sharp its beliefs are. The shipped margins were
tuned on oracle forecasts, which are sharp; a learned forecaster's maps are a conditional mean
(blurred where the future is uncertain), so a person's forecast peak can sit below a threshold
tuned on sharp maps. Tuning each planner on validation seeds 0-99 keeps a comparison from
being decided by one planner's margin. Each line of ``--out`` is one (setting, miss rate); the
best setting (highest mean success over the miss rates, ties by fewer collisions) is printed.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np

from .evaluate import evaluate
from .planners import SamplingMPC, make_planner, with_params


def tune(planner: str, grid: dict[str, list], episodes: int = 100, miss_rates=(0.0, 0.3),
         out: str | None = None, memo_gb: float = 8.0, forecast_every: int | None = None,
         forecast_between: str | None = None) -> tuple[dict, list[dict]]:
    """Every setting of ``grid`` x miss rate on seeds 0..episodes-1 -> (best setting, all rows).

    A map forecaster is loaded once and remembered (:class:`MemoForecaster`, up to ``memo_gb``):
    the maps of a seed do not depend on the robot, so every setting after the first reuses the
    forecasts of the seeds' steps that an earlier setting reached. ``forecast_every`` /
    ``forecast_between``: the env's (:func:`agents.evaluate.evaluate`), so that a planner is tuned
    for the forecasts it will be run on; they are written into each row."""
    from crowdnav_env.forecasters import remembered, resolve_forecaster

    base = make_planner(planner)
    if not isinstance(base, SamplingMPC):
        raise ValueError(f"{planner!r} has no MPC parameters to tune")
    fc = None
    if base.forecaster is not None and base.forecaster != "oracle":
        fc = remembered(resolve_forecaster(base.forecaster), memo_gb)
    rows, scores = [], []
    for values in itertools.product(*grid.values()):
        # JSON has no tuples: a list value is a tuple field's value (speeds, switch_frames, lead_gain)
        change = {k: tuple(v) if isinstance(v, list) else v for k, v in zip(grid, values)}
        p = with_params(base, **change)
        per_rate = []
        for rate in miss_rates:
            t0 = time.perf_counter()
            r = evaluate(p, episodes, rate, seeds=range(episodes), forecaster=fc, progress=False,
                         forecast_every=forecast_every, forecast_between=forecast_between)
            rate_of = {"forecast_every": forecast_every, "forecast_between": forecast_between} if forecast_every else {}
            row = {"planner": planner, "miss_rate": rate, **rate_of, **change, "success_rate": r["success_rate"],
                   "collision_rate": r["collision_rate"], "timeout_rate": r["timeout_rate"],
                   "nav_time_s": r["nav_time_s"], "wall_s": round(time.perf_counter() - t0, 2)}
            rows.append(row)
            per_rate.append(row)
            print(json.dumps(row), flush=True)
            if out:
                Path(out).parent.mkdir(parents=True, exist_ok=True)
                with open(out, "a") as fh:
                    fh.write(json.dumps(row) + "\n")
        scores.append((float(np.mean([r["success_rate"] for r in per_rate])),
                       -float(np.mean([r["collision_rate"] for r in per_rate])), change))
    best = max(scores, key=lambda s: (s[0], s[1]))
    return {"planner": planner, **best[2], "mean_success": best[0], "mean_collision": -best[1]}, rows


def calibrate_peak_gain(forecaster: str = "crowdmac", episodes: int = 15, miss_rate: float = 0.3,
                        steps: int = 40) -> tuple[float, ...]:
    """Per forecast frame, (true density) / (forecast density) summed over true person centres.

    Drives ``forecast_mpc_oracle`` on validation seeds 0..episodes-1 (realistic robot paths), and
    at every step compares ``forecaster``'s forecast with the true future maps: pixels where the
    true map exceeds 0.8 of one person's peak are "person centres". A perfect forecaster gets 1
    everywhere. Feed the result to :class:`MPCParams` ``lead_gain``. Map forecasters only (a
    trajectory forecaster would need the env's detections).
    """
    if episodes < 1 or steps < 1:
        raise ValueError(f"calibrate_peak_gain needs episodes >= 1 and steps >= 1, got {episodes}, {steps}")
    from crowdnav_env.env import CrowdNavEnv
    from crowdnav_env.forecasters import T_PRED, is_oracle, resolve_forecaster, run_forecast, uses_points

    from .planners import PEAK

    env = CrowdNavEnv(forecaster="oracle", miss_rate=miss_rate)
    model, driver = resolve_forecaster(forecaster), make_planner("forecast_mpc_oracle")
    if uses_points(model):
        raise ValueError(f"calibrate_peak_gain: {forecaster!r} forecasts from detections, not maps")
    pred_sum, true_sum = np.zeros(T_PRED), np.zeros(T_PRED)
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        driver.reset()
        for _ in range(steps):
            true = obs["forecast"]  # (12, H, W)
            pred = true if is_oracle(model) else run_forecast(model, obs["density"][None], None)[0]  # (12, H, W)
            centre = true > 0.8 * PEAK  # (12, H, W)
            pred_sum += np.where(centre, pred, 0.0).reshape(T_PRED, -1).sum(1)
            true_sum += np.where(centre, true, 0.0).reshape(T_PRED, -1).sum(1)
            obs, _, term, trunc, _ = env.step(driver.predict(obs))
            if term or trunc:
                break
    env.close()
    if not np.all(true_sum > 0):
        raise ValueError("calibrate_peak_gain: some forecast frame never had a person centre; run more episodes")
    ratio = pred_sum / true_sum  # the forecast's share of the true peak density, per frame
    return tuple(float(round(1.0 / max(r, 0.05), 3)) for r in ratio)


def main(argv=None) -> None:
    from crowdnav_env.forecasters import forecast_every_arg

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--planner", default="forecast_mpc")
    ap.add_argument("--grid", required=True, help='JSON: {"MPCParams field": [values, ...], ...}')
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--miss-rates", default="0,0.3")
    ap.add_argument("--out", default=None, help="append one JSON line per (setting, miss rate)")
    ap.add_argument("--memo-gb", type=float, default=8.0, help="memory for remembered forecasts (0: off)")
    ap.add_argument("--forecast-every", type=forecast_every_arg, default=None,
                    help="run the planner's forecaster every this many env steps (agents.evaluate --forecast-every)")
    ap.add_argument("--forecast-between", default=None,
                    help="with --forecast-every K > 1: the cheaper forecaster fused in at the steps between")
    a = ap.parse_args(argv)
    if a.forecast_between and (a.forecast_every or 1) == 1:
        ap.error("--forecast-between needs --forecast-every K > 1")
    try:
        grid = json.loads(a.grid)
    except json.JSONDecodeError as e:
        raise SystemExit(f"--grid is not valid JSON: {e}") from None
    if not isinstance(grid, dict) or not all(isinstance(v, list) and v for v in grid.values()):
        raise SystemExit('--grid must be a JSON object of non-empty lists, e.g. {"threshold": [0.3, 0.5]}')
    best, _ = tune(a.planner, grid, a.episodes, tuple(float(x) for x in a.miss_rates.split(",")), a.out, a.memo_gb,
                   a.forecast_every, a.forecast_between)
    print("best", json.dumps(best))


if __name__ == "__main__":
    main()
