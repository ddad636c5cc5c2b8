"""Forecast part of ``benchmarks/speed.py``: CrowdMAC forecasts/s and achieved FLOP/s.

The model's FLOP/s is reported as a fraction of a plain 2048 x 2048 matmul measured in the same run
and the same dtype, so the figure says how much of the CPU the transformer actually uses.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np


def _rate(fn, seconds: float) -> float:
    fn()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    return n / (time.perf_counter() - t0)


def matmul_flops(dtype, seconds: float, n: int = 2048) -> float:
    import torch

    a = torch.randn(n, n).to(dtype)
    b = torch.randn(n, n).to(dtype)
    return 2 * n**3 * _rate(lambda: a @ b, seconds)


def forecast_part(seconds: float) -> dict:
    import torch

    import crowdmac
    from crowdmac.forecaster import CrowdMACForecaster
    from crowdmac.model import CONFIGS, CrowdMAC, forecast_flops

    torch.set_flush_denormal(True)
    try:
        base = crowdmac.load_pretrained("sim")
        model, source = base.model, "shipped sim weights"
    except (ValueError, FileNotFoundError, OSError):
        model, source = CrowdMAC(CONFIGS["small_local"]), "random small_local weights (sim weights not shipped)"
    cfg = model.cfg
    flops = forecast_flops(cfg)
    rng = np.random.default_rng(0)
    res = {"source": source, "gflop_per_forecast": flops / 1e9}
    print(f"CrowdMAC ({source}), {flops / 1e9:.2f} GFLOP per forecast:")
    for dtype, label in ((torch.float32, "fp32"), (torch.bfloat16, "bf16")):
        fc = CrowdMACForecaster(model.float(), dtype=dtype)
        peak = matmul_flops(dtype, seconds)
        res[f"matmul_gflops_{label}"] = peak / 1e9
        for batch in (1, 16):
            past = (rng.random((batch, 8, 80, 80)) * 0.01).astype(np.float32)
            per_s = batch * _rate(lambda: fc(past), seconds)
            frac = per_s * flops / peak
            res[f"{label}_batch{batch}"] = {"forecasts_per_s": per_s, "ms_per_forecast": 1000 / per_s,
                                            "fraction_of_matmul": frac}
            print(f"  {label} batch {batch:2d}: {per_s:7.1f} forecasts/s = {1000 / per_s:6.2f} ms/forecast; "
                  f"{per_s * flops / 1e9:6.1f} GFLOP/s = {frac:.0%} of a {label} matmul ({peak / 1e9:.0f} GFLOP/s)")
    return res


def throughput(modes: Sequence[str] = ("past", "forecast"), forecaster: str = "persistence", timesteps: int = 2048,
               n_envs: int = 2, miss_rate: float = 0.3, out: str = "runs/agents/throughput",
               forecaster_obj: Any = None, crowd_pool: int = 0, policy: str = "cnn", **train_args: Any
               ) -> dict[str, float]:
    """PPO training env-steps/s per obs mode, measured back to back in one process (same load).

    The first rollout+update of each run is a warm-up and not counted; the measured run starts
    with an empty forecast memory, so with ``crowd_pool`` its cost of first visits (or of the
    prefill, ``prefill_pool``) is counted.
    ``forecaster_obj``: use this forecaster object instead of resolving ``forecaster`` (e.g. a
    CrowdMAC checkpoint). ``policy``: ``cnn`` or ``plans`` (agents/plan_policy.py); ``train_args``:
    any other :class:`agents.train.Args` field (``prefill_pool``, ``prefill_threads``, ...; their
    defaults otherwise). ``overhead = steps_s["past"] / steps_s["forecast"] - 1``.
    """
    import shutil

    from agents.train import Args, train  # imported here: benchmarks/speed.py runs without SB3 too

    res = {}
    for mode in modes:
        d = Path(out) / mode
        shutil.rmtree(d, ignore_errors=True)
        base = Args(obs=mode, forecaster=forecaster, miss_rate=miss_rate, n_envs=n_envs, out=str(d),
                    eval_freq=0, checkpoint_freq=10**9, progress=False, n_steps=256, crowd_pool=crowd_pool,
                    policy=policy, **train_args)
        train(dataclasses.replace(base, timesteps=n_envs * 256), forecaster_obj)
        final = train(dataclasses.replace(base, timesteps=n_envs * 256 + timesteps), forecaster_obj)
        res[mode] = json.loads(final.with_suffix(".json").read_text())["env_steps_per_s"]
    return res


def ppo_part(timesteps: int = 4096, n_envs: int = 2, forecasters: tuple[str, ...] = ("crowdmac", "crowdmac_refined"),
             pools: tuple[int, ...] = (2, 8), prefill_threads: int = 2, policies: tuple[str, ...] = ("cnn", "plans"),
             plan_forecaster: str = "crowdmac_tracks", plan_pools: tuple[int, ...] = (0, 4), plan_repeats: int = 3,
             plan_forecast_every: tuple[int, ...] = (1,), plan_forecast_between: str | None = None,
             plan_prefill: bool = False) -> dict:
    """PPO training env-steps/s with ``forecast`` observations against ``past`` ones, back to back in
    one process (:func:`throughput`); forecasting overhead = past / forecast - 1. The CNN policy's
    rows: :func:`cnn_rows`; the plan policy's (agents/plan_policy.py): :func:`plan_rows`."""
    import crowdmac

    if not crowdmac.refiner_path("sim").exists():
        forecasters = tuple(f for f in forecasters if f != "crowdmac_refined")
    res: dict = {"n_envs": n_envs, "timesteps": timesteps}
    print(f"PPO training, {n_envs} envs, {timesteps} steps after a warm-up rollout")
    for policy in policies:
        res.update(cnn_rows(timesteps, n_envs, forecasters, pools, prefill_threads) if policy == "cnn"
                   else plan_rows(timesteps, n_envs, plan_forecaster, plan_pools, plan_repeats, plan_forecast_every,
                                  plan_forecast_between, plan_prefill, prefill_threads))
    return res


