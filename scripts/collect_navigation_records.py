"""Gather the 500-episode records behind the README's navigation table into one committed file
(on the test seeds 1000-1499; one set, ``second_seeds_fp32``, on seeds 1500-1999).

The evaluations themselves (``python -m agents.evaluate --episodes 500 --json ... --per-episode ...``)
wrote their files under the git-ignored ``runs/``; this copies each record and its per-seed outcomes
into ``docs/records/navigation_500.json`` so that the table, its paired tests and
``benchmarks/plot_navigation_records.py`` can be checked from the repository alone. It reads only
files that exist on the machine that ran the evaluations (for ``--set fp32``, the 2-core fp32
machine of 16-17 Dec 2026; each set's description says which); elsewhere it stops and names the
first missing one.

``python scripts/collect_navigation_records.py [--set NAME] [--out FILE]`` (NAME: a key of ``SETS``)

``--set tracks_tuned_bf16`` / ``tracks_tuned_fp32`` gather ``docs/records/tracks_tuned_*.json``: the
tracks planner with the shared setting and with its own (``forecast_mpc_crowdmac_tracks_tuned``),
run together on the bf16 machine on 17 Dec, one shared-forecast run per miss rate, with CrowdMAC
in bf16 (``runs/s23/test``) and forced to fp32 (``CROWDMAC_DTYPE=fp32``, ``runs/s23/fp32``).
``--set trackers_tuned_fp32`` gathers ``docs/records/trackers_tuned_fp32.json``: the two trackers'
planners with the shared setting and with their own (``*_tuned``), on the fp32 machine of 20 Dec
(``runs/s24/test``). ``--set track_misses_fp32``: seven planners under persistent dropouts
(``--miss-mode track``), ``runs/s24/track``; the tracks pair's files there were joined from two
halves of the seeds by ``agents.evaluate.summarise``. ``--set dropouts_head_fp32`` /
``dropouts_head_track_fp32``: the tracks head fine-tuned on persistent dropouts too
(``crowdmac_tracks_dropouts``), both settings, under iid misses at 0 and at 0.3 (at 0.3 seeds
1000-1249 on 21 Dec, ``runs/s25/test``, and 1250-1499 in a second session that day,
``runs/s26/test2``, joined into ``runs/s26/test`` by the evaluator's own summary; at 0 all 500
in that second session, ``--workers 2``, written to ``runs/s26/test0`` and copied into
``runs/s26/test``) and under track misses at 0.3 (``runs/s25/track``;
``agents.evaluate --workers 2`` with both agents). ``--set dropouts_head_retuned_fp32``: that head
with its own caution (``forecast_mpc_crowdmac_tracks_dropouts_retuned``) at miss 0, ``runs/s27/test``
(a third session on 21 Dec, ``agents.evaluate --workers 2``), and at 0.3, ``runs/s28/test`` (a fourth). ``--set max_coast_fp32``: the planner
on the cell-wise larger of that head's and the coasting tracker's forecast
(``forecast_mpc_crowdmac_tracks_dropouts_max_coast_tuned``), ``runs/s28/test`` (a fourth session).
``--set social_force_fp32``: the planners on the social-force rollout of the coasting tracks
(``forecast_mpc_social_force`` and ``..._tuned``), one shared-forecast run per miss rate, ``runs/s29/test``
(22 Dec, ``agents.evaluate --workers 2``). ``--set social_force_fit_fp32``: the same with each person's
desired velocity solved from the crowd model (``forecast_mpc_social_force_fit`` and ``..._tuned``),
``runs/s30/test`` (a second session on 22 Dec, the same command). ``--set plan_policy_fp32``: the PPO
agents of the plan policy (``ppo_plan_past``, ``ppo_plan_crowdmac_tracks``, ``ppo_plan_oracle``; three
training seeds each; not shipped, the past and oracle agents on the CrowdMAC agents' crowd pool,
``ppo_plan_past_pool`` and ``ppo_plan_oracle_pool``, and three agents continued to 200k steps,
``*_200k``, one of them to 400k; ``agents/plan_policy.py``),
``runs/s31/eval`` (a third session on 22 Dec; ``agents.evaluate``, the CrowdMAC agent with ``--workers 2``)
and ``runs/s32/eval`` (the next sessions, the same command: the CrowdMAC agent's seed 0 at miss 0,
every agent's seed 2, the CrowdMAC one's seed 1, the controls and the longer runs);
``--set forecast_every_fp32``: the forecaster run every 3 steps (``forecast_every=3``), the tracks
planner and a plan-policy agent trained so, each also with the coasting tracker between the runs,
``runs/s37/eval`` (24 Dec); ``--set forecast_every_tuned_fp32``: the same tracks planner with its
coasting tracker between, at the caution tuned for it (``forecast_mpc_crowdmac_tracks_tuned``),
``runs/s38/eval`` (a second session on 24 Dec, ``CROWDMAC_DTYPE=fp32``); ``--set second_seeds_fp32``:
that planner, the tuned coasting tracker and the tracks planner every step at its tuned caution on
a second set of 500 seeds, 1500-1999 (used by no tuning or training), ``runs/s39/eval`` (25 Dec);
``--set social_force_online`` / ``social_force_online_track`` / ``social_force_online_second``: the online
tracker's tracks moved by the fitted social force (``forecast_mpc_social_force_fit_online`` and ``..._tuned``,
one shared-forecast run per setting) under iid misses on the test seeds, under dropouts, and on the second
seed set, ``runs/s43/test`` and ``runs/s43/second`` (25 Dec, ``agents.evaluate --workers 2``);
``--set dagger_social_force_online``: the plan policy's imitation-then-PPO recipe trained on those forecasts
(``dagger_ppo_plan_social_force_fit_online`` s0-s2), ``runs/s43/test``; ``--set dagger_online_swap``: the shipped ``dagger_ppo_plan_constant_velocity_online`` s0-s2 evaluated on
those forecasts instead of the ones they were trained on (``--forecaster social_force_fit_online``), ``runs/s43/swap``;
``--set cnn_plans``: the CNN of the ``ppo_*`` agents choosing among the plan policy's candidate plans (``--policy
cnn_plans``), taught by DAgger to pick the oracle planner's plan (``dagger_ppo_cnn_plans_*``, then PPO) or to fit
its scores of every plan (``dagger_soft_cnn_plans_*``, and for past and oracle ``dagger_soft_ppo_cnn_plans_*``
then PPO), seed 0 (and 1 for ``dagger_soft_*``), not shipped, ``runs/s45/test`` (25 Dec, ``runs/s45/eval_cnnp.sh``);
``--keep-recorded`` keeps the records whose folder was lost with its machine."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents.compare import OUTCOME_CODES  # the codes agents.compare --records reads

ROOT = Path(__file__).resolve().parents[1]
OUTCOME_CODE = {outcome: code for code, outcome in OUTCOME_CODES.items()}

PLANNERS = ["straight", "reactive", "forecast_mpc_persistence", "forecast_mpc_constant_velocity",
            "forecast_mpc_constant_velocity_coast", "forecast_mpc_oracle"]


def _pair(stem: str) -> tuple[str, str]:
    return f"{stem}.json", f"{stem}.episodes.json"


def sources() -> list[tuple[str, int | None, bool, dict[float, tuple[str, str]]]]:
    """Where each record lives, in the evaluation scripts' output folders of sessions 16-22: tuples of
    (agent, training seed or None, shipped, {miss rate: (record file, per-episode file)}), paths
    under runs/."""
    out: list[tuple[str, int | None, bool, dict[float, tuple[str, str]]]] = []
    for name in PLANNERS:
        out.append((name, None, True, {r: _pair(f"s19/recheck/{name}_m{r:.1f}") for r in (0.0, 0.3)}))
    for name in ("forecast_mpc", "forecast_mpc_crowdmac_refined"):
        out.append((name, None, True, {r: _pair(f"s21/fp32eval/{name}_m{r:.1f}") for r in (0.0, 0.3)}))
    out.append(("forecast_mpc_crowdmac_tracks", None, True,
                {0.0: _pair("s22/fp32eval/forecast_mpc_crowdmac_tracks_m0"),
                 0.3: _pair("s21/fp32eval/forecast_mpc_crowdmac_tracks_m0.3")}))
    out.append(("forecast_mpc_calibrated", None, True,
                {r: _pair(f"s22/fp32eval/forecast_mpc_calibrated_m{r:g}") for r in (0.0, 0.3)}))
    past = {0: "s16/eval/past_s0", 1: "s17/eval/ppo_past_s1", 2: "s18/eval/ppo_past_s2"}
    oracle = {0: "s17/eval/ppo_oracle_s0", 1: "s17/eval/ppo_oracle_s1", 2: "s18/eval/ppo_oracle_s2"}
    crowdmac = {0: "s21/fp32eval/ppo_crowdmac", 1: "s21/fp32eval/ppo_crowdmac_s1", 2: "s21/fp32eval/ppo_crowdmac_s2"}
    for agent, stems in (("ppo_past", past), ("ppo_oracle", oracle), ("ppo_crowdmac", crowdmac)):
        for seed, stem in stems.items():
            zero = "_m0.0" if stem.startswith("s21/") else "_m0"
            out.append((agent, seed, True, {0.0: _pair(stem + zero), 0.3: _pair(stem + "_m0.3")}))
    for seed in (0, 1, 2):
        out.append(("ppo_crowdmac_tracks", seed, True,
                    {0.0: _pair(f"s16/eval/tracks_s{seed}_m0"), 0.3: _pair(f"s16/eval/tracks_s{seed}_m0.3")}))
    for seed in (0, 1):
        out.append(("ppo_persistence", seed, True,
                    {0.0: _pair(f"s20/eval/persistence_s{seed}_m0"), 0.3: _pair(f"s20/eval/persistence_s{seed}_m0.3")}))
    for seed, folder in ((0, "s16"), (1, "s16"), (2, "s22")):  # the matched controls: ppo_past on the crowd pool
        out.append(("ppo_past_pool", seed, False,
                    {0.0: _pair(f"{folder}/eval/past_pool_s{seed}_m0"), 0.3: _pair(f"{folder}/eval/past_pool_s{seed}_m0.3")}))
    return out


TUNED_PAIR = ("forecast_mpc_crowdmac_tracks", "forecast_mpc_crowdmac_tracks_tuned")
Source = tuple[str, int | None, bool, dict[float, tuple[str, str]]]


def _planner_sources(names: tuple[str, ...], stem: str, rates: tuple[float, ...] = (0.0, 0.3)) -> list[Source]:
    """Shipped planners (no training seed), one ``agents.evaluate`` record + per-episode pair per rate;
    ``stem`` names the files under runs/, with ``{name}`` and ``{r}`` (the rate) filled in."""
    return [(name, None, True, {r: _pair(stem.format(name=name, r=r)) for r in rates}) for name in names]


def sources_tracks_tuned_bf16() -> list[tuple[str, int | None, bool, dict[float, tuple[str, str]]]]:
    """The tuned tracks planner and the shared setting beside it (bf16 machine, ``runs/s23/test``)."""
    return [(name, None, True, {r: (f"s23/test/{name}_m{r}.json", f"s23/test/{name}_m{r}_episodes.json")
                                for r in (0.0, 0.3)}) for name in TUNED_PAIR]


def sources_tracks_tuned_fp32() -> list[Source]:
    """The same pair with ``CROWDMAC_DTYPE=fp32`` (``agents.evaluate`` output in ``runs/s23/fp32``)."""
    return _planner_sources(TUNED_PAIR, "s23/fp32/{name}_m{r:g}")


TRACKERS = ("forecast_mpc_constant_velocity", "forecast_mpc_constant_velocity_tuned",
            "forecast_mpc_constant_velocity_coast", "forecast_mpc_constant_velocity_coast_tuned")


def sources_trackers_tuned_fp32() -> list[Source]:
    """The two trackers' planners with the shared setting and with ``CV_TUNED``, each pair on the same
    forecasts (fp32 machine, 20 Dec, ``agents.evaluate`` output in ``runs/s24/test``)."""
    return _planner_sources(TRACKERS, "s24/test/{name}_m{r:g}")


TRACK_MISS_PLANNERS = ("forecast_mpc_crowdmac_tracks", "forecast_mpc_crowdmac_tracks_tuned",
                       "forecast_mpc_constant_velocity_coast", "forecast_mpc_constant_velocity_coast_tuned",
                       "forecast_mpc_constant_velocity", "reactive", "forecast_mpc_oracle")


def sources_track_misses_fp32() -> list[Source]:
    """The tracks planner and the coasting tracker, each with the shared and its tuned setting, and
    constant velocity, ``reactive`` and the oracle planner (alone) under persistent dropouts
    (``--miss-mode track``, rate 0.3; AMD fp32 machine, 20 Dec, ``runs/s24/track``; the tracks pair
    ran as two halves of the seeds, joined by the evaluator's own summary)."""
    return _planner_sources(TRACK_MISS_PLANNERS, "s24/track/{name}", rates=(0.3,))


DROPOUTS_PAIR = ("forecast_mpc_crowdmac_tracks_dropouts", "forecast_mpc_crowdmac_tracks_dropouts_tuned")


def sources_dropouts_head_fp32() -> list[Source]:
    """The tracks head fine-tuned on persistent dropouts too, with the shared setting and with
    ``TRACKS_TUNED``, on the same forecasts, iid misses at 0 and 0.3 (AMD fp32 machine, 21 Dec; at
    0.3 two halves of the test seeds joined, all in ``runs/s26/test``)."""
    return _planner_sources(DROPOUTS_PAIR, "s26/test/{name}_m{r:g}")


def sources_dropouts_head_track_fp32() -> list[Source]:
    """The same pair under persistent dropouts (``--miss-mode track``, rate 0.3; ``runs/s25/track``)."""
    return _planner_sources(DROPOUTS_PAIR, "s25/track/{name}", rates=(0.3,))


def sources_dropouts_head_retuned_fp32() -> list[Source]:
    """The same head with its own caution (``DROPOUTS_TUNED``), iid misses at 0 (``runs/s27/test``) and
    at 0.3 (the next session, ``runs/s28/test``)."""
    name = "forecast_mpc_crowdmac_tracks_dropouts_retuned"
    return [(name, None, True, {0.0: _pair(f"s27/test/{name}_m0"), 0.3: _pair(f"s28/test/{name}_m0.3")})]


def sources_max_coast_fp32() -> list[Source]:
    """The dropouts head fused with the coasting tracker (``MaxForecaster``), ``MAX_COAST_TUNED``, iid
    misses (``runs/s28/test``)."""
    return _planner_sources(("forecast_mpc_crowdmac_tracks_dropouts_max_coast_tuned",), "s28/test/{name}_m{r:g}",
                            rates=(0.0,))


def sources_social_force_fp32() -> list[Source]:
    """The social-force forecaster's planners, the shared setting and ``SOCIAL_FORCE_TUNED``, on the same
    forecasts, iid misses at 0 and 0.3 (``runs/s29/test``)."""
    return _planner_sources(("forecast_mpc_social_force", "forecast_mpc_social_force_tuned"), "s29/test/{name}_m{r:g}")


def sources_social_force_fit_fp32() -> list[Source]:
    """The social force with desired velocities solved from the update (``social_force_fit``), the shared
    setting and ``SOCIAL_FORCE_FIT_TUNED``, on the same forecasts, iid misses at 0 and 0.3 (``runs/s30/test``)."""
    return _planner_sources(("forecast_mpc_social_force_fit", "forecast_mpc_social_force_fit_tuned"),
                            "s30/test/{name}_m{r:g}")


PLAN_AGENTS = ("ppo_plan_past", "ppo_plan_crowdmac_tracks", "ppo_plan_oracle")


def sources_plan_policy_fp32() -> list[Source]:
    """The plan policy's PPO agents, iid misses at 0 and 0.3, training seeds 0-2: seeds 0 and 1 of the
    past and oracle agents and seed 0 of the CrowdMAC one at 0.3 (``runs/s31/eval``), the rest
    (``runs/s32/eval``, the next sessions); not shipped: the controls ``ppo_plan_past_pool`` and
    ``ppo_plan_oracle_pool`` (seed 0: the past and oracle agents trained on the CrowdMAC agents' pool of
    40 crowds), and CrowdMAC seed 2 (miss 0 only), oracle seed 0 and the oracle pool control continued
    from their 40k point to 200k steps (``*_200k``), the last on to 400k (``*_400k``). A folder that
    did not survive its session's machine is collected with ``--keep-recorded``."""
    def session(name: str, seed: int, rate: float) -> str:
        first = (seed, rate) == (0, 0.3) if name == "ppo_plan_crowdmac_tracks" else seed < 2
        return "s31" if first else "s32"

    shipped = [(name, seed, True, {r: _pair(f"{session(name, seed, r)}/eval/{name}_s{seed}_m{r:g}") for r in (0.0, 0.3)})
               for name in PLAN_AGENTS for seed in (0, 1, 2)]
    controls = [(name, 0, False, {r: _pair(f"s32/eval/{name}_s0_m{r:g}") for r in (0.0, 0.3)})
                for name in ("ppo_plan_past_pool", "ppo_plan_oracle_pool")]
    # (agent, seed, steps, rates) continued past 40k; folders and records <agent>_s<seed>_<steps>
    longer = (("ppo_plan_crowdmac_tracks", 2, "200k", (0.0,)), ("ppo_plan_oracle", 0, "200k", (0.0, 0.3)),
              ("ppo_plan_oracle_pool", 0, "200k", (0.0, 0.3)), ("ppo_plan_oracle_pool", 0, "400k", (0.0, 0.3)))
    return [*shipped, *controls,
            *((f"{name}_{k}", seed, False, {r: _pair(f"s32/eval/{name}_s{seed}_{k}_m{r:g}") for r in rates})
              for name, seed, k, rates in longer)]


# the shipped online-tracker agents evaluated on the social-force forecast (sources_dagger_online_swap)
SWAPPED = "dagger_ppo_plan_constant_velocity_online@social_force_fit_online"
# agents evaluated from run folders named otherwise than the agent (runs/s33/agents/dag8_plan_<fc>_s<seed>,
# runs/s3[34]/agents/dag8ppo_plan_<fc>_s<seed>; seed 2's runs/s35/agents/dagger_ppo_plan_<fc>_s2 is named as shipped)
DAGGER_FORECASTS = ("past", "crowdmac_tracks", "oracle")
RUN_NAMES = {**{f"dagger_plan_{fc}": f"dag8_plan_{fc}" for fc in DAGGER_FORECASTS},
             **{f"dagger_ppo_plan_{fc}": f"dag8ppo_plan_{fc}" for fc in DAGGER_FORECASTS},
             "ppo_plan_constant_velocity_online": "ppo_plan_online",  # runs/s40/agents/ppo_plan_online_s<seed>
             "dagger_ppo_plan_constant_velocity_online_80k": "dagger_ppo_online_80k",  # runs/s41/agents/..._s0
             # evaluated by its shipped name with --forecaster social_force_fit_online (sources_dagger_online_swap)
             SWAPPED: "dagger_ppo_plan_constant_velocity_online"}


def sources_plan_dagger_fp32() -> list[Source]:
    """The plan policy taught by DAgger to pick the oracle MPC's plan (``dagger_plan_*``, agents/imitation.py;
    no PPO steps), training seeds 0 and 1 of the past, CrowdMAC and oracle agents, iid misses at 0 and
    0.3 (``runs/s33/eval``, ``agents.evaluate --workers 2``, the seed-1 past and oracle agents ``--workers 1``);
    and ``dagger_ppo_plan_*``, each of those students then trained by PPO for 40k steps on the pool of 40
    crowds (CrowdMAC seed 0 in ``runs/s33/eval``, seeds 0-1 of the rest in ``runs/s34/eval``), and their
    seed 2 (``python -m agents.ship --seeds 2``, ``runs/s35/eval``; its DAgger student is not shipped);
    and seed 0 of ``dagger_own_plan_*`` / ``dagger_own_ppo_plan_*`` (past, CrowdMAC), the same two stages
    with a teacher on the student's own input (``runs/s36/eval``, 24 Dec; not shipped)."""
    def session(fc: str, seed: int) -> str:
        return "s35" if seed == 2 else "s33" if (fc, seed) == ("crowdmac_tracks", 0) else "s34"

    own = [f"dagger_own_{stage}_{fc}" for stage in ("plan", "ppo_plan") for fc in ("past", "crowdmac_tracks")]
    return [*((f"dagger_plan_{fc}", seed, True, {r: _pair(f"s33/eval/dag8_{fc}_s{seed}_m{r:g}") for r in (0.0, 0.3)})
              for fc in DAGGER_FORECASTS for seed in (0, 1)),
            *((f"dagger_ppo_plan_{fc}", seed, True,
               {r: _pair(f"{session(fc, seed)}/eval/dag8ppo_{fc}_s{seed}_m{r:g}") for r in (0.0, 0.3)})
              for fc in DAGGER_FORECASTS for seed in (0, 1, 2)),
            *((name, 0, False, {r: _pair(f"s36/eval/{name}_s0_m{r:g}") for r in (0.0, 0.3)}) for name in own)]


def sources_forecast_every_fp32() -> list[Source]:
    """The forecaster run every 3 env steps, the last forecast moved on in between (CrowdNavEnv
    ``forecast_every=3``): the tracks planner evaluated so (``agents.evaluate --forecast-every 3``) and
    the plan policy trained and evaluated so (``ppo_plan_crowdmac_tracks_every3``, seed 0, the shipped
    recipe plus ``--forecast-every 3``); each also with the coasting tracker fused in at the steps
    between (``forecast_between``: ``..._every3+constant_velocity_coast``, ``..._every3_coast`` with seeds 0-2);
    ``runs/s37/eval`` (24 Dec, ``--workers 2``; not shipped)."""
    return [("forecast_mpc_crowdmac_tracks@every3", None, False,
             {r: _pair(f"s37/eval/mpc_tracks_every3_m{r:.1f}") for r in (0.0, 0.3)}),
            ("forecast_mpc_crowdmac_tracks@every3+constant_velocity_coast", None, False,
             {r: _pair(f"s37/eval/mpc_tracks_every3_coast_m{r:.1f}") for r in (0.0, 0.3)}),
            ("ppo_plan_crowdmac_tracks_every3", 0, False,
             {r: _pair(f"s37/eval/ppo_plan_every3_s0_m{r:.1f}") for r in (0.0, 0.3)}),
            *(("ppo_plan_crowdmac_tracks_every3_coast", seed, False,
               {r: _pair(f"s37/eval/ppo_plan_every3_coast_s{seed}_m{r:.1f}") for r in (0.0, 0.3)}) for seed in (0, 1, 2))]

def sources_forecast_every_tuned_fp32() -> list[Source]:
    """The tracks planner at every 3 steps with the coasting tracker between, at the caution that
    ``agents.tune --forecast-every 3 --forecast-between constant_velocity_coast`` picked on seeds
    0-199 at both miss rates (TRACKS_TUNED, i.e. ``forecast_mpc_crowdmac_tracks_tuned``), and the same
    two forecasts fused at every step at the caution tuned for that (``forecast_mpc_crowdmac_tracks_max_coast_tuned``);
    ``runs/s38/eval`` (24 Dec, ``CROWDMAC_DTYPE=fp32``, ``--workers 2``; not shipped)."""
    return [("forecast_mpc_crowdmac_tracks_tuned@every3+constant_velocity_coast", None, False,
             {r: _pair(f"s38/eval/mpc_tracks_tuned_every3_coast_m{r:g}") for r in (0.0, 0.3)}),
            ("forecast_mpc_crowdmac_tracks_max_coast_tuned", None, False,
             {r: _pair(f"s38/eval/mpc_tracks_max_coast_tuned_m{r:g}") for r in (0.0, 0.3)})]


def sources_second_seeds_fp32() -> list[Source]:
    """On seeds 1500-1999: the fused every-3-steps planner at its tuned caution, against what it led
    at miss 0.3 on the test seeds (the tuned coasting tracker) and the same planner every step at
    its tuned caution; ``runs/s39/eval`` (25 Dec, ``CROWDMAC_DTYPE=fp32``, ``--workers 2``; not shipped)."""
    return [("forecast_mpc_crowdmac_tracks_tuned@every3+constant_velocity_coast", None, False,
             {r: _pair(f"s39/eval/every3_coast_m{r:g}") for r in (0.0, 0.3)}),
            ("forecast_mpc_constant_velocity_coast_tuned", None, False,
             {r: _pair(f"s39/eval/coast_m{r:g}") for r in (0.0, 0.3)}),
            ("forecast_mpc_crowdmac_tracks_tuned", None, False,
             {r: _pair(f"s39/eval/every1_m{r:g}") for r in (0.0, 0.3)})]


def sources_online_tracker() -> list[Source]:
    """The tracker run forward through the window (``constant_velocity_online``) with the shared planner
    setting, iid misses at 0, 0.3 and 0.5 (``runs/s40/test``, 25 Dec; no torch, so no dtype)."""
    return _planner_sources(("forecast_mpc_constant_velocity_online",), "s40/test/{name}_iid_{r:g}",
                            rates=(0.0, 0.3, 0.5))


def sources_online_tracker_track() -> list[Source]:
    """The same under persistent dropouts (``--miss-mode track``, rate 0.3; ``runs/s40/test``)."""
    return _planner_sources(("forecast_mpc_constant_velocity_online",), "s40/test/{name}_track_{r:g}", rates=(0.3,))


def sources_online_tracker_tuned() -> list[Source]:
    """The online tracker's planner with its own caution (``ONLINE_TUNED``), iid misses at 0 and 0.3
    (``runs/s40/test``, 25 Dec)."""
    return _planner_sources(("forecast_mpc_constant_velocity_online_tuned",), "s40/test/{name}_iid_{r:g}")


def sources_plan_online() -> list[Source]:
    """The plan policy by PPO on the online tracker's forecasts (the ppo_plan_crowdmac_tracks recipe: 40k
    steps on a pool of 40 crowds), training seeds 0-2, best.zip, iid misses at 0 and 0.3 (``runs/s40/test``,
    25 Dec). Shipped as ``agents/trained/ppo_plan_constant_velocity_online_s<seed>`` (the optimiser-free copy of
    each best.zip; the copy of seed 0 gave the same 500 outcomes and steps at miss 0.3, ``runs/s41``)."""
    return [("ppo_plan_constant_velocity_online", seed, True,
             {r: _pair(f"s40/test/ppo_plan_online_s{seed}_m{r:g}") for r in (0.0, 0.3)}) for seed in (0, 1, 2)]


def sources_dagger_online() -> list[Source]:
    """The plan policy taught by DAgger from the oracle planner, then trained by PPO (the
    dagger_ppo_plan_crowdmac_tracks recipe), on the online tracker's forecasts, training seeds 0-2, each
    shipped file, iid misses at 0, 0.3 and 0.5; its DAgger stage alone (the run's best.zip, not
    shipped) at 0 and 0.3; and seed 0's PPO stage continued to 80k steps (``..._80k``, the best
    validation check of the longer run, 60k; not shipped) at 0 and 0.3 (``runs/s41/test``, 25 Dec)."""
    return [*(("dagger_ppo_plan_constant_velocity_online", seed, True,
               {r: _pair(f"s41/test/dagger_ppo_plan_online_s{seed}_m{r:g}") for r in (0.0, 0.3, 0.5)})
              for seed in (0, 1, 2)),
            *(("dagger_plan_constant_velocity_online", seed, False,
               {r: _pair(f"s41/test/dagger_plan_online_s{seed}_m{r:g}") for r in (0.0, 0.3)}) for seed in (0, 1, 2)),
            ("dagger_ppo_plan_constant_velocity_online_80k", 0, False,
             {r: _pair(f"s41/test/dagger_ppo_plan_online_80k_s0_m{r:g}") for r in (0.0, 0.3)})]


def sources_dagger_online_track() -> list[Source]:
    """``dagger_ppo_plan_constant_velocity_online`` s0-s2 under persistent dropouts (``miss_mode`` track,
    rate 0.3, mean 5 frames; ``runs/s41/test``, 25 Dec)."""
    return [("dagger_ppo_plan_constant_velocity_online", seed, True,
             {0.3: _pair(f"s41/test/dagger_ppo_plan_online_s{seed}_track0.3")}) for seed in (0, 1, 2)]


def sources_dagger_online_second() -> list[Source]:
    """The second seed set (1500-1999) at iid 0.3: the online tracker's planner (shared and tuned caution)
    and ``dagger_ppo_plan_constant_velocity_online`` s0-s2 (``runs/s41/second``, 25 Dec)."""
    return [*_planner_sources(("forecast_mpc_constant_velocity_online", "forecast_mpc_constant_velocity_online_tuned"),
                              "s41/second/{name}_m{r:g}", rates=(0.3,)),
            *(("dagger_ppo_plan_constant_velocity_online", seed, True,
               {0.3: _pair(f"s41/second/dagger_ppo_plan_constant_velocity_online_s{seed}_m0.3")}) for seed in (0, 1, 2))]


def sources_online_head_fp32() -> list[Source]:
    """The tracks head fine-tuned beside the online tracker (``crowdmac_tracks_online``), shared setting,
    iid misses at 0 and 0.3, ``CROWDMAC_DTYPE=fp32`` (``runs/s40/test``, 25 Dec)."""
    return _planner_sources(("forecast_mpc_crowdmac_tracks_online",), "s40/test/{name}_iid_{r:g}")


SOCIAL_FORCE_ONLINE = ("forecast_mpc_social_force_fit_online", "forecast_mpc_social_force_fit_online_tuned")


def sources_social_force_online() -> list[Source]:
    """The online tracker's tracks moved by the fitted social force (``social_force_fit_online``), the shared
    setting and its own caution, iid misses at 0, 0.3 and 0.5 (``runs/s43/test``, 25 Dec)."""
    return _planner_sources(SOCIAL_FORCE_ONLINE, "s43/test/{name}_iid_{r:g}", rates=(0.0, 0.3, 0.5))


def sources_social_force_online_track() -> list[Source]:
    """The same under persistent dropouts (``--miss-mode track``, rate 0.3; ``runs/s43/test``)."""
    return _planner_sources(SOCIAL_FORCE_ONLINE, "s43/test/{name}_track_{r:g}", rates=(0.3,))


def sources_social_force_online_second() -> list[Source]:
    """The same on the second seed set (1500-1999) at iid 0.3 (``runs/s43/second``)."""
    return _planner_sources(SOCIAL_FORCE_ONLINE, "s43/second/{name}_m{r:g}", rates=(0.3,))


def sources_dagger_online_swap() -> list[Source]:
    """The shipped ``dagger_ppo_plan_constant_velocity_online`` s0-s2, trained on the online tracker's
    forecasts, evaluated on ``social_force_fit_online`` forecasts instead (``agents.evaluate --forecaster
    social_force_fit_online``), iid misses at 0 and 0.3 (``runs/s43/swap``, 25 Dec)."""
    return [(SWAPPED, seed, False, {r: _pair(f"s43/swap/dagger_s{seed}_sfo_m{r:g}") for r in (0.0, 0.3)})
            for seed in (0, 1, 2)]


def sources_dagger_social_force_online() -> list[Source]:
    """``dagger_ppo_plan_social_force_fit_online`` s0-s2: the dagger_ppo_plan_constant_velocity_online recipe
    on the online tracker's tracks moved by the fitted social force, each shipped file, iid misses at 0 and 0.3
    (``runs/s43/dagger_sfo.sh``, ``runs/s43/test``, 25 Dec)."""
    return [("dagger_ppo_plan_social_force_fit_online", seed, True,
             {r: _pair(f"s43/test/dagger_ppo_plan_sfo_s{seed}_m{r:g}") for r in (0.0, 0.3)}) for seed in (0, 1, 2)]


# (the PPO stage of the soft CrowdMAC student was not run: PPO made the other two worse on validation)
CNN_PLANS_AGENTS = {**{f"dagger_soft_cnn_plans_{fc}": (0, 1) for fc in ("past", "crowdmac_tracks", "oracle")},
                    **{f"dagger_ppo_cnn_plans_{fc}": (0,) for fc in ("past", "crowdmac_tracks", "oracle")},
                    "dagger_soft_ppo_cnn_plans_past": (0,), "dagger_soft_ppo_cnn_plans_oracle": (0,)}


def sources_cnn_plans() -> list[Source]:
    """The CNN over the candidate plans (``--policy cnn_plans``), three recipes on past maps, CrowdMAC
    reading the coasting tracker and the true future, not shipped (``runs/s45/test``, 25 Dec)."""
    return [(name, seed, False, {r: _pair(f"s45/test/{name}_s{seed}_m{r:g}") for r in (0.0, 0.3)})
            for name, seeds in CNN_PLANS_AGENTS.items() for seed in seeds]


SETS = {
    "fp32": (sources, "docs/records/navigation_500.json",
             "500-episode test records (seeds 1000-1499, crossing, iid misses), 2-core fp32 machine, 16-17 Dec 2026."),
    "tracks_tuned_bf16": (sources_tracks_tuned_bf16, "docs/records/tracks_tuned_bf16.json",
                          "500-episode test records (seeds 1000-1499, crossing, iid misses), 2-core bf16 machine "
                          "(AMX), 17 Dec 2026: forecast_mpc_crowdmac_tracks with the shared planner setting and "
                          "with its own (forecast_mpc_crowdmac_tracks_tuned), on the same forecasts."),
    "tracks_tuned_fp32": (sources_tracks_tuned_fp32, "docs/records/tracks_tuned_fp32.json",
                          "500-episode test records (seeds 1000-1499, crossing, iid misses), 2-core bf16 machine "
                          "(AMX) with CrowdMAC forced to fp32 (CROWDMAC_DTYPE=fp32), 17 Dec 2026: "
                          "forecast_mpc_crowdmac_tracks with the shared planner setting and with its own "
                          "(forecast_mpc_crowdmac_tracks_tuned), on the same forecasts."),
    "trackers_tuned_fp32": (sources_trackers_tuned_fp32, "docs/records/trackers_tuned_fp32.json",
                            "500-episode test records (seeds 1000-1499, crossing, iid misses), 2-core fp32 machine "
                            "(AMD EPYC, AVX2), 20 Dec 2026: forecast_mpc_constant_velocity and "
                            "forecast_mpc_constant_velocity_coast with the shared planner setting and with their "
                            "own (the *_tuned planners, CV_TUNED), each pair on the same forecasts."),
    "track_misses_fp32": (sources_track_misses_fp32, "docs/records/track_misses_fp32.json",
                          "500-episode test records (seeds 1000-1499, crossing) under persistent dropouts "
                          "(miss_mode track, rate 0.3: two-state Markov misses, mean 5 frames), 2-core fp32 "
                          "machine (AMD EPYC, AVX2), 20 Dec 2026: forecast_mpc_crowdmac_tracks and "
                          "forecast_mpc_constant_velocity_coast, each with the shared setting and its tuned one "
                          "on the same forecasts; forecast_mpc_constant_velocity, reactive and forecast_mpc_oracle."),
    "dropouts_head_fp32": (sources_dropouts_head_fp32, "docs/records/dropouts_head_fp32.json",
                           "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core fp32 machine "
                           "(AMD EPYC, AVX2), 21 Dec 2026: forecast_mpc_crowdmac_tracks_dropouts (the tracks head "
                           "fine-tuned on iid and persistent misses) with the shared planner setting and with "
                           "TRACKS_TUNED (forecast_mpc_crowdmac_tracks_dropouts_tuned), on the same forecasts."),
    "dropouts_head_retuned_fp32": (sources_dropouts_head_retuned_fp32, "docs/records/dropouts_head_retuned_fp32.json",
                                   "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core "
                                   "fp32 machine (AMD EPYC, AVX2), 21 Dec 2026: forecast_mpc_crowdmac_tracks_dropouts_retuned "
                                   "(the dropouts head with its own caution, DROPOUTS_TUNED, tuned on seeds 0-199)."),
    "max_coast_fp32": (sources_max_coast_fp32, "docs/records/max_coast_fp32.json",
                       "500-episode test records (seeds 1000-1499, crossing, iid misses), 2-core fp32 machine (AMD "
                       "EPYC, AVX2), 21 Dec 2026: forecast_mpc_crowdmac_tracks_dropouts_max_coast_tuned (the "
                       "cell-wise larger of the dropouts head's and the coasting tracker's forecasts, "
                       "MAX_COAST_TUNED, tuned on seeds 0-199 at miss 0)."),
    "social_force_fp32": (sources_social_force_fp32, "docs/records/social_force_fp32.json",
                          "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core fp32 "
                          "machine (AMD EPYC, AVX2), 22 Dec 2026: forecast_mpc_social_force (the coasting tracks run "
                          "forward by the social force, crowdnav_env.social_force_forecast.SocialForceForecaster) with the shared "
                          "planner setting and with its own (forecast_mpc_social_force_tuned, SOCIAL_FORCE_TUNED), on "
                          "the same forecasts."),
    "social_force_fit_fp32": (sources_social_force_fit_fp32, "docs/records/social_force_fit_fp32.json",
                              "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core "
                              "fp32 machine (AMD EPYC, AVX2), 22 Dec 2026: forecast_mpc_social_force_fit (the social "
                              "force on the coasting tracks, each person's desired velocity solved from the crowd "
                              "model, crowdnav_env.social_force_fit) with the shared planner setting and with its own "
                              "(forecast_mpc_social_force_fit_tuned, SOCIAL_FORCE_FIT_TUNED), on the same forecasts."),
    "plan_policy_fp32": (sources_plan_policy_fp32, "docs/records/plan_policy_fp32.json",
                         "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core fp32 "
                         "machine (AMD EPYC, AVX2), 22 Dec 2026: the PPO agents of the plan policy "
                         "(agents/plan_policy.py: PPO chooses one of the sampling MPC's 217 candidate plans, "
                         "scored by one MLP from the density along each plan), on past maps (ppo_plan_past), "
                         "crowdmac_tracks forecasts (ppo_plan_crowdmac_tracks) and the true future "
                         "(ppo_plan_oracle); training seeds 0-2 of each; not shipped: ppo_plan_past_pool and "
                         "ppo_plan_oracle_pool (seed 0), the past and oracle agents trained on the CrowdMAC "
                         "agents' pool of 40 crowds, and ppo_plan_crowdmac_tracks_200k (seed 2, miss 0), "
                         "ppo_plan_oracle_200k and ppo_plan_oracle_pool_200k (seed 0), those agents continued "
                         "from 40k to 200k steps, and ppo_plan_oracle_pool_400k, the last continued to 400k."),
    "plan_dagger_fp32": (sources_plan_dagger_fp32, "docs/records/plan_dagger_fp32.json",
                         "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core fp32 "
                         "machine (AMD EPYC, AVX2), 22 Dec 2026: the plan policy (agents/plan_policy.py) taught by "
                         "DAgger to choose the candidate plan that forecast_mpc_oracle chooses (8 rounds x 80 "
                         "episodes, agents/imitation.py; no PPO steps), on past maps (dagger_plan_past), "
                         "crowdmac_tracks forecasts (dagger_plan_crowdmac_tracks) and the true future "
                         "(dagger_plan_oracle); training seeds 0 and 1 of each; and dagger_ppo_plan_* (seeds 0 and "
                         "1, 22 Dec 2026), each student then trained by PPO for 40k steps on the CrowdMAC agents' "
                         "pool of 40 crowds (agents.train --init-from its DAgger checkpoint); seed 2 of those (23 Dec); "
                         "dagger_own_plan_* and dagger_own_ppo_plan_* (seed 0, past and crowdmac_tracks, 24 Dec), "
                         "the same two stages with a teacher on the student's own input (forecast_mpc_persistence, "
                         "forecast_mpc_crowdmac_tracks; not shipped)."),
    "forecast_every_fp32": (sources_forecast_every_fp32, "docs/records/forecast_every_fp32.json",
                            "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core fp32 "
                            "machine (AMD EPYC, AVX2), 24 Dec 2026: the forecaster run every 3 env steps and its last "
                            "forecast moved on in between (CrowdNavEnv forecast_every=3): forecast_mpc_crowdmac_tracks "
                            "evaluated so (@every3), and ppo_plan_crowdmac_tracks_every3 (seed 0; not shipped), the "
                            "plan policy trained by PPO for 40k steps on the pool of 40 crowds with --forecast-every 3 "
                            "and evaluated with it; each also with the coasting tracker fused in at the steps between "
                            "(forecast_between: @every3+constant_velocity_coast, ppo_plan_crowdmac_tracks_every3_coast, seeds 0-2)."),
    "forecast_every_tuned_fp32": (sources_forecast_every_tuned_fp32, "docs/records/forecast_every_tuned_fp32.json",
                                  "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), "
                                  "2-core AMD EPYC with AVX512-BF16, CrowdMAC forced to fp32 (CROWDMAC_DTYPE=fp32), "
                                  "24 Dec 2026: forecast_mpc_crowdmac_tracks_tuned (TRACKS_TUNED, the caution "
                                  "agents.tune picked for it at forecast_every=3 with the coasting tracker between) "
                                  "evaluated so (@every3+constant_velocity_coast), and the same two forecasts fused at "
                                  "every step with their own tuned caution (forecast_mpc_crowdmac_tracks_max_coast_tuned, "
                                  "TRACKS_MAX_COAST_TUNED); not shipped."),
    "second_seeds_fp32": (sources_second_seeds_fp32, "docs/records/second_seeds_fp32.json",
                          "500-episode records on a second seed set (seeds 1500-1999, used by no tuning or "
                          "training; crossing, iid misses at 0 and 0.3), 2-core AMD EPYC with AVX512-BF16, "
                          "CrowdMAC forced to fp32 (CROWDMAC_DTYPE=fp32), 25 Dec 2026: "
                          "forecast_mpc_crowdmac_tracks_tuned at forecast_every=3 with the coasting tracker "
                          "between (@every3+constant_velocity_coast) and at every step, and "
                          "forecast_mpc_constant_velocity_coast_tuned; not shipped."),
    "online_tracker": (sources_online_tracker, "docs/records/online_tracker.json",
                       "500-episode test records (seeds 1000-1499, crossing, iid misses at 0, 0.3 and 0.5), 2-core AMD "
                       "EPYC, 25 Dec 2026: forecast_mpc_constant_velocity_online (crowdnav_env.online_tracker: tracks "
                       "kept frame to frame through the observed window) with the shared planner setting."),
    "online_tracker_track": (sources_online_tracker_track, "docs/records/online_tracker_track.json",
                             "500-episode test records (seeds 1000-1499, crossing) under persistent dropouts (miss_mode "
                             "track, rate 0.3, mean 5 frames), 2-core AMD EPYC, 25 Dec 2026: "
                             "forecast_mpc_constant_velocity_online with the shared planner setting."),
    "online_tracker_tuned": (sources_online_tracker_tuned, "docs/records/online_tracker_tuned.json",
                             "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core AMD "
                             "EPYC, 25 Dec 2026: forecast_mpc_constant_velocity_online_tuned (the online tracker with "
                             "its own caution, ONLINE_TUNED, tuned on seeds 0-199)."),
    "plan_online": (sources_plan_online, "docs/records/plan_online.json",
                    "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core AMD EPYC, "
                    "25 Dec 2026: ppo_plan_constant_velocity_online, the plan policy (agents/plan_policy.py) trained "
                    "by PPO on the online tracker's forecasts with the ppo_plan_crowdmac_tracks recipe (40k steps, "
                    "pool of 40 crowds), training seeds 0-2, the best validation check of each; shipped."),
    "dagger_online": (sources_dagger_online, "docs/records/dagger_online.json",
                      "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core AMD "
                      "EPYC, 25 Dec 2026: dagger_ppo_plan_constant_velocity_online, the plan policy taught by DAgger "
                      "to pick the oracle planner's plan (8 rounds of 80 episodes), then trained by PPO (40k steps, "
                      "pool of 40 crowds), on the online tracker's forecasts; training seeds 0-2, shipped; also at "
                      "miss 0.5. And its DAgger stage alone (dagger_plan_constant_velocity_online, not shipped) at 0 "
                      "and 0.3, and seed 0 with its PPO stage continued to 80k steps (..._80k, best check 60k; not "
                      "shipped) at 0 and 0.3."),
    "dagger_online_track": (sources_dagger_online_track, "docs/records/dagger_online_track.json",
                            "500-episode test records (seeds 1000-1499, crossing) under persistent dropouts (miss_mode "
                            "track, rate 0.3, mean 5 frames), 2-core AMD EPYC, 25 Dec 2026: "
                            "dagger_ppo_plan_constant_velocity_online s0-s2 (shipped)."),
    "dagger_online_second": (sources_dagger_online_second, "docs/records/dagger_online_second.json",
                             "500-episode records on the second seed set (1500-1999, crossing, iid misses at 0.3), "
                             "2-core AMD EPYC, 25 Dec 2026: forecast_mpc_constant_velocity_online[_tuned] and "
                             "dagger_ppo_plan_constant_velocity_online s0-s2 (shipped)."),
    "online_head_fp32": (sources_online_head_fp32, "docs/records/online_head_fp32.json",
                         "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core AMD "
                         "EPYC with AVX512-BF16, CrowdMAC forced to fp32 (CROWDMAC_DTYPE=fp32), 25 Dec 2026: "
                         "forecast_mpc_crowdmac_tracks_online (the tracks head fine-tuned beside the online tracker, "
                         "crowdmac/weights/sim_refiner_tracks_online.safetensors) with the shared planner setting."),
    "dropouts_head_track_fp32": (sources_dropouts_head_track_fp32, "docs/records/dropouts_head_track_fp32.json",
                                 "500-episode test records (seeds 1000-1499, crossing) under persistent dropouts "
                                 "(miss_mode track, rate 0.3, mean 5 frames), 2-core fp32 machine (AMD EPYC, AVX2), "
                                 "21 Dec 2026: forecast_mpc_crowdmac_tracks_dropouts with the shared planner setting "
                                 "and with TRACKS_TUNED, on the same forecasts."),
    "social_force_online": (sources_social_force_online, "docs/records/social_force_online.json",
                            "500-episode test records (seeds 1000-1499, crossing, iid misses at 0, 0.3 and 0.5), "
                            "2-core AMD EPYC, 25 Dec 2026: "
                            "forecast_mpc_social_force_fit_online (crowdnav_env.social_force_fit."
                            "SocialForceFitOnlineForecaster: "
                            "the online tracker's tracks moved by the social force with each person's desired velocity "
                            "solved from the crowd model) with the shared planner setting and with its own caution "
                            "(SOCIAL_FORCE_FIT_ONLINE_TUNED, tuned on seeds 0-199), on the same forecasts."),
    "dagger_online_swap": (sources_dagger_online_swap, "docs/records/dagger_online_swap.json",
                           "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core AMD "
                           "EPYC, 25 Dec 2026: dagger_ppo_plan_constant_velocity_online s0-s2 (trained on the online "
                           "tracker's forecasts, shipped) evaluated on social_force_fit_online forecasts "
                           "(--forecaster social_force_fit_online; @social_force_fit_online)."),
    "dagger_social_force_online": (sources_dagger_social_force_online, "docs/records/dagger_social_force_online.json",
                                   "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), "
                                   "2-core AMD EPYC, 25 Dec 2026: dagger_ppo_plan_social_force_fit_online, the plan "
                                   "policy taught by DAgger to pick the oracle planner's plan (8 rounds of 80 "
                                   "episodes), then trained by PPO (40k steps, pool of 40 crowds), on "
                                   "social_force_fit_online forecasts; training seeds 0-2, shipped."),
    "social_force_online_track": (sources_social_force_online_track, "docs/records/social_force_online_track.json",
                                  "500-episode test records (seeds 1000-1499, crossing) under persistent dropouts "
                                  "(miss_mode track, rate 0.3, mean 5 frames), 2-core AMD EPYC, 25 Dec 2026: "
                                  "forecast_mpc_social_force_fit_online[_tuned]."),
    "social_force_online_second": (sources_social_force_online_second, "docs/records/social_force_online_second.json",
                                   "500-episode records on the second seed set (1500-1999, crossing, iid misses at "
                                   "0.3), 2-core AMD EPYC, 25 Dec 2026: forecast_mpc_social_force_fit_online[_tuned]."),
    "cnn_plans": (sources_cnn_plans, "docs/records/cnn_plans.json",
                  "500-episode test records (seeds 1000-1499, crossing, iid misses at 0 and 0.3), 2-core AMD EPYC, "
                  "25 Dec 2026: the CrowdCNN choosing one of the sampling MPC's 217 candidate plans (--policy "
                  "cnn_plans) on past maps, crowdmac_tracks forecasts or the true future, training seed 0 (and 1 for "
                  "dagger_soft_*), not shipped: dagger_ppo_* (DAgger on the oracle planner's pick, 8 rounds of 80 episodes, then PPO 40k "
                  "steps on a pool of 40 crowds), dagger_soft_* (DAgger on its scores, softmax(-cost / 0.5 m)) and "
                  "dagger_soft_ppo_* (that, then the same PPO; past and oracle only)."),
}
MISS_MODE = {"track_misses_fp32": "track", "dropouts_head_track_fp32": "track", "online_tracker_track": "track",
             "dagger_online_track": "track", "social_force_online_track": "track"}  # the sets not of iid misses
FIRST_SEED = {"second_seeds_fp32": 1500, "dagger_online_second": 1500,
              "social_force_online_second": 1500}  # the sets not on the test seeds 1000-1499
ABOUT_CODES = (" outcomes: one letter per seed in order (S success, C collision, T timeout); "
               "steps: the episode lengths (0.4 s each).")


def load_record(rec_path: Path, eps_path: Path, rate: float, miss_mode: str = "iid", first_seed: int = 1000) -> dict:
    """One evaluation's record with its outcomes and lengths in seed order; refuses anything that is
    not the 500 episodes of ``crossing`` on seeds ``first_seed`` .. + 499 (the test seeds unless
    the set says otherwise) at ``rate`` with ``miss_mode`` misses."""
    rec = json.loads(rec_path.read_text())
    rec = rec[0] if isinstance(rec, list) else rec
    eps = json.loads(eps_path.read_text())
    seeds = [e["seed"] for e in eps]
    if seeds != list(range(first_seed, first_seed + 500)):
        raise SystemExit(f"{eps_path}: seeds are not {first_seed}-{first_seed + 499} in order")
    if abs(rec["miss_rate"] - rate) > 1e-9 or rec["episodes"] != 500 or rec["miss_mode"] != miss_mode:
        raise SystemExit(f"{rec_path}: miss rate {rec['miss_rate']} / {rec['episodes']} episodes / {rec['miss_mode']}, "
                         f"expected {rate} / 500 / {miss_mode}")
    rec["outcomes"] = "".join(OUTCOME_CODE[e["outcome"]] for e in eps)
    rec["steps"] = [e["steps"] for e in eps]
    return rec


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", choices=sorted(SETS), default="fp32", help="which records file to gather")
    ap.add_argument("--out", default=None, help="default: the set's file under docs/records/")
    ap.add_argument("--keep-recorded", action="store_true",
                    help="take a record whose run files are gone (runs/ is not committed) from the set's "
                         "existing records file, matched by its source, instead of refusing")
    a = ap.parse_args(argv)
    list_sources, default_out, about = SETS[a.set]
    out = Path(a.out or ROOT / default_out)
    recorded = {}
    if a.keep_recorded and out.exists():
        recorded = {r["source"]: r for r in json.loads(out.read_text())["records"]}
    records, kept = [], []
    for agent, seed, shipped, files in list_sources():
        for rate, (rec_file, eps_file) in sorted(files.items()):
            rec_path, eps_path = ROOT / "runs" / rec_file, ROOT / "runs" / eps_file
            if not (rec_path.exists() and eps_path.exists()) and f"runs/{rec_file}" in recorded:
                records.append(recorded[f"runs/{rec_file}"])
                kept.append(rec_file)
                continue
            for p in (rec_path, eps_path):
                if not p.exists():
                    raise SystemExit(f"missing {p}: this script runs only where the evaluations ran"
                                     + ("" if a.keep_recorded else " (--keep-recorded keeps what the records file holds)"))
            first_seed = FIRST_SEED.get(a.set, 1000)
            rec = load_record(rec_path, eps_path, rate, MISS_MODE.get(a.set, "iid"), first_seed)
            evaluated_as = rec["agent"]  # what agents.evaluate called it: a name, a seed's name or a path
            if seed is None:  # a planner: its exact name (forecast_mpc_crowdmac_tracks is inside ..._tuned)
                name_ok = evaluated_as == agent
            else:  # a seed's name, a path to its file (the seed tag may sit inside the name: ..._s2_200k/),
                # or the base name for the lowest seed
                tag = f"_s{seed}"
                run = RUN_NAMES.get(agent, agent)
                named = any(n in evaluated_as or n in evaluated_as.replace(tag, "", 1) for n in {agent, run})
                name_ok = (tag in evaluated_as and named) or (seed == 0 and evaluated_as == agent)
            if not name_ok:
                raise SystemExit(f"{rec_path}: evaluated as {evaluated_as!r}, listed here as {agent!r} seed {seed}")
            rec.update(agent=agent, training_seed=seed, shipped=shipped, first_seed=first_seed, evaluated_as=evaluated_as,
                       source=f"runs/{rec_file}")
            records.append(rec)
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = {"about": about + ABOUT_CODES, "records": records}
    tmp = out.with_suffix(".tmp")
    lines = [json.dumps(r, separators=(",", ":")) for r in records]  # one record per line: readable diffs
    tmp.write_text('{"about": ' + json.dumps(doc["about"]) + ',\n"records": [\n' + ",\n".join(lines) + "\n]}\n")
    tmp.replace(out)
    print(f"wrote {out}: {len(records)} records ({out.stat().st_size // 1024} KiB)"
          + (f", {len(kept)} kept as recorded (run files gone): {', '.join(kept)}" if kept else ""))


if __name__ == "__main__":
    main()
