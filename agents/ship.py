"""Train the shipped agents one after another (resumable) and copy them into ``agents/trained``.

    nice -n 15 python -m agents.ship --timesteps 300000 --seeds 0 1 --agents ppo_past ppo_oracle ppo_crowdmac
    python -m agents.ship --seeds 0 1 --agents dagger_plan_past dagger_plan_oracle dagger_plan_crowdmac_tracks
    python -m agents.ship --seeds 0 1 --timesteps 40000 --crowd-pool 40 --agents dagger_ppo_plan_crowdmac_tracks
    python -m agents.ship --seeds 0 --timesteps 40000 --crowd-pool 40 --agents dagger_own_ppo_plan_crowdmac_tracks

Each (agent, seed) trains in ``runs/agents/<agent>_s<seed>`` with :mod:`agents.train` (a rerun
resumes every unfinished run from its checkpoint and skips finished ones), then its ``best.zip``
(best validation success) is copied to ``agents/trained/<agent>_s<seed>.zip`` with the ``.json``
sidecar that records the command. A ``dagger[_own|_soft]_ppo_*`` agent first trains (or reuses) its
``dagger[_own|_soft]_*`` run, then PPO continues from that run's checkpoint (``agents.train --init-from``);
``dagger_own_*`` runs have a teacher on the student's own input (:func:`teacher_of`), ``dagger_soft_*``
runs fit the teacher's scores of every plan (``SOFT_TEMPERATURE_M``).
``agents.load("ppo_past")`` loads the lowest seed;
``agents.seeds_of("ppo_past")`` lists them all, for reporting across seeds.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from . import TRAINED_DIR

# name -> (obs mode, forecaster); all trained at miss_rate 0.3 (iid), the protocol
SHIPPED = {
    "ppo_past": ("past", "persistence"),
    "ppo_crowdmac": ("forecast", "crowdmac_refined"),  # CrowdMAC + its refinement head (crowdmac/refine.py)
    "ppo_crowdmac_tracks": ("forecast", "crowdmac_tracks"),  # + the head that also reads the coasting tracker
    "ppo_oracle": ("forecast", "oracle"),
    "ppo_persistence": ("forecast", "persistence"),
    "ppo_state": ("state", "persistence"),
    # the plan policy (agents/plan_policy.py): PPO scores the MPC's candidate plans from the same crops
    "ppo_plan_past": ("past", "persistence"),  # the current map held still
    "ppo_plan_crowdmac_tracks": ("forecast", "crowdmac_tracks"),
    "ppo_plan_oracle": ("forecast", "oracle"),
    # the same on the online tracker's forecasts (constant_velocity_online: no learned forecaster)
    "ppo_plan_constant_velocity_online": ("forecast", "constant_velocity_online"),
    # the same plan policy taught by DAgger (agents/imitation.py) to pick the plan the oracle MPC picks;
    # no PPO steps after it (--timesteps 0)
    "dagger_plan_past": ("past", "persistence"),
    "dagger_plan_crowdmac_tracks": ("forecast", "crowdmac_tracks"),
    "dagger_plan_oracle": ("forecast", "oracle"),
    # imitation, then PPO: each dagger_plan_* run's checkpoint trained on by PPO (--timesteps, --crowd-pool)
    "dagger_ppo_plan_past": ("past", "persistence"),
    "dagger_ppo_plan_crowdmac_tracks": ("forecast", "crowdmac_tracks"),
    "dagger_ppo_plan_oracle": ("forecast", "oracle"),
    # both stages on the online tracker's forecasts (its DAgger stage is trained on the way, not shipped)
    "dagger_plan_constant_velocity_online": ("forecast", "constant_velocity_online"),
    "dagger_ppo_plan_constant_velocity_online": ("forecast", "constant_velocity_online"),
    # and on the online tracker's tracks moved by the fitted social force (the crowd model known)
    "dagger_plan_social_force_fit_online": ("forecast", "social_force_fit_online"),
    "dagger_ppo_plan_social_force_fit_online": ("forecast", "social_force_fit_online"),
    # the same two stages with a teacher that reads the student's own input (forecast_mpc_<forecaster>;
    # for past, forecast_mpc_persistence); trained and evaluated at seed 0, not shipped (docs/navigation.md)
    "dagger_own_plan_past": ("past", "persistence"),
    "dagger_own_plan_crowdmac_tracks": ("forecast", "crowdmac_tracks"),
    "dagger_own_ppo_plan_past": ("past", "persistence"),
    "dagger_own_ppo_plan_crowdmac_tracks": ("forecast", "crowdmac_tracks"),
    # the CNN of the ppo_* agents with the plan policy's action space (--policy cnn_plans): a categorical head over
    # the candidate plans, taught by DAgger the oracle MPC's plan index (dagger_*) or its scores of every plan
    # (dagger_soft_*, --dagger-temperature SOFT_TEMPERATURE_M), then PPO (dagger[_soft]_ppo_*)
    **{f"{recipe}_cnn_plans_{fc}": inputs for recipe in ("dagger", "dagger_ppo", "dagger_soft", "dagger_soft_ppo")
       for fc, inputs in (("past", ("past", "persistence")), ("crowdmac_tracks", ("forecast", "crowdmac_tracks")),
                          ("oracle", ("forecast", "oracle")))},
}
# the temperature of the dagger_soft_* agents' labels, softmax(-cost / T) over the teacher's plans (m of goal
# progress): on validation seeds 0-49 at miss 0.3 the oracle CNN over plans collided in 36% after DAgger at 0.5
# against 66% when fitting the teacher's pick alone; the labels' effective number of plans, exp(entropy), has a
# median of 20 at 0.5 and 8 at 0.25 (docs/navigation.md)
SOFT_TEMPERATURE_M = 0.5


def policy_of(name: str) -> str:
    """The --policy of a shipped agent: ``cnn_plans`` for the ``*_cnn_plans_*`` agents, ``plans`` for
    the ``*_plan_*`` agents, else ``cnn``."""
    return "cnn_plans" if "cnn_plans_" in name else "plans" if "plan_" in name else "cnn"


def imitation_stage(name: str) -> str | None:
    """The DAgger agent a ``dagger[_own|_soft]_ppo_*`` agent starts from (``dagger_ppo_plan_x`` ->
    ``dagger_plan_x``, ``dagger_own_ppo_plan_x`` -> ``dagger_own_plan_x``); None for the others."""
    for head in ("dagger_ppo_", "dagger_own_ppo_", "dagger_soft_ppo_"):
        if name.startswith(head):
            return head.removesuffix("ppo_") + name.removeprefix(head)
    return None


def teacher_of(name: str) -> str:
    """The DAgger teacher of a ``dagger_*`` agent: the oracle MPC, or for ``dagger_own_*`` the MPC on
    the student's own forecaster."""
    return f"forecast_mpc_{SHIPPED[name][1]}" if name.startswith("dagger_own_") else "forecast_mpc_oracle"


