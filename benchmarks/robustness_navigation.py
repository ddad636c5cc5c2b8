"""Navigation part of ``benchmarks/robustness.py``: every shipped agent and planner x miss rate.

Paired: every agent meets the same test seeds (1000, 1001, ...) at every miss rate. Writes
``navigation.json`` (records of ``agents.evaluate``), ``navigation.md`` and
``navigation_robustness.png`` (collision rate against miss rate, 95% Wilson intervals).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from benchmarks.parallel import JobList

NAV_RATES = (0.0, 0.3, 0.5)
QUICK_NAV_RATES = (0.0, 0.3)
FORECAST_POLICIES = ("ppo_crowdmac", "ppo_crowdmac_tracks")  # each compared with ppo_past, seed for seed
# The control of the forecast policies' observation layout and training recipe: copy-last "forecasts"
# in the same crops, trained on the same crowd pool, so it differs from them only in what the
# forecast knows about the future (agents/README.md).
LAYOUT_CONTROL = "ppo_persistence"
# The plan policy (agents/plan_policy.py): PPO scoring the MPC's candidate plans; its forecast agent
# against its past-only agent (the current map held still), with its own oracle agent for the gap.
PLAN_COMPARISON = ("ppo_plan_crowdmac_tracks", "ppo_plan_past", "ppo_plan_oracle")
# The same policy taught by DAgger to pick the oracle planner's plan (agents/imitation.py), no PPO
DAGGER_COMPARISON = ("dagger_plan_crowdmac_tracks", "dagger_plan_past", "dagger_plan_oracle")
# Those students, each then trained by PPO on the pool of 40 crowds (agents.train --init-from)
DAGGER_PPO_COMPARISON = ("dagger_ppo_plan_crowdmac_tracks", "dagger_ppo_plan_past", "dagger_ppo_plan_oracle")
# The same two stages with a teacher on the student's own input (the MPC on its forecast; for past, on the
# current map held still); the oracle agents are the ones above: their teacher already reads their input
DAGGER_OWN_COMPARISON = ("dagger_own_plan_crowdmac_tracks", "dagger_own_plan_past", "dagger_plan_oracle")
DAGGER_OWN_PPO_COMPARISON = ("dagger_own_ppo_plan_crowdmac_tracks", "dagger_own_ppo_plan_past", "dagger_ppo_plan_oracle")
# The plan policy's three recipes on the online tracker's forecasts (no learned forecaster), and the DAgger
# recipes on its tracks moved by the fitted social force, each against the past-only and oracle agents of its
# recipe (the DAgger student alone is trained on the way, not shipped)
ONLINE_COMPARISONS = (("ppo_plan_constant_velocity_online", "ppo_plan_past", "ppo_plan_oracle"),
                      ("dagger_plan_constant_velocity_online", "dagger_plan_past", "dagger_plan_oracle"),
                      ("dagger_ppo_plan_constant_velocity_online", "dagger_ppo_plan_past", "dagger_ppo_plan_oracle"),
                      ("dagger_plan_social_force_fit_online", "dagger_plan_past", "dagger_plan_oracle"),
                      ("dagger_ppo_plan_social_force_fit_online", "dagger_ppo_plan_past", "dagger_ppo_plan_oracle"))
# (policy, baseline, oracle) triples of ppo_comparison, each seed for seed
PPO_COMPARISONS = (*((name, "ppo_past", "ppo_oracle") for name in FORECAST_POLICIES),
                   (LAYOUT_CONTROL, "ppo_past", "ppo_oracle"),
                   *((name, LAYOUT_CONTROL, "ppo_oracle") for name in FORECAST_POLICIES), PLAN_COMPARISON,
                   DAGGER_COMPARISON, DAGGER_PPO_COMPARISON, DAGGER_OWN_COMPARISON, DAGGER_OWN_PPO_COMPARISON,
                   *ONLINE_COMPARISONS)
# every shipped seed of these is evaluated
POLICY_SEEDS_COMPARED = ("ppo_past", *FORECAST_POLICIES, LAYOUT_CONTROL, "ppo_oracle", *PLAN_COMPARISON,
                         *DAGGER_COMPARISON, *DAGGER_PPO_COMPARISON, *DAGGER_OWN_COMPARISON[:2],
                         *DAGGER_OWN_PPO_COMPARISON[:2], *(triple[0] for triple in ONLINE_COMPARISONS))
DEFAULT_EPISODES = 4  # per (agent, miss rate) in the default run, sized to fit 5 minutes on the slowest 2-core
# machine measured (docs/speed.md); docs/results: 20; --episodes 500 for the protocol


# a shared job's seeds: few, so that the dearest jobs (CrowdMAC's family, ~20 s a seed on a slow core) pack
# evenly onto the cores; a process loads its agents once whatever the job size (_AGENTS)
SEEDS_PER_SHARED_JOB = 2
_AGENTS: dict[str, object] = {}  # this process's loaded agents (a worker runs many jobs)


def evaluation_job(job: tuple[tuple[str, ...], float, tuple[int, ...], int | None]) -> list[list[dict]]:
    """(agent names, miss rate, seeds, torch threads) -> each agent's per-episode list: a job of
    :func:`benchmarks.parallel.run_jobs`. Several names share their forecasts
    (:mod:`agents.shared_evaluation`); each gets the episodes it would get alone."""
    from agents import load
    from agents.evaluate import evaluate
    from agents.shared_evaluation import evaluate_sharing_forecasts

    names, rate, seeds, threads = job
    if len(names) == 1:
        return [evaluate(names[0], episodes=len(seeds), miss_rate=rate, seeds=seeds, progress=False,
                         return_episodes=True, threads=threads)[1]]
    for name in names:
        if name not in _AGENTS:
            _AGENTS[name] = load(name)
    agents = [_AGENTS[name] for name in names]  # planners and policies reset themselves per episode
    return [eps for _, eps in evaluate_sharing_forecasts(agents, episodes=len(seeds), miss_rate=rate, seeds=seeds,
                                                         progress=False, threads=threads)]


def forecast_family(forecaster: str | None) -> str | None:
    """Which agents share work in one job: those on one forecaster, and all of CrowdMAC's variants
    together (they share a base model, ``crowdmac.shared_base``); None for agents that read no
    forecaster or the oracle (it reads the simulator)."""
    from agents.shared_evaluation import shares_forecasts

    if not shares_forecasts(forecaster):
        return None
    return "crowdmac" if forecaster.startswith("crowdmac") else forecaster


def evaluation_jobs(evals: list[tuple[str, float]], seeds: list[int], threads: int | None
                    ) -> list[tuple[tuple[str, ...], float, tuple[int, ...], int | None]]:
    """The (agent, miss rate) evaluations as jobs. Agents of one :func:`forecast_family` at one rate
    form jobs of :data:`SEEDS_PER_SHARED_JOB` seeds each; every other agent is a job of its own over
    every seed. Why: a learned forecast is most of an evaluation's time (see
    :func:`_evaluation_cost`); in a shared job each variant's forecast is computed once for all
    its agents, and CrowdMAC's base pass once for all twelve."""
    from agents import forecaster_of

    groups: dict[tuple, list[str]] = {}
    for name, rate in evals:
        family = forecast_family(forecaster_of(name))
        groups.setdefault(("agent", name, rate) if family is None else ("family", family, rate), []).append(name)
    jobs = []
    for key, names in groups.items():
        size = len(seeds) if len(names) == 1 else SEEDS_PER_SHARED_JOB
        jobs += [(tuple(names), key[2], tuple(seeds[i:i + size]), threads) for i in range(0, len(seeds), size)]
    return jobs


