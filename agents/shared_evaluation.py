"""Evaluate several agents that read the same forecaster, computing each forecast once.

Why: with the robot invisible (the default) and ``iid`` / ``track`` misses, the maps a seed shows
at step t do not depend on what the robot does, so every agent driven by, say, refined CrowdMAC
asks for the same forecasts on that seed until its episode ends. In ``benchmarks/robustness.py``
up to four agents share each CrowdMAC variant, and a batch-1 CrowdMAC forecast (54-106 ms in fp32
on a 2-core CPU) costs 6-12 whole steps of a planner without one (8.4-8.8 ms a step in the six
planners' 500-episode reruns of 17 Dec, two processes side by side). The agents run seed by seed, each forecaster behind a
:class:`~crowdnav_env.forecasters.MemoForecaster` that answers a map sequence it has seen from
memory and forgets everything after each seed (memory stays at one episode's forecasts). The
CrowdMAC variants (plain, refined, tracks) also share one base model and its answers
(``crowdmac.shared_base``), so the transformer runs once per map sequence for all of them.

Exact, not approximate: the memo is keyed by a digest of the forecaster's input, and a miss is
forecast at batch 1 as the env would, so each agent's episodes are the ones
:func:`agents.evaluate.evaluate` gives it alone (tested). Where the maps do depend on the robot
(``occlusion`` misses, a visible robot) the memo simply hits less often.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Sequence

from crowdnav_env.env import CrowdNavEnv
from crowdnav_env.forecasters import MemoForecaster, is_oracle, resolve_forecaster

from .evaluate import TEST_SEEDS, forecast_between_of, forecast_every_of, resolve_agent, run_episode, set_threads, summarise


def shares_forecasts(spec: Any) -> bool:
    """Whether an agent whose env takes forecaster ``spec`` (a name or an object) can share its
    forecasts: it reads one, and not the oracle, which reads the simulator."""
    return spec is not None and not (spec == "oracle" if isinstance(spec, str) else is_oracle(spec))


def evaluate_sharing_forecasts(agents: Sequence[str | Path | Any], episodes: int = 500, miss_rate: float = 0.0,
                               miss_mode: str = "iid", scenario: str = "crossing", seeds: Sequence[int] | None = None,
                               progress: bool = True, threads: int | None = 1,
                               ) -> list[tuple[dict[str, Any], list[dict[str, Any]]]]:
    """``(record, per-episode list)`` per agent, in order, as :func:`agents.evaluate.evaluate`
    with ``return_episodes=True`` gives each alone. Every agent must read a forecaster that can be
    remembered (not the oracle, which reads the simulator); agents on the same one share its
    answers, and CrowdMAC's variants also share their base model's (``crowdmac.shared_base``)."""
    if not agents:
        raise ValueError("no agents to evaluate")
    loaded = [resolve_agent(a) for a in agents]
    if threads is not None:  # after loading: PolicyAgent.load sets 1 thread for itself
        set_threads(threads)
    names = [a if isinstance(a, str) else getattr(obj, "name", type(obj).__name__)  # as evaluate() names them
             for a, obj in zip(agents, loaded)]
    def rate(obj: Any) -> tuple[int, str | None]:  # how often the agent's env forecasts (CrowdNavEnv)
        return forecast_every_of(obj), forecast_between_of(obj)

    envs: dict[Any, CrowdNavEnv] = {}  # (forecaster spec, rate) -> an env whose forecaster is its memo
    for name, obj in zip(names, loaded):
        spec = getattr(obj, "forecaster", None)
        if spec is None:
            raise ValueError(f"agent {name!r} reads no forecaster: evaluate it with agents.evaluate.evaluate")
        if not shares_forecasts(spec):
            raise ValueError(f"agent {name!r} reads {spec!r}, which needs the simulator and cannot be shared")
        if (spec, rate(obj)) not in envs:
            envs[spec, rate(obj)] = CrowdNavEnv(scenario=scenario, miss_rate=miss_rate, miss_mode=miss_mode,
                                                forecaster=MemoForecaster(resolve_forecaster(spec)),
                                                forecast_every=rate(obj)[0], forecast_between=rate(obj)[1])
    seeds = list(TEST_SEEDS if seeds is None else seeds)
    if episodes > len(seeds):
        raise ValueError(f"{episodes} episodes requested but only {len(seeds)} seeds given")
    it = seeds[:episodes]
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=f"{len(loaded)} agents sharing forecasts, miss={miss_rate}", leave=False, file=sys.stderr)
    runs: list[list[dict[str, Any]]] = [[] for _ in loaded]
    for seed in it:
        for agent, eps in zip(loaded, runs):
            eps.append(run_episode(envs[agent.forecaster, rate(agent)], agent, int(seed)))
        for env in envs.values():
            env.forecaster.forget()  # the next seed's maps differ from this one's
    return [(summarise(eps, name, miss_rate, miss_mode), eps) for name, eps in zip(names, runs)]


_WORKER: dict[str, Any] = {}  # an evaluation worker's agents (as given and loaded) and arguments


def _init_agents_worker(agents: list, kwargs: dict[str, Any]) -> None:
    _WORKER.update(names=agents, loaded=[resolve_agent(a) for a in agents], kwargs=kwargs)


def _agents_chunk(seeds: list[int]) -> list[tuple[dict[str, Any], list[dict[str, Any]]]]:
    """One worker's share of :func:`evaluate_agents`: the same call on a contiguous run of seeds,
    with the agents the worker loaded once (one process would reuse them too)."""
    out = evaluate_agents(_WORKER["loaded"], len(seeds), seeds=seeds, progress=False, **_WORKER["kwargs"])
    return [(dict(rec, agent=name) if isinstance(name, str) else rec, eps)  # a name stays the name given
            for name, (rec, eps) in zip(_WORKER["names"], out)]


def evaluate_agents(agents: Sequence[str | Path | Any], episodes: int = 500, miss_rate: float = 0.0,
                    miss_mode: str = "iid", scenario: str = "crossing", seeds: Sequence[int] | None = None,
                    progress: bool = True, threads: int | None = 1,
                    workers: int = 1) -> list[tuple[dict[str, Any], list[dict[str, Any]]]]:
    """``(record, per-episode list)`` per agent, in order: the agents that read a forecaster other
    than the oracle share forecasts (:func:`evaluate_sharing_forecasts`), the others are evaluated
    alone (:func:`agents.evaluate.evaluate`); each gets the episodes it gets alone either way.

    ``workers`` > 1 hands short contiguous runs of the seeds to that many spawned processes (agents
    given by name or path; each process loads them once) and joins each agent's episodes in seed
    order: the same episodes, since an episode depends only on its seed
    (:func:`agents.evaluate.run_episodes_parallel`) and the memo forgets each seed's forecasts anyway."""
    from . import forecaster_of
    from .evaluate import evaluate, seed_chunks
    from .workers import spawn_map

    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if workers > 1:
        all_seeds = list(TEST_SEEDS if seeds is None else seeds)
        if episodes > len(all_seeds):
            raise ValueError(f"{episodes} episodes requested but only {len(all_seeds)} seeds given")
        kwargs = {"miss_rate": miss_rate, "miss_mode": miss_mode, "scenario": scenario, "threads": threads}
        parts = spawn_map(_agents_chunk, seed_chunks(all_seeds[:episodes], workers), workers, _init_agents_worker,
                          (list(agents), kwargs), desc=f"{len(agents)} agents sharing forecasts, miss={miss_rate}",
                          unit="seed", total=episodes, count=lambda part: len(part[0][1]), progress=progress)
        out = []
        for i in range(len(agents)):
            eps = [e for part in parts for e in part[i][1]]
            rec = parts[0][i][0]
            out.append((summarise(eps, rec["agent"], rec["miss_rate"], rec["miss_mode"]), eps))
        return out

    specs = [forecaster_of(str(a)) if isinstance(a, (str, Path)) else getattr(a, "forecaster", None) for a in agents]
    shareable = [i for i, spec in enumerate(specs) if shares_forecasts(spec)]
    out: dict[int, tuple[dict[str, Any], list[dict[str, Any]]]] = {}
    if shareable:
        shared = evaluate_sharing_forecasts([agents[i] for i in shareable], episodes, miss_rate, miss_mode, scenario,
                                            seeds, progress, threads)
        out.update(zip(shareable, shared))
    for i, agent in enumerate(agents):
        if i not in out:
            out[i] = evaluate(agent, episodes, miss_rate, miss_mode, scenario, seeds, progress=progress,
                              return_episodes=True, threads=threads)
    return [out[i] for i in range(len(agents))]