def dagger_args(name: str, rounds: int, episodes: int) -> list[str]:
    """The extra agents.train arguments of a ``dagger_*`` agent (trained with ``--timesteps 0``: DAgger
    only, no PPO); none for the others (a ``dagger_ppo_*`` agent's PPO stage included)."""
    if not name.startswith("dagger_") or imitation_stage(name):
        return []
    soft = ["--dagger-temperature", str(SOFT_TEMPERATURE_M)] if name.startswith("dagger_soft_") else []
    return ["--dagger-rounds", str(rounds), "--dagger-episodes", str(episodes), "--dagger-teacher", teacher_of(name),
            *soft]


def slim_copy(src: Path, dst: Path) -> None:
    """Copy a saved agent without its optimiser moments (Adam's two buffers per weight: 2/3 of the
    file). The shipped file is for evaluation; resume training from the run's checkpoint instead."""
    from .policy_agent import PolicyAgent, save_agent

    model = PolicyAgent.load(src).model
    pol = model.policy
    pol.optimizer = pol.optimizer_class(pol.parameters(), lr=1e-4, **pol.optimizer_kwargs)
    save_agent(model, dst, json.loads(src.with_suffix(".json").read_text()))  # atomic, sidecar first


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--agents", nargs="+", default=["ppo_past", "ppo_oracle", "ppo_crowdmac"], choices=sorted(SHIPPED))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    ap.add_argument("--timesteps", type=int, default=300_000)
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--miss-rate", type=float, default=0.3)
    ap.add_argument("--eval-freq", type=int, default=10_000, help="validate every this many steps (best.zip)")
    ap.add_argument("--eval-episodes", type=int, default=50, help="validation episodes (seeds 0..N-1)")
    ap.add_argument("--checkpoint-freq", type=int, default=5_000)
    ap.add_argument("--crowd-pool", type=int, default=0, help="train on this many fixed crowds (agents.train)")
    ap.add_argument("--dagger-rounds", type=int, default=8, help="DAgger rounds of the dagger_* agents")
    ap.add_argument("--dagger-episodes", type=int, default=80, help="episodes per DAgger round of the dagger_* agents")
    ap.add_argument("--runs", default="runs/agents")
    a = ap.parse_args(argv)
    for seed in a.seeds:  # seed-major: every agent gets one seed before any gets two
        for name in a.agents:
            first = imitation_stage(name)  # its DAgger run is the one dagger_plan_* ships: no crowd pool
            init = train_run(first, seed, a, crowd_pool=0) / "checkpoint.zip" if first else None
            out = train_run(name, seed, a, a.crowd_pool, init)
            src = out / "best.zip" if (out / "best.zip").exists() else out / "final.zip"
            TRAINED_DIR.mkdir(parents=True, exist_ok=True)
            dst = TRAINED_DIR / f"{name}_s{seed}.zip"
            slim_copy(src, dst)
            print(f"shipped {dst} ({dst.stat().st_size // 1024} KiB)", flush=True)


def train_run(name: str, seed: int, a: argparse.Namespace, crowd_pool: int, init_from: Path | None = None) -> Path:
    """Train ``runs/<name>_s<seed>`` (or resume it, or skip it when finished); returns the folder."""
    from .train import main as train_main

    obs, fc = SHIPPED[name]
    out = Path(a.runs) / f"{name}_s{seed}"
    final = out / "final.json"
    dagger = dagger_args(name, a.dagger_rounds, a.dagger_episodes)
    steps = 0 if dagger else a.timesteps
    extra = dagger + (["--init-from", str(init_from)] if init_from is not None else [])
    if not (final.exists() and json.loads(final.read_text())["num_timesteps"] >= steps):
        train_main(["--obs", obs, "--forecaster", fc, "--miss-rate", str(a.miss_rate), "--timesteps",
                    str(steps), "--n-envs", str(a.n_envs), "--seed", str(seed), "--out", str(out),
                    "--eval-freq", str(a.eval_freq), "--eval-episodes", str(a.eval_episodes),
                    "--checkpoint-freq", str(a.checkpoint_freq), "--crowd-pool", str(crowd_pool),
                    "--policy", policy_of(name), "--no-progress", *extra])
    return out


if __name__ == "__main__":
    main()