def cnn_rows(timesteps: int, n_envs: int, forecasters: tuple[str, ...], pools: tuple[int, ...],
             prefill_threads: int) -> dict:
    """The CNN policy's rows: each forecaster on a new crowd every episode, then the last one
    (``crowdmac_refined``, what the shipped ``ppo_crowdmac`` trains on) on crowd pools, whose first
    visits are paid inside the measured steps: the overhead of a pool scales with pool size / steps,
    so the figure for ``timesteps / pool`` steps per crowd holds for any run with that ratio. The
    first pool is run twice: with its forecasts computed as visited (the default) and up front
    (``agents.train --prefill-pool`` with ``prefill_threads``)."""
    past = throughput(("past",), timesteps=timesteps, n_envs=n_envs)["past"]
    res: dict = {"past_steps_per_s": past}
    print(f"  cnn policy, past obs: {past:.0f} env-steps/s")
    runs = [(fc, 0, False) for fc in forecasters]  # (forecaster, pool, prefill)
    if pools:
        runs += [(forecasters[-1], n, False) for n in pools] + [(forecasters[-1], pools[0], True)]
    for fc, pool, filled in runs:
        steps = throughput(("forecast",), forecaster=fc, timesteps=timesteps, n_envs=n_envs, crowd_pool=pool,
                           prefill_pool=filled, prefill_threads=prefill_threads)["forecast"]
        overhead = past / steps - 1.0
        where = (f"crowd pool of {pool} ({timesteps // pool} steps per crowd, "
                 + (f"forecast up front, {prefill_threads} thread(s))" if filled else "forecast as visited)")
                 if pool else "new crowd every episode")
        print(f"  cnn policy, {fc} forecast obs, {where}: {steps:.0f} env-steps/s -> forecasting overhead "
              f"{overhead:.0%} (goal <= 30%)")
        key = (f"{fc}_pool{pool}" + ("_prefilled" if filled else "")) if pool else fc
        res[key] = {"forecast_steps_per_s": steps, "overhead": overhead, "crowd_pool": pool, "prefill": filled,
                    "policy": "cnn"}
    return res