def merge_episodes(evals: list[tuple[str, float]], jobs: list[tuple], done: list[list[list[dict]]]
                   ) -> dict[tuple[str, float], list[dict]]:
    """Each (agent, rate)'s episodes from its jobs' results, in seed order (the record's bootstrap
    interval depends on the order), checked to cover the seeds once each."""
    per_episode: dict[tuple[str, float], list[dict]] = {key: [] for key in evals}
    for job, episode_lists in zip(jobs, done):
        if len(episode_lists) != len(job[0]):
            raise ValueError(f"a job of {job[0]} returned {len(episode_lists)} episode lists")
        for name, eps in zip(job[0], episode_lists):
            if [e["seed"] for e in eps] != list(job[2]):
                raise ValueError(f"{name} at miss {job[1]}: the episodes do not match the job's seeds")
            per_episode[(name, job[1])] += eps
    for (name, rate), eps in per_episode.items():
        got = [e["seed"] for e in eps]
        if got != sorted(set(got)):
            raise ValueError(f"{name} at miss {rate}: seeds out of order or repeated")
    return per_episode


def _evaluation_cost(job: tuple[tuple[str, ...], float, tuple[int, ...], int | None]) -> float:
    """A rough guess of a job's run time in core-seconds, only to send the slow ones first (beside
    the forecast part's jobs, :func:`benchmarks.parallel.run_job_lists`): a step's CrowdMAC forecasts
    (base and both heads, batch 1, fp32) cost ~30x a whole step without one, and a shared job
    computes them once for all its agents."""
    from agents import forecaster_of

    learned = any((forecaster_of(name) or "").startswith("crowdmac") for name in job[0])
    return len(job[2]) * (0.4 * len(job[0]) + (12.0 if learned else 0.0))


