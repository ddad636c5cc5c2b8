"""How forecasts and navigation hold up as detections are missed: the project's main job.

``python benchmarks/robustness.py [--part forecast|navigation|all] [--quick] [--full] [--out DIR]``

Navigation part: every shipped agent and planner at miss rates 0, 0.3, 0.5 on paired test seeds
(``benchmarks/robustness_navigation.py``).

Forecast part (the CrowdMAC paper's Fig. 4, measured here): every forecaster forecasts 12 future
density maps from 8 observed maps built from miss-detected inputs; targets are always the true
future maps. Datasets:

* ``sim``: a fixed held-out set of CrowdNav-v0 episodes (seeds from 1000) in ``crossing`` (the
  default), ``corridor`` and ``bottleneck``, with ``iid``, ``track`` and ``occlusion`` misses;
* ``eth_ucy``: the five leave-one-out ETH-UCY test scenes (``iid`` misses), each forecaster with the
  weights of its own split.

AD_JS / FD_JS use the CrowdMAC paper's metric (DESIGN §7). Robustness as a number: the slope of
AD_JS against the miss rate (least squares over the rates). Writes ``forecast.json``,
``forecast.md`` and ``forecast_robustness.png`` to ``--out``.

The default run is sized for 5 minutes on the slowest 2-core machine measured (README,
docs/speed.md): forecasts at miss rates 0, 0.1, 0.3 and 0.5 on the first 8 windows of each sim
setting and 8 evenly spaced windows of each ETH-UCY scene, and 4 navigation episodes per cell (the
output says so). ``docs/results`` is ``--windows 32 --episodes 20 --rates 0 0.1 0.2 0.3 0.4 0.5``;
``--full`` uses every 0.1 of miss rate, every window and 500 episodes; ``--quick`` fewer rates, sim
windows and agents, same code path. Both parts' jobs share one pool of
processes. Same arguments, same numbers, at any ``--workers`` (``benchmarks/parallel.py``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.parallel import JobList, run_job_lists, usable_cores  # noqa: E402
from benchmarks.robustness_navigation import DEFAULT_EPISODES  # noqa: E402
from benchmarks.robustness_report import forecast_table, plot_forecast, slope  # noqa: E402

MISS_RATES = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)  # --full (and docs/results, with --rates)
DEFAULT_RATES = (0.0, 0.1, 0.3, 0.5)  # the default run's forecast settings: every 0.1 would not fit its 5 minutes
QUICK_RATES = (0.0, 0.3, 0.5)
SIM_SCENES = ("crossing", "corridor", "bottleneck")
ETH_SCENES = ("eth", "hotel", "univ", "zara1", "zara2")
SIM_MODES = ("iid", "track", "occlusion")
LEARNED = ("crowdmac", "crowdmac_refined", "crowdmac_tracks", "crowdmac_tracks_dropouts", "crowdmac_tracks_online",
           "crowdmac_nomask", "convlstm")
BASELINES = ("persistence", "mean", "flow", "constant_velocity", "constant_velocity_coast", "constant_velocity_online",
             "social_force", "social_force_fit", "social_force_fit_online")
DEFAULT_WINDOWS = 8  # per setting in the default run, sized for 5 minutes on a slow 2-core machine (docs/speed.md);
# docs/results: 32


# --- window sets ---------------------------------------------------------------------------------
def sim_windows(scene: str, mode: str, rate: float, n_windows: int, seed0: int = 1000, every: int = 5):
    """Observed past maps, true future maps and detection points (px) from held-out env episodes.

    The crowd of an episode depends only on its seed, not on the perception knobs, so every miss
    rate sees the same pedestrians; the robot heads straight for its goal (it does not affect the
    invisible-robot crowd, only the occlusion camera).
    """
    from crowdnav_env import CrowdNavEnv

    env = CrowdNavEnv(scenario=scene)
    past, future, points = [], [], []
    episode = 0
    while len(past) < n_windows:
        obs, _ = env.reset(seed=seed0 + episode, options={"miss_rate": rate, "miss_mode": mode})
        for step in range(60):
            if step % every == 0:
                past.append(obs["density"])
                future.append(env.true_future(12))
                points.append(env.detections_px())
                if len(past) == n_windows:
                    break
            g = obs["robot"][:2]
            obs, _, terminated, truncated, _ = env.step(g / max(1e-6, float(np.hypot(*g))))
            if terminated or truncated:
                break
        episode += 1
    return np.stack(past), np.stack(future), points


def eth_windows(scene: str, rate: float, n_windows: int | None, seed: int = 0):
    """All (or an evenly spaced subset of) test windows of one ETH-UCY scene, iid misses on inputs."""
    from crowdmac.data import drop_iid, eth_ucy_sequences, valid_starts
    from crowdnav_env.density import rasterize_px

    seqs = [s for s, _ in eth_ucy_sequences(scene, "test")]
    index = [(i, int(s)) for i, seq in enumerate(seqs) for s in valid_starts(seq)]
    total = len(index)
    if n_windows is not None and n_windows < total:
        index = [index[k] for k in np.linspace(0, total - 1, n_windows).round().astype(int)]
    past, future, points = [], [], []
    for k, (i, s) in enumerate(index):
        frames = seqs[i][s:s + 20]
        rng = np.random.default_rng([seed, k, int(round(rate * 1000))])
        seen = drop_iid(frames[:8], rate, rng) if rate > 0 else list(frames[:8])
        past.append(np.stack([rasterize_px(p) for p in seen]))
        future.append(np.stack([rasterize_px(p) for p in frames[8:]]))
        points.append(seen)
    return np.stack(past), np.stack(future), points, total


# --- forecasters ---------------------------------------------------------------------------------
def load_learned(kind: str, weights: str):
    """A learned forecaster, or None (with the reason) when its weights are not shipped."""
    try:
        import crowdmac

        if kind in crowdmac.HEADS:  # plain CrowdMAC or one of its refinement heads (sim only)
            return crowdmac.load_pretrained(weights, share_base=True, **crowdmac.HEADS[kind]), None
        if kind == "crowdmac_nomask":
            return crowdmac.load_pretrained(f"{weights}_nomask"), None
        if kind == "convlstm":
            from crowdmac.convlstm import load_pretrained as load_convlstm

            return load_convlstm(weights), None
    except (ImportError, ValueError, FileNotFoundError, OSError) as exc:
        return None, f"{kind} ({weights}): {exc}"
    raise ValueError(f"unknown learned forecaster {kind!r}")


def run_forecasters(past, future, points, forecasters: dict, batch: int = 32) -> dict[str, tuple[float, float]]:
    """(AD_JS, FD_JS) per forecaster; every forecaster sees the same detections (maps or points).

    Batch by batch, every forecaster in turn: CrowdMAC's variants then find each batch's base
    forecast still remembered (``crowdmac.shared_base``), however many windows there are."""
    from crowdmac.metrics import ad_fd_js

    from crowdnav_env.forecasters import run_forecast

    preds: dict[str, list[np.ndarray]] = {name: [] for name in forecasters}
    for i in range(0, len(past), batch):
        for name, f in forecasters.items():
            preds[name].append(run_forecast(f, past[i:i + batch], points[i:i + batch]))
    return {name: ad_fd_js(np.concatenate(p), future) for name, p in preds.items()}


_FORECASTERS: dict[tuple[str, str], tuple[object, str | None]] = {}  # this process's loaded forecasters


def _forecaster(kind: str, weights: str) -> tuple[object, str | None]:
    """(forecaster or None, why it is missing), loaded once per process."""
    if (kind, weights) not in _FORECASTERS:
        if kind in LEARNED:
            _FORECASTERS[(kind, weights)] = load_learned(kind, weights)
        else:
            from crowdnav_env.forecasters import resolve_forecaster

            _FORECASTERS[(kind, weights)] = resolve_forecaster(kind), None
    return _FORECASTERS[(kind, weights)]


def forecast_setting(job: tuple) -> tuple[list[dict], set[str]]:
    """One setting (dataset, scene, miss mode, miss rate) of every wanted forecaster ->
    (records, learned forecasters skipped and why). A job of :func:`benchmarks.parallel.run_jobs`."""
    dataset, scene, mode, rate, n_sim, n_eth, wanted = job
    weights = "sim" if dataset == "sim" else f"eth_ucy/{scene}"
    fcs, skipped = {}, set()
    for kind in [k for k in BASELINES if k in wanted] + [k for k in LEARNED if k in wanted]:
        f, why = _forecaster(kind, weights if kind in LEARNED else "")  # baselines need no weights
        if f is not None:
            fcs[kind] = f
        if why:
            skipped.add(why)
    if dataset == "sim":
        past, future, points = sim_windows(scene, mode, rate, n_sim)
    else:
        past, future, points, _total = eth_windows(scene, rate, n_eth)
    records = [{"dataset": dataset, "scene": scene, "miss_mode": mode, "miss_rate": rate,
                "forecaster": name, "ad_js": ad, "fd_js": fd, "n_windows": int(len(past))}
               for name, (ad, fd) in run_forecasters(past, future, points, fcs).items()]
    return records, skipped


def window_counts(args) -> tuple[int, int | None]:
    """(windows per sim setting, per ETH-UCY setting; None: all of the scene's)."""
    n_sim = 6 if args.quick else (args.windows or DEFAULT_WINDOWS)
    n_eth = 8 if args.quick else (None if args.full else (args.windows or DEFAULT_WINDOWS))
    return (max(n_sim, 240) if args.full else n_sim), n_eth


def forecast_part(args, argv: list[str] | None) -> JobList:
    """The forecast settings as jobs; their ``finish`` writes ``forecast.json``, ``forecast.md`` and
    the plot (before the navigation part's files), and returns the records, in the grid's order."""
    rates = tuple(args.rates) if args.rates else (QUICK_RATES if args.quick else (MISS_RATES if args.full else DEFAULT_RATES))
    n_sim, n_eth = window_counts(args)
    wanted = frozenset(args.forecasters) if args.forecasters else frozenset(BASELINES + LEARNED)
    settings = [("sim", s, m, r) for s in args.sim_scenes for m in SIM_MODES for r in rates]
    settings += [("eth_ucy", s, "iid", r) for s in args.eth_scenes for r in rates]
    # a setting computed as another: `track` at rate 0 misses nobody, so its windows are iid's at rate 0
    # (tests/benchmarks/test_robustness.py checks the windows are equal); its records are copies
    same_as = {st: ("sim", st[1], "iid", 0.0) for st in settings if st[0] == "sim" and st[2] == "track" and st[3] == 0.0
               and ("sim", st[1], "iid", 0.0) in settings}
    computed = [st for st in settings if st not in same_as]

    def cost(job: tuple) -> float:  # core-seconds, roughly: every forecaster on a window (fp32, 1 thread)
        dataset, n = job[0], job[4 if job[0] == "sim" else 5]
        return (0.3 if dataset == "sim" else 0.12) * (n if n is not None else 2000)  # --full: a whole scene

    def finish(results: list) -> list[dict]:
        by_setting = dict(zip(computed, results))
        for why in sorted(set().union(*(why for _, why in results))):
            print(f"skipped (weights not shipped): {why}")
        records = [{**r, "miss_mode": st[2]} for st in settings for r in by_setting[same_as.get(st, st)][0]]
        return write_forecast(records, Path(args.out), n_sim, n_eth, argv)

    return JobList(forecast_setting, [(*st, n_sim, n_eth, wanted) for st in computed], cost, finish)


def write_forecast(records: list[dict], out: Path, n_sim: int, n_eth: int | None, argv: list[str] | None) -> list[dict]:
    (out / "forecast.json").write_text(json.dumps(records, indent=1))
    table = forecast_table(records)
    rates = sorted({r["miss_rate"] for r in records})
    some_rates = "" if tuple(rates) == MISS_RATES else f"; miss rates {', '.join(f'{r:g}' for r in rates)}"
    subset = (f" ({n_sim} windows per sim setting, every ETH-UCY window{some_rates})" if n_eth is None else
              f" (a subset of windows: the first {n_sim} of each sim setting, {n_eth} evenly spaced of each "
              f"ETH-UCY scene{some_rates}; --full for all)")
    command = " ".join(["python benchmarks/robustness.py", *(sys.argv[1:] if argv is None else argv)])
    header = f"# Forecast robustness{subset}\n\nCommand: `{command}`\n\n"
    (out / "forecast.md").write_text(header + table)
    plot_forecast(records, out / "forecast_robustness.png")
    print(table)
    print(f"wrote {out / 'forecast.json'}, {out / 'forecast.md'}, {out / 'forecast_robustness.png'}{subset}")
    return records


def navigation_part(args) -> JobList | None:
    """The navigation evaluations as jobs (their ``finish`` writes the navigation files), or None
    when the agents extra is not installed."""
    try:
        from agents.evaluate import evaluate  # noqa: F401
    except ImportError as exc:
        print(f"navigation part: not available ({exc}); install the agents extra: pip install -e '.[agents]'")
        return None
    from benchmarks.robustness_navigation import navigation_part as plan

    return plan(args)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--part", choices=["forecast", "navigation", "all"], default="all")
    p.add_argument("--quick", action="store_true", help="fewer windows and rates (about a minute)")
    p.add_argument("--full", action="store_true", help="every ETH-UCY test window, 240 sim windows per setting, miss rates every 0.1, 500 episodes per navigation cell")
    p.add_argument("--windows", type=int, default=None, help=f"windows per setting (default {DEFAULT_WINDOWS}; docs/results: 32)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads (1: small tensors, and robust when other jobs share the CPU)")
    p.add_argument("--episodes", type=int, default=None,
                   help=f"navigation episodes per (agent, miss rate) (default {DEFAULT_EPISODES}; docs/results: 20)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes that run the forecast settings and navigation evaluations side by side, one "
                        "job each (default: one per usable core; each job computes what it would alone, see "
                        "benchmarks/parallel.py); an evaluation's episodes are not split")
    p.add_argument("--out", default="results/robustness", help="output folder")
    p.add_argument("--sim-scenes", nargs="*", default=list(SIM_SCENES))
    p.add_argument("--eth-scenes", nargs="*", default=list(ETH_SCENES))
    p.add_argument("--forecasters", nargs="*", default=None, help="only these forecasters (default: all)")
    p.add_argument("--rates", nargs="*", type=float, default=None, help="forecast miss rates (default 0, 0.1, 0.3, 0.5; --full: 0, 0.1, ..., 0.5)")
    args = p.parse_args(argv)
    for flag, value in (("--windows", args.windows), ("--episodes", args.episodes)):
        if value is not None and value < 1:  # 0 must not fall back to the default unnoticed
            p.error(f"{flag} must be >= 1, got {value}")
    bad_rates = [r for r in args.rates or () if not 0.0 <= r <= 1.0]
    if bad_rates:
        p.error(f"--rates are miss probabilities in [0, 1], got {bad_rates}")
    if args.workers is None:
        args.workers = usable_cores()
    elif args.workers < 1:
        p.error(f"--workers must be >= 1, got {args.workers}")
    try:
        import torch

        torch.set_num_threads(args.threads)
        torch.set_flush_denormal(True)
    except ImportError:
        pass
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    parts = {}
    if args.part in ("forecast", "all"):
        parts["forecast"] = forecast_part(args, argv)
    if args.part in ("navigation", "all") and (nav := navigation_part(args)) is not None:
        parts["navigation"] = nav
    run_job_lists(list(parts.values()), args.workers, args.threads,
                  desc=f"robustness: {' and '.join(parts)}")
    print(f"done in {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