def plan_rows(timesteps: int, n_envs: int, forecaster: str, pools: tuple[int, ...], repeats: int,
              forecast_every: tuple[int, ...] = (1,), between: str | None = None, prefill: bool = False,
              prefill_threads: int = 2) -> dict:
    """The plan policy's PPO env-steps/s with past obs against ``forecaster`` (by default the shipped
    ``ppo_plan_crowdmac_tracks``'s; ``speed.py --plan-forecaster``) on each crowd pool of ``pools``
    (0: a new crowd every episode).

    ``repeats`` rounds of a past-obs run, each followed by the pooled runs (the new-crowd run in
    the first round only: it is slow and far from the goal), so that each overhead comes from two
    runs a minute apart: this shared machine's speed drifts between runs (188 against 271 past-obs
    env-steps/s in two runs 5 minutes apart, 22 Dec 2026). Every round's figures and the median
    overhead are reported. The pool of 4 over 4,096 steps has the shipped agents' 1,024 steps per
    crowd (40,000 steps on a pool of 40), so its overhead is theirs. Each pooled run is repeated for
    every K of ``forecast_every`` (``agents.train --forecast-every K``: the forecaster runs every K
    steps, the policy sees the last forecast moved on in between; keys ``..._everyK``), and at each
    K > 1 once more with ``between`` fused in at the steps between (``--forecast-between``; keys
    ``..._everyK+NAME``); the new-crowd run only at K = 1. ``prefill``: each pooled run once more
    with its forecasts computed up front in batches (``agents.train --prefill-pool`` with
    ``prefill_threads``; at K > 1 only the forecaster's steps, and ``between``'s steps by it; keys
    ``..._prefilled``), the prefill's seconds inside the measured run."""
    res: dict = {"plans_past_steps_per_s": []}
    for i in range(repeats):
        past = throughput(("past",), timesteps=timesteps, n_envs=n_envs, policy="plans")["past"]
        res["plans_past_steps_per_s"].append(past)
        print(f"  plans policy, round {i + 1}/{repeats}, past obs: {past:.0f} env-steps/s")
        runs = [(pool, k, b, False) for pool in pools for k in forecast_every if pool or (k == 1 and i == 0)
                for b in ((None, between) if k > 1 and between else (None,))]
        runs += [(pool, k, b, True) for pool, k, b, _ in runs if pool and prefill]  # (pool, K, between, prefilled)
        for pool, k, b, filled in runs:
            extra = {"prefill_pool": True, "prefill_threads": prefill_threads} if filled else {}
            steps = throughput(("forecast",), forecaster=forecaster, timesteps=timesteps, n_envs=n_envs,
                               crowd_pool=pool, policy="plans", forecast_every=k, forecast_between=b or "",
                               **extra)["forecast"]
            key = (f"plans_{forecaster}" + (f"_pool{pool}" if pool else "") + (f"_every{k}" if k > 1 else "")
                   + (f"+{b}" if b else "") + ("_prefilled" if filled else ""))
            row = res.setdefault(key, {"forecast_steps_per_s": [], "overhead": [], "crowd_pool": pool, "policy": "plans",
                                       "forecast_every": k, "forecast_between": b, "prefill": filled})
            row["forecast_steps_per_s"].append(steps)
            row["overhead"].append(past / steps - 1.0)
            where = f"crowd pool of {pool} ({timesteps // pool} steps per crowd)" if pool else "new crowd every episode"
            where += f", forecast every {k} steps" if k > 1 else ""
            where += f", {b} in between" if b else ""
            where += f", forecast up front ({prefill_threads} thread(s))" if filled else ""
            print(f"  plans policy, round {i + 1}/{repeats}, {forecaster} forecast obs, {where}: {steps:.0f} "
                  f"env-steps/s -> forecasting overhead {row['overhead'][-1]:.0%}")
    for key, row in res.items():
        if isinstance(row, dict):
            row["overhead_median"] = float(np.median(row["overhead"]))
            print(f"  plans policy, {key}: median forecasting overhead {row['overhead_median']:.0%} over "
                  f"{len(row['overhead'])} round(s) (goal <= 30%)")
    return res
