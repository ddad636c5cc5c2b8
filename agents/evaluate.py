"""Evaluate an agent or planner with the CrowdNav metrics (DESIGN §9), with 95% CIs.

    python -m agents.evaluate --agent forecast_mpc_oracle --episodes 500 --miss-rate 0.3 --json out.json
    python -m agents.evaluate --agent ppo_crowdmac forecast_mpc_crowdmac_refined --json 'out/{agent}.json'

(several agents: those that drive on forecasts share each one, ``agents.shared_evaluation``).

Episodes use test seeds 1000-1499 unless ``--seeds A-B`` says otherwise, and every agent gets the
same seeds, so comparisons are paired (the robot is invisible by default, so the crowd of a seed
is the same whatever the robot does). :func:`mcnemar_exact` compares two agents' per-seed
collision outcomes (:func:`paired_collision_test` matches two runs by seed); write them with
``--per-episode PATH``.

Metrics: success / collision / timeout rates (they sum to 1; Wilson intervals); navigation time
and path length over successful episodes (t intervals); per-episode minimum gap to any
pedestrian, clamped at 0 for contact (t interval); discomfort frequency = steps with gap < 0.2 m
/ all steps (bootstrap over episodes, since steps within an episode are not independent).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from crowdnav_env.env import CrowdNavEnv
from crowdnav_env.forecasters import forecast_every_arg
from crowdnav_env.simulation import FRAME_S

TEST_SEEDS = range(1000, 1500)
VALIDATION_SEEDS = range(0, 100)
DISCOMFORT_M = 0.2
RECORD_KEYS = ("agent", "miss_mode", "miss_rate", "episodes", "success_rate", "collision_rate", "timeout_rate",
               "nav_time_s", "path_length_m", "min_distance_m", "discomfort_freq")


def wilson(k: int, n: int, z: float = 1.96) -> list[float]:
    """Wilson score interval for k successes in n trials (sensible at 0 and n, unlike Wald)."""
    if n == 0:
        return [float("nan"), float("nan")]
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo, hi = max(0.0, c - h), min(1.0, c + h)
    return [0.0 if k == 0 else min(lo, p), 1.0 if k == n else max(hi, p)]  # exact at the ends


def t_interval(x: Sequence[float]) -> list[float]:
    """95% t interval of the mean (normal quantile above 30 samples)."""
    x = np.asarray(x, dtype=np.float64)
    if x.size < 2:
        return [float("nan"), float("nan")] if x.size == 0 else [float(x[0])] * 2
    try:
        from scipy.stats import t as student_t

        q = float(student_t.ppf(0.975, x.size - 1))
    except ImportError:  # pragma: no cover
        q = 1.96
    h = q * x.std(ddof=1) / math.sqrt(x.size)
    return [float(x.mean() - h), float(x.mean() + h)]


def bootstrap_ratio(num: np.ndarray, den: np.ndarray, n_boot: int = 2000, seed: int = 0) -> list[float]:
    """Percentile bootstrap (over episodes) of sum(num) / sum(den)."""
    num, den = np.asarray(num, float), np.asarray(den, float)
    if num.size == 0:
        return [float("nan"), float("nan")]
    idx = np.random.default_rng(seed).integers(0, num.size, size=(n_boot, num.size))
    r = num[idx].sum(1) / np.maximum(den[idx].sum(1), 1e-12)
    return [float(np.quantile(r, 0.025)), float(np.quantile(r, 0.975))]


def mcnemar_exact(collide_a: Sequence[bool], collide_b: Sequence[bool]) -> dict[str, float]:
    """Exact two-sided McNemar test on paired per-seed outcomes (e.g. collisions of two agents).

    Returns the discordant counts (``a_only``: a collided, b did not) and the p-value, the
    two-sided binomial(n = a_only + b_only, 0.5) tail.
    """
    a, b = np.asarray(collide_a, bool), np.asarray(collide_b, bool)
    if a.shape != b.shape:
        raise ValueError(f"paired outcomes must have the same length; got {a.shape} and {b.shape}")
    n01, n10 = int((a & ~b).sum()), int((~a & b).sum())
    n = n01 + n10
    k = min(n01, n10)
    p = 1.0 if n == 0 else min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2**n)
    return {"a_only": n01, "b_only": n10, "p_value": p}


def paired_collision_test(episodes_a: list[dict[str, Any]], episodes_b: list[dict[str, Any]]) -> dict[str, Any]:
    """McNemar exact on two agents' per-episode records (``evaluate(..., return_episodes=True)``
    or ``--per-episode`` files), matched by seed; refuses unpaired runs. Adds both collision rates."""
    a = {e["seed"]: e["outcome"] == "collision" for e in episodes_a}
    b = {e["seed"]: e["outcome"] == "collision" for e in episodes_b}
    if set(a) != set(b):
        raise ValueError(f"the runs are not paired: {len(set(a) ^ set(b))} seeds appear in only one")
    seeds = sorted(a)
    res = mcnemar_exact([a[s] for s in seeds], [b[s] for s in seeds])
    return {**res, "n": len(seeds), "collision_rate_a": float(np.mean([a[s] for s in seeds])),
            "collision_rate_b": float(np.mean([b[s] for s in seeds]))}


def parse_seeds(spec: str) -> list[int]:
    """``"A-B"`` (inclusive) or ``"a,b,c"`` -> list of seeds."""
    if "-" in spec and "," not in spec:
        a, b = (int(s) for s in spec.split("-", 1))
        if b < a:
            raise ValueError(f"seed range {spec!r} is empty")
        return list(range(a, b + 1))
    return [int(s) for s in spec.split(",") if s]


def set_threads(n: int) -> None:
    """Limit torch's intra-op threads (if torch is installed). Evaluation runs batch-1 forecasts and
    policies, which gain nothing from threads; on a loaded 2-core machine the default 2 threads
    made a CrowdMAC forecast 1 s instead of 46 ms (measured)."""
    try:
        import torch
    except ImportError:  # pragma: no cover
        return
    torch.set_num_threads(n)


def resolve_agent(agent: Any) -> Any:
    """A name or path -> an agent object (anything with ``predict``/``reset``/``forecaster``)."""
    if isinstance(agent, (str, Path)):
        from agents import load

        return load(str(agent))
    return agent


def forecast_every_of(agent: Any, override: int | None = None) -> int:
    """How often the env runs ``agent``'s forecaster: ``override``, else what the agent was trained
    with (a policy's sidecar), else every step."""
    return int(override) if override is not None else int(getattr(agent, "forecast_every", 1))


def forecast_between_of(agent: Any, override: str | None = None, every: int | None = None) -> str | None:
    """The cheaper forecaster the env fuses in between ``agent``'s forecaster runs: ``override``, else
    the agent's own (a policy trained with one) unless ``every`` (:func:`forecast_every_of`'s
    override) makes it forecast every step, else none."""
    if override is not None:
        return override
    return getattr(agent, "forecast_between", None) if forecast_every_of(agent, every) > 1 else None


def run_episodes(agent: Any, seeds: Iterable[int], miss_rate: float, miss_mode: str = "iid",
                 scenario: str = "crossing", forecaster: Any = None, progress: bool = True,
                 video: str | Path | None = None, video_episodes: int = 3,
                 forecast_every: int | None = None, forecast_between: str | None = None) -> list[dict[str, Any]]:
    """One dict per episode: seed, outcome, steps, path length, min gap, discomfort steps.
    ``forecast_every``: the env's (CrowdNavEnv); None: the agent's own (a policy trained with one), else 1.
    ``forecast_between``: CrowdNavEnv's (the cheaper forecaster fused in at the steps between);
    None: the agent's own, else none."""
    agent = resolve_agent(agent)
    fc = getattr(agent, "forecaster", None)
    if forecaster is not None and fc is not None:
        fc = forecaster  # the agent uses forecasts: --forecaster chooses which
    env = CrowdNavEnv(scenario=scenario, miss_rate=miss_rate, miss_mode=miss_mode, forecaster=fc,
                      forecast_every=forecast_every_of(agent, forecast_every),
                      forecast_between=forecast_between_of(agent, forecast_between, forecast_every),
                      render_mode="rgb_array" if video else None)
    seeds = list(seeds)
    it = seeds
    if progress:
        from tqdm import tqdm

        it = tqdm(seeds, desc=f"{getattr(agent, 'name', 'agent')} miss={miss_rate}", leave=False, file=sys.stderr)
    episodes, frames = [], []
    for i, seed in enumerate(it):
        episodes.append(run_episode(env, agent, int(seed), frames if video is not None and i < video_episodes else None))
    if video is not None and frames:
        from crowdnav_env.rendering import write_video

        write_video(frames, video, fps=env.metadata["render_fps"])  # real time: one frame per 0.4 s step
    return episodes


def run_episode(env: CrowdNavEnv, agent: Any, seed: int, frames: list | None = None) -> dict[str, Any]:
    """One episode of ``agent`` in ``env`` from ``seed`` -> its record (seed, outcome, steps, path
    length, min gap, discomfort steps); rendered frames are appended to ``frames`` when given."""
    obs, info = env.reset(seed=int(seed))
    agent.reset()
    if frames is not None:
        frames.append(env.render())
    pos = obs["robot"][4:6].astype(np.float64)
    path, steps, discomfort, min_gap = 0.0, 0, 0, np.inf
    while True:
        obs, _, terminated, truncated, info = env.step(agent.predict(obs))
        new = obs["robot"][4:6].astype(np.float64)
        path += float(np.hypot(*(new - pos)))
        pos = new
        steps += 1
        discomfort += int(info["min_distance"] < DISCOMFORT_M)
        min_gap = min(min_gap, info["min_distance"])
        if frames is not None:
            frames.append(env.render())
        if terminated or truncated:
            break
    outcome = "success" if info["is_success"] else "collision" if info["collision"] else "timeout"
    return {"seed": int(seed), "outcome": outcome, "steps": steps, "path_length_m": path,
            "min_gap_m": float(min_gap), "discomfort_steps": discomfort}


_WORKER: dict[str, Any] = {}  # one evaluation worker's agent and episode arguments (spawned process)


def _init_worker(agent: Any, kwargs: dict[str, Any], threads: int | None) -> None:
    _WORKER["agent"], _WORKER["kwargs"] = resolve_agent(agent), kwargs
    if threads is not None:  # after loading, as in evaluate(): PolicyAgent.load sets 1 thread for itself
        set_threads(threads)


def _worker_chunk(seeds: list[int]) -> list[dict[str, Any]]:
    return run_episodes(_WORKER["agent"], seeds, progress=False, **_WORKER["kwargs"])


def seed_chunks(seeds: Sequence[int], workers: int) -> list[list[int]]:
    """``seeds`` in short contiguous runs, about 8 per worker, so that the workers finish together."""
    seeds = [int(s) for s in seeds]
    size = max(1, math.ceil(len(seeds) / (workers * 8)))
    return [seeds[i:i + size] for i in range(0, len(seeds), size)]


def run_episodes_parallel(agent: Any, seeds: Sequence[int], workers: int, miss_rate: float, miss_mode: str = "iid",
                          scenario: str = "crossing", forecaster: Any = None, progress: bool = True,
                          threads: int | None = 1, forecast_every: int | None = None,
                          forecast_between: str | None = None) -> list[dict[str, Any]]:
    """:func:`run_episodes` split over ``workers`` processes, in seed order: the same episodes.

    Why: an episode depends only on its seed (the env is reset with it, the robot is the same
    deterministic agent, forecasters and planners draw nothing at random), so which process runs
    it does not matter. Outcomes, step counts and metrics are the same (a min gap once differed by
    1 ulp between processes, from the numba cache; ``crowdnav_env.social_force`` fixed that). Each
    worker (:func:`agents.workers.spawn_map`: spawned, in this process's float mode) loads the
    agent once; ``agent`` must then be a name, a path or a picklable object. Seeds go out in
    small contiguous chunks so that the workers finish together.
    """
    from .workers import spawn_map

    seeds = [int(s) for s in seeds]
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    kwargs = {"miss_rate": miss_rate, "miss_mode": miss_mode, "scenario": scenario, "forecaster": forecaster,
              "forecast_every": forecast_every, "forecast_between": forecast_between}
    parts = spawn_map(_worker_chunk, seed_chunks(seeds, workers), workers, _init_worker, (agent, kwargs, threads),
                      desc=f"{getattr(agent, 'name', agent)} miss={miss_rate}", unit="episode", total=len(seeds),
                      count=len, progress=progress)
    return [e for part in parts for e in part]


def summarise(episodes: list[dict[str, Any]], agent: str, miss_rate: float, miss_mode: str) -> dict[str, Any]:
    """The record of DESIGN §9 / issue 5 (keys :data:`RECORD_KEYS` plus ``<key>_ci`` bounds)."""
    n = len(episodes)
    out = np.array([e["outcome"] for e in episodes])
    succ = [e for e in episodes if e["outcome"] == "success"]
    rec: dict[str, Any] = {"agent": agent, "miss_mode": miss_mode, "miss_rate": float(miss_rate), "episodes": n}
    for key, label in (("success_rate", "success"), ("collision_rate", "collision"), ("timeout_rate", "timeout")):
        k = int((out == label).sum())
        rec[key] = k / n if n else float("nan")
        rec[key + "_ci"] = wilson(k, n)
    nav = [e["steps"] * FRAME_S for e in succ]
    plen = [e["path_length_m"] for e in succ]
    gaps = [max(0.0, e["min_gap_m"]) for e in episodes]
    for key, x in (("nav_time_s", nav), ("path_length_m", plen), ("min_distance_m", gaps)):
        rec[key] = float(np.mean(x)) if x else float("nan")
        rec[key + "_ci"] = t_interval(x)
    disc = np.array([e["discomfort_steps"] for e in episodes], float)
    steps = np.array([e["steps"] for e in episodes], float)
    rec["discomfort_freq"] = float(disc.sum() / max(steps.sum(), 1.0))
    rec["discomfort_freq_ci"] = bootstrap_ratio(disc, steps)
    return rec


def evaluate(agent_name_or_obj: Any, episodes: int = 500, miss_rate: float = 0.0, miss_mode: str = "iid",
             scenario: str = "crossing", seeds: Sequence[int] | None = None, forecaster: Any = None,
             progress: bool = True, return_episodes: bool = False, video: str | Path | None = None,
             threads: int | None = 1, workers: int = 1, forecast_every: int | None = None,
             forecast_between: str | None = None):
    """Run ``episodes`` episodes (the first of ``seeds``, default test seeds 1000-1499) -> record.

    With ``return_episodes=True`` returns ``(record, per_episode_list)`` for paired tests.
    ``threads``: torch intra-op threads to use (process-wide; None leaves them alone), see
    :func:`set_threads`. ``workers`` > 1 spreads the episodes over that many processes, each
    with ``threads`` threads; the episodes are the same (:func:`run_episodes_parallel`).
    ``forecast_every``: run the forecaster every this many steps (:func:`forecast_every_of`); a
    value other than the agent's own is named in the record's agent (``name@every3``).
    ``forecast_between``: the cheaper forecaster fused in at the steps between (``name@every3+coast``).
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if workers > 1 and video is not None:
        raise ValueError("--video records episodes in one process: use workers=1")
    agent = resolve_agent(agent_name_or_obj)
    if threads is not None:  # after loading: PolicyAgent.load sets 1 thread for itself
        set_threads(threads)
    seeds = list(TEST_SEEDS if seeds is None else seeds)
    if episodes > len(seeds):
        raise ValueError(f"{episodes} episodes requested but only {len(seeds)} seeds given")
    if workers > 1:  # each worker loads the agent itself from its name or path
        source = agent_name_or_obj if isinstance(agent_name_or_obj, (str, Path)) else agent
        eps = run_episodes_parallel(source, seeds[:episodes], workers, miss_rate, miss_mode, scenario, forecaster,
                                    progress, threads, forecast_every, forecast_between)
    else:
        eps = run_episodes(agent, seeds[:episodes], miss_rate, miss_mode, scenario, forecaster, progress, video,
                           forecast_every=forecast_every, forecast_between=forecast_between)
    name = agent_name_or_obj if isinstance(agent_name_or_obj, str) else getattr(agent, "name", type(agent).__name__)
    if forecaster is not None and getattr(agent, "forecaster", None) is not None and isinstance(forecaster, str):
        base = name.split("/")[-1]
        name = base if base.endswith(forecaster) else f"{base}[{forecaster}]"
    if forecast_every is not None and forecast_every != getattr(agent, "forecast_every", 1):
        name = f"{name}@every{forecast_every}"
    if forecast_between is not None and forecast_between != getattr(agent, "forecast_between", None):
        name = f"{name}+{forecast_between}"
    rec = summarise(eps, str(name), miss_rate, miss_mode)
    return (rec, eps) if return_episodes else rec


def _file_label(agent: str) -> str:
    """What ``{agent}`` in an output path becomes: a saved agent's file stem, else its name."""
    return Path(agent).stem if agent.endswith(".zip") else agent.replace("/", "_")


def main(argv: Sequence[str] | None = None) -> dict[str, Any] | list[dict[str, Any]]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--agent", required=True, nargs="+",
                    help="planner name, shipped agent name, or path to an SB3 .zip; of several agents, those that "
                         "drive on forecasts (not the oracle) share each forecast (agents.shared_evaluation; the "
                         "same episodes), the others run alone")
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--miss-rate", type=float, default=0.0)
    ap.add_argument("--miss-mode", default="iid", help="iid | track | occlusion")
    ap.add_argument("--scenario", default="crossing")
    ap.add_argument("--seeds", default=None, help="A-B inclusive (default 1000-1499, the test seeds)")
    ap.add_argument("--forecaster", default=None, help="override the forecaster of an agent that uses one")
    ap.add_argument("--forecast-every", type=forecast_every_arg, default=None,
                    help="run the forecaster every K env steps, the last forecast moved on in between "
                         "(CrowdNavEnv forecast_every; default: the agent's own, 1 for planners)")
    ap.add_argument("--forecast-between", default=None,
                    help="with --forecast-every: a cheaper forecaster run at the steps between, fused cell-wise (max) "
                         "with the moved-on forecast (CrowdNavEnv forecast_between), e.g. constant_velocity_coast")
    ap.add_argument("--json", default=None, help="write the record here ({agent} in the path: one file per agent)")
    ap.add_argument("--per-episode", default=None,
                    help="write per-episode outcomes here, for paired tests ({agent} in the path: one file per agent)")
    ap.add_argument("--video", default=None, help="write the first 3 episodes as .mp4/.gif")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads for a learned forecaster/policy (batch-1 inference: more threads on a "
                         "busy 2-core machine measured 20x slower)")
    ap.add_argument("--workers", type=int, default=1,
                    help="processes to spread the episodes over (one per core; the same outcomes of the same "
                         "seeds); with several agents each process takes a run of seeds and they share forecasts in it")
    a = ap.parse_args(argv)
    if a.workers < 1:
        ap.error(f"--workers must be >= 1, got {a.workers}")
    if a.forecast_between is not None and a.forecast_every == 1:
        ap.error(f"--forecast-between {a.forecast_between} runs at the steps between forecasts: "
                 "not with --forecast-every 1")
    seeds = parse_seeds(a.seeds) if a.seeds else None
    many = len(a.agent) > 1
    if many:
        for flag, path in (("--json", a.json), ("--per-episode", a.per_episode)):
            if path and "{agent}" not in path:
                ap.error(f"{flag} {path!r} with several agents: put {{agent}} in the path (one file per agent)")
        for flag, value in (("--forecaster", a.forecaster), ("--video", a.video), ("--forecast-every", a.forecast_every),
                            ("--forecast-between", a.forecast_between)):
            if value is not None:
                ap.error(f"{flag} takes one agent")
        labels = [_file_label(n) for n in a.agent]
        if len(set(labels)) < len(labels) and (a.json or a.per_episode):
            ap.error(f"agents {a.agent} would write to the same {{agent}} file: give distinct names")
        from .shared_evaluation import evaluate_agents

        results = evaluate_agents(a.agent, a.episodes, a.miss_rate, a.miss_mode, a.scenario, seeds,
                                  progress=not a.no_progress, threads=a.threads, workers=a.workers)
    else:
        results = [evaluate(a.agent[0], a.episodes, a.miss_rate, a.miss_mode, a.scenario, seeds, a.forecaster,
                            progress=not a.no_progress, return_episodes=True, video=a.video, threads=a.threads,
                            workers=a.workers, forecast_every=a.forecast_every,
                            forecast_between=a.forecast_between)]
    print(json.dumps([rec for rec, _ in results] if many else results[0][0], indent=2))
    for rec, eps in results:
        for path, obj in ((a.json, rec), (a.per_episode, eps)):
            if path:
                out = Path(path.replace("{agent}", _file_label(rec["agent"])))
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_text(json.dumps(obj, indent=2))
    return [rec for rec, _ in results] if many else results[0][0]


if __name__ == "__main__":
    main()