def navigation_part(args) -> JobList:
    """Every (agent, miss rate) evaluation as jobs; their ``finish`` writes ``navigation.json``,
    ``navigation.md`` and the plot, and returns the records."""
    from agents import available, seeds_of
    from agents.evaluate import TEST_SEEDS
    from benchmarks.parallel import JobList

    rates = QUICK_NAV_RATES if args.quick else NAV_RATES
    episodes = args.episodes or (4 if args.quick else (500 if args.full else DEFAULT_EPISODES))
    if not 1 <= episodes <= len(TEST_SEEDS):
        raise ValueError(f"--episodes {episodes}: the navigation part has {len(TEST_SEEDS)} test seeds")
    names = available()
    if args.quick:
        names = [n for n in names if n in ("straight", "reactive", "forecast_mpc_oracle")]
    # every agent at every rate, then the other training seeds of the PPO agents (for ppo_comparison);
    # evaluate(name) runs a PPO agent's lowest seed, which stands in for that seed's own evaluation
    stems = {} if args.quick else {name: seeds_of(name) for name in POLICY_SEEDS_COMPARED if name in names}
    evals = [(name, rate) for name in names for rate in rates]
    evals += [(stem, rate) for seeds in stems.values() for rate in rates for stem in seeds[1:]]
    jobs = evaluation_jobs(evals, list(TEST_SEEDS)[:episodes], args.threads)
    return JobList(evaluation_job, jobs, _evaluation_cost,
                   lambda done: write_navigation(evals, jobs, done, stems, rates, episodes, Path(args.out)))


def write_navigation(evals, jobs, done, stems: dict, rates, episodes: int, out: Path) -> list[dict]:
    from agents.evaluate import paired_collision_test, summarise

    names = {name for name, _ in evals}

    per_episode = merge_episodes(evals, jobs, done)
    records = [summarise(per_episode[(name, rate)], name, rate, "iid") for name, rate in evals]
    for name, seeds in stems.items():
        for rate in rates if seeds else ():
            per_episode[(seeds[0], rate)] = per_episode[(name, rate)]
    (out / "navigation.json").write_text(json.dumps(records, indent=1))
    tests = []
    for learned in ("forecast_mpc", "forecast_mpc_crowdmac_refined", "forecast_mpc_crowdmac_tracks",
                    "forecast_mpc_crowdmac_tracks_dropouts", "forecast_mpc_crowdmac_tracks_online"):  # CrowdMAC's
        if learned not in names:
            continue
        for other in ("forecast_mpc_constant_velocity", "forecast_mpc_constant_velocity_coast",
                      "forecast_mpc_constant_velocity_online", "reactive", "forecast_mpc_persistence"):
            if other in names:
                for rate in rates:
                    t = paired_collision_test(per_episode[(learned, rate)], per_episode[(other, rate)])
                    tests.append((learned, other, rate, t))
    table = navigation_table(records, tests) + ppo_comparison(per_episode, rates)
    (out / "navigation.md").write_text(f"# Navigation robustness ({episodes} paired episodes per cell)\n\n" + table)
    plot_navigation(records, out / "navigation_robustness.png")
    print(table)
    print(f"wrote {out / 'navigation.json'}, {out / 'navigation.md'}, {out / 'navigation_robustness.png'}"
          + ("" if episodes >= 500 else f" ({episodes} episodes per cell; --episodes 500 or --full for the protocol)"))
    return records


def navigation_table(records: list[dict], tests=()) -> str:
    lines = ["| agent | miss rate | collision [95% CI] | success | timeout | time to goal (s) | min gap (m) | discomfort |",
             "|---|---|---|---|---|---|---|---|"]
    for r in records:
        lo, hi = r["collision_rate_ci"]
        lines.append(f"| {r['agent']} | {r['miss_rate']:.1f} | {r['collision_rate']:.2f} [{lo:.2f}, {hi:.2f}] | "
                     f"{r['success_rate']:.2f} | {r['timeout_rate']:.2f} | {r['nav_time_s']:.1f} | "
                     f"{r['min_distance_m']:.2f} | {r['discomfort_freq']:.3f} |")
    if tests:
        lines += ["", "Paired exact McNemar tests on per-seed collisions (a = the CrowdMAC planner, b = the other; "
                  "forecast_mpc = CrowdMAC forecasts):", "",
                  "| a | b | miss rate | result |", "|---|---|---|---|"]
        for learned, other, rate, t in tests:
            res = json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in t.items()})
            lines.append(f"| {learned} | {other} | {rate:.1f} | {res} |")
    return "\n".join(lines) + "\n"


def ppo_comparison(per_episode: dict, rates) -> str:
    """Issue 5's check, seed for seed (k-th shipped seed of each): does a forecast policy
    (:data:`FORECAST_POLICIES`) collide less than ``ppo_past``, and than :data:`LAYOUT_CONTROL`,
    which sees the same crops without any knowledge of the future? And the plan policy's forecast
    agent than its past-only one (:data:`PLAN_COMPARISON`, taught by DAgger :data:`DAGGER_COMPARISON`, then
    also by PPO :data:`DAGGER_PPO_COMPARISON`; the same with a teacher on the student's own input,
    :data:`DAGGER_OWN_COMPARISON`, :data:`DAGGER_OWN_PPO_COMPARISON`; each with its own oracle agent)? McNemar on the
    paired episodes, the relative reduction, and the share of the gap to the oracle agent that is closed:
    (baseline - policy) / (baseline - oracle) (:func:`agents.compare.compare`). Absolute rates stand
    beside both. Where a pair has several seeds, a last row per rate pools them
    (:func:`agents.compare.pooled`). Pairs whose agents are not all shipped are left out."""
    from agents import seeds_of
    from agents.compare import compare, pooled

    lines = []
    for name, baseline, oracle in PPO_COMPARISONS:
        by_rate: dict[float, list[dict]] = {r: [] for r in rates}
        for pol, base, orc in zip(seeds_of(name), seeds_of(baseline), seeds_of(oracle)):
            for r in rates:
                if not all((stem, r) in per_episode for stem in (pol, base, orc)):
                    continue
                res = compare(per_episode[(pol, r)], per_episode[(base, r)], per_episode[(orc, r)])
                by_rate[r].append(res)
                lines.append(_comparison_row(f"{pol} / {base} / {orc}", r, res))
        for r, results in by_rate.items():
            if len(results) > 1:
                lines.append(_comparison_row(f"{name} / {baseline}: {len(results)} seeds pooled", r, pooled(results)))
    if not lines:
        return ""
    return ("\nForecasts in a learned policy (issue 5): each policy against a baseline of the same training "
            f"seed (`ppo_past`, and `{LAYOUT_CONTROL}`: the same forecast crops and crowd pool, copy-last forecasts; "
            "the plan policy, learned by PPO or by DAgger, against its own past-only agent), "
            "paired episodes; reduction = (baseline - policy) / baseline, gap closed = (baseline - policy) / "
            "(baseline - oracle); pooled rows sum the seeds' discordant episodes under one exact test:\n\n"
            "| policy / baseline / oracle | miss rate | collision policy | baseline | oracle | discordant (policy only / "
            "baseline only) | p | reduction | gap closed |\n|---|---|---|---|---|---|---|---|---|\n"
            + "\n".join(lines) + "\n")


def _comparison_row(label: str, rate: float, res: dict) -> str:
    import math

    c, p, o = (res[k]["collision_rate"] for k in ("a", "b", "oracle"))
    t = res["collisions"]
    rel = "n/a (baseline 0)" if math.isnan(res["collision_reduction"]) else f"{res['collision_reduction']:+.1%}"
    gap = "n/a (oracle no better)" if math.isnan(res["gap_closed"]) else f"{res['gap_closed']:+.1%}"
    return (f"| {label} | {rate:.1f} | {c:.3f} | {p:.3f} | {o:.3f} | {t['a_only']} / {t['b_only']} | "
            f"{t['p_value']:.3g} | {rel} | {gap} |")


def plot_navigation(records: list[dict], path) -> None:
    import matplotlib

    from agents import _split_seed

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for name in sorted({r["agent"] for r in records if _split_seed(r["agent"])[1] is None}):  # seeds: table only
        rows = sorted((r["miss_rate"], r["collision_rate"], *r["collision_rate_ci"]) for r in records if r["agent"] == name)
        x, y, lo, hi = (np.array(v) for v in zip(*rows))
        style = dict(lw=2.5, marker="o") if name == "forecast_mpc" else dict(lw=1.3, marker=".")
        ax.errorbar(x, y, yerr=[y - lo, hi - y], capsize=3, label=name, **style)
    ax.set_xlabel("miss-detection rate (iid)")
    ax.set_ylabel("collision rate")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
