"""DAgger from a planner teacher: the initialisation of the shipped PPO policies.

Why: PPO from scratch on ``crossing`` did not learn to avoid people on this CPU budget (200k
steps: 83% collisions on validation, ``runs/agents/ppo_past_s0``), the same reason CrowdNav's
CADRL/SARL agents are initialised by imitating ORCA demonstrations. The teacher here is
``forecast_mpc_oracle`` (the sampling MPC on the true future: 0% collisions on validation). It
sees the true future; the student sees only its own observation (past crops, or past + forecast
crops from *its* forecaster), so how much of the teacher it can copy is limited by what its input
reveals -- which is the comparison of interest. ``DaggerConfig.teacher`` may instead name a planner
that reads what the student reads (``forecast_mpc_<the student's forecaster>``, or with past
observations ``forecast_mpc_persistence``): such a teacher gets the env's own forecast, so every
label comes from the forecast the student sees too (the teacher reads the whole map, the student its
crops), and a student's shortfall is no longer information it never had.

DAgger (Ross et al., 2011): round 0 runs the teacher; round r > 0 runs the student with
probability 1 - beta**r per step; every visited state is labelled with the teacher's action and
added to one growing dataset, on which the policy's action mean is fitted by MSE (and its value
head by regression on the discounted returns of the executed episodes, so PPO fine-tuning starts
from a sensible critic). Afterwards the policy's log-std is set to ``log_std_after`` (PPO's
default std of 1 would drown the imitated actions in noise on a [-1, 1] action box).

For the plan policy (:mod:`agents.plan_policy`, ``plans``), whose actions are the teacher's own
candidate plans, the label is the index of the plan the teacher picks and the fit is a
cross-entropy on the policy's plan logits; nothing to reset afterwards (the same for the CNN over
plans, ``cnn_plans``, which reads the crops instead of the per-plan features). The teacher's smoothness
term then compares with the action that was executed (the student's, when the student acted), since
that is the robot velocity the student's features describe; the CNN path keeps comparing with the
teacher's own last action, as when its shipped agents were trained. Several plans share a first
velocity (217 plans, 73 distinct first velocities), so the cross-entropy also counts as wrong a plan
that would move the robot exactly as the teacher's does. Memory: the plan features are 217 x 31
floats a state, ~0.9 GB for the 34k states of 8 rounds x 80 episodes, held twice while a round is
appended.

Training episodes start at seed ``502000 + 1000 * seed`` (``agents.train``: beyond PPO's training
seeds ``2000 + 1000 * seed + i``), never a validation or test seed.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from crowdnav_env.env import CrowdNavEnv
from crowdnav_env.forecasters import MemoForecaster

from .observation import ObsConfig, adapt_single
from .planners import make_planner
from .policy_agent import PLAN_POLICIES, POLICIES

if TYPE_CHECKING:
    from .train import Args
    from .plan_policy import PlanFeatures


@dataclass(frozen=True)
class DaggerConfig:
    """Knobs of :func:`dagger` (the defaults trained the shipped CNN agents; the ``dagger_plan_*``
    agents used 8 rounds of 80 episodes)."""

    rounds: int = 4
    episodes_per_round: int = 40
    beta: float = 0.5  # teacher share of the executed actions in round r: beta**r
    epochs: int = 8  # passes over the aggregated dataset after each round
    batch_size: int = 256
    learning_rate: float = 1e-3
    gamma: float = 0.99  # for the value targets (PPO's discount)
    log_std_after: float = math.log(0.2)
    teacher: str = "forecast_mpc_oracle"
    # > 0 (plan-index students only): fit softmax(-cost / temperature) over all the teacher's candidate plans
    # (m of goal progress) instead of its one choice, as policy distillation fits a teacher's scores
    temperature: float = 0.0


def _teacher_obs(env: CrowdNavEnv, obs: dict[str, np.ndarray], teacher: Any) -> dict[str, np.ndarray]:
    """The teacher's view: the env's obs, with the true future as its forecast for an oracle teacher."""
    return {**obs, "forecast": env.true_future()} if getattr(teacher, "forecaster", None) == "oracle" else obs


def check_teacher(teacher: str, obs_mode: str, forecaster: str | None) -> None:
    """Raise ValueError unless planner ``teacher`` can label a student on ``obs_mode`` observations
    from ``forecaster`` (a name of ``crowdnav_env.forecasters.FORECASTERS``): a teacher on the true
    future or on the current map alone always can; one on another learned forecast must read the
    student's own, since the DAgger env supplies only that."""
    fc = make_planner(teacher).forecaster  # ValueError for an unknown planner
    if fc in (None, "oracle") or obs_mode != "forecast" or fc == forecaster:
        return
    raise ValueError(f"teacher {teacher!r} reads {fc!r} forecasts, the student's are {forecaster!r}: "
                     f"use forecast_mpc_{forecaster} (its own forecast) or forecast_mpc_oracle")


def dagger_env_forecaster(mode: str, forecaster: Any, teacher: Any) -> Any:
    """What the DAgger env forecasts with: the student's forecaster for forecast observations
    (unwrapped from a memo: DAgger's fresh seeds never repeat, and their answers would fill the memory
    that validation's are kept in), else what a non-oracle teacher reads (None for an oracle one)."""
    if mode == "forecast":
        return forecaster.inner if isinstance(forecaster, MemoForecaster) else forecaster
    fc = getattr(teacher, "forecaster", None)
    return None if fc == "oracle" else fc


def _student_view(obs: dict[str, np.ndarray], cfg: ObsConfig, plans: PlanFeatures | None) -> dict[str, np.ndarray]:
    """The student's obs of one env obs: the crops, or with ``plans`` (a PlanFeatures) the per-plan features."""
    s_obs = adapt_single(obs, cfg)
    if plans is None:
        return s_obs
    from .plan_policy import plan_obs

    return {k: v[0] for k, v in plan_obs({k: v[None] for k, v in s_obs.items()}, plans).items()}


def collect(policy_predict: Any, cfg: ObsConfig, env: CrowdNavEnv, teacher: Any, seeds: list[int],
            p_student: float, rng: np.random.Generator, gamma: float, progress: bool = True,
            plans: PlanFeatures | None = None, plan_labels: bool | None = None, temperature: float = 0.0
            ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, dict[str, int]]:
    """Run ``seeds`` mixing student and teacher actions; label every state with the teacher.

    ``policy_predict`` maps a student obs to an env action. ``plans``: the student sees these
    per-plan features instead of the crops; ``plan_labels`` (default: whether ``plans`` is given):
    the labels are the teacher's plan indices, or with ``temperature`` > 0 its soft choice over every
    plan, softmax(-cost / temperature), whose argmax is the plan it picks. Returns (student obs batch,
    teacher actions (N, 2) -- or plan indices (N,), or plan probabilities (N, K) --, discounted returns
    (N,), outcome counts).
    """
    plan_labels = plans is not None if plan_labels is None else plan_labels
    if temperature < 0 or (temperature > 0 and not plan_labels):
        raise ValueError(f"temperature {temperature}: needs plan-index labels and a value >= 0")
    obs_rows: dict[str, list[np.ndarray]] = {}
    actions, returns, outcomes = [], [], {"success": 0, "collision": 0, "timeout": 0}
    it = seeds
    if progress:
        from tqdm import tqdm

        it = tqdm(seeds, desc=f"dagger p_student={p_student:.2f}", leave=False, file=sys.stderr)
    for seed in it:
        obs, _ = env.reset(seed=int(seed))
        teacher.reset()
        rewards = []
        while True:
            s_obs = _student_view(obs, cfg, plans)
            if not plan_labels:
                a_teacher = teacher.predict(_teacher_obs(env, obs, teacher))
                actions.append(a_teacher)
            else:
                k_teacher, a_teacher = teacher.choose(_teacher_obs(env, obs, teacher))
                if temperature > 0:
                    w = np.exp(-(teacher.last_costs - teacher.last_costs.min()) / temperature)  # (K,), max 1
                    actions.append((w / w.sum()).astype(np.float32))
                else:
                    actions.append(k_teacher)
            for k, v in s_obs.items():
                obs_rows.setdefault(k, []).append(v)
            a = policy_predict(s_obs) if p_student > 0 and rng.random() < p_student else a_teacher
            if plan_labels:
                teacher.observe(a)  # the velocity the robot now has
            obs, r, terminated, truncated, info = env.step(np.asarray(a, dtype=np.float32))
            rewards.append(r)
            if terminated or truncated:
                break
        g, ret = 0.0, []
        for r in reversed(rewards):  # a time-out is cut off, not an end: bootstrapping is PPO's job
            g = r + gamma * g
            ret.append(g)
        returns.extend(reversed(ret))
        outcomes["success" if info["is_success"] else "collision" if info["collision"] else "timeout"] += 1
    batch = {k: np.stack(v) for k, v in obs_rows.items()}
    labels = np.asarray(actions, np.int64 if plan_labels and not temperature else np.float32)
    return batch, labels, np.asarray(returns, np.float32), outcomes


def fit(policy: Any, obs: dict[str, np.ndarray], actions: np.ndarray, returns: np.ndarray,
        dc: DaggerConfig, gen: Any) -> float:
    """Fit the SB3 policy's action mean (MSE to the teacher) -- or, for a policy over plans, its logits
    (cross-entropy to the teacher's plan index (N,) or plan probabilities (N, K)) -- and its value (to
    ``returns``); last loss."""
    import torch
    import torch.nn.functional as F

    params = [p for n, p in policy.named_parameters() if n != "log_std"]
    opt = torch.optim.Adam(params, lr=dc.learning_rate)
    n = len(actions)
    obs_t = {k: torch.as_tensor(v) for k, v in obs.items()}
    act_t, ret_t = torch.as_tensor(actions), torch.as_tensor(returns)
    discrete = hasattr(policy.action_space, "n")  # a categorical policy over plans
    policy.set_training_mode(True)
    loss_v = float("nan")
    for _ in range(dc.epochs):
        perm = torch.randperm(n, generator=gen)
        for i in range(0, n, dc.batch_size):
            idx = perm[i:i + dc.batch_size]
            feats = policy.extract_features({k: v[idx] for k, v in obs_t.items()})
            latent_pi, latent_vf = policy.mlp_extractor(feats)
            out = policy.action_net(latent_pi)  # (b, 2) action mean, or (b, K) plan logits
            value = policy.value_net(latent_vf).squeeze(-1)  # (b,)
            imitation = F.cross_entropy(out, act_t[idx]) if discrete else F.mse_loss(out, act_t[idx])
            loss = imitation + 0.5 * F.mse_loss(value, ret_t[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_v = float(loss.detach())
    policy.set_training_mode(False)
    return loss_v


def plan_agreement(policy: Any, obs: dict[str, np.ndarray], labels: np.ndarray, batch: int = 1024) -> dict[str, float]:
    """How often the plan policy's most likely plan is the teacher's (``agree_plan``), and how often
    it sends the robot the same first velocity (``agree_velocity``: of the 217 plans only 73 first
    velocities differ, so a plan can be 'wrong' and move the robot exactly as the teacher's does).
    ``labels``: the teacher's plan indices (N,), or its plan probabilities (N, K) whose argmax they are."""
    import torch

    from .plan_policy import plan_velocities

    labels = labels if labels.ndim == 1 else labels.argmax(axis=1)
    picks = []
    policy.set_training_mode(False)
    with torch.no_grad():
        for i in range(0, len(labels), batch):
            part = {k: torch.as_tensor(v[i:i + batch]) for k, v in obs.items()}
            picks.append(policy.get_distribution(part).get_actions(deterministic=True).numpy())  # (b,) plan index
    pick = np.concatenate(picks)
    same_v = np.all(np.isclose(plan_velocities(obs["robot"], pick), plan_velocities(obs["robot"], labels)), axis=-1)
    return {"agree_plan": float(np.mean(pick == labels)), "agree_velocity": float(np.mean(same_v))}


def dagger(model: Any, cfg: ObsConfig, forecaster: Any, env_kwargs: dict[str, Any], first_seed: int,
           dc: DaggerConfig = DaggerConfig(), seed: int = 0, progress: bool = True,
           policy: str = "cnn") -> list[dict[str, Any]]:
    """DAgger-initialise ``model`` (an SB3 PPO on ``cfg`` observations) in place; per-round log.

    ``forecaster`` is what the student's forecast observations come from (a name, an object, or
    None for ``past``/``state``); a teacher that is not an oracle reads the same forecast (the
    caller checks that it names the same forecaster, :func:`check_teacher`: ``agents.train`` does);
    ``env_kwargs`` the CrowdNav-v0 settings of the training run;
    ``policy`` (one of :data:`agents.policy_agent.POLICIES`): ``cnn`` is taught the teacher's velocity;
    ``plans`` and ``cnn_plans`` choose among the plan policy's candidate plans (agents/plan_policy.py) and
    are taught the teacher's plan index, ``plans`` reading the per-plan features, ``cnn_plans`` the crops.
    """
    import torch

    teacher = make_planner(dc.teacher)
    env = CrowdNavEnv(forecaster=dagger_env_forecaster(cfg.mode, forecaster, teacher), **env_kwargs)
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; valid: {list(POLICIES)}")
    plans = policy in PLAN_POLICIES
    features = None
    if plans:
        from .plan_policy import PlanFeatures, _candidates, plan_velocities

        features = PlanFeatures(cfg) if policy == "plans" else None
        ref = _candidates()
        if not hasattr(teacher, "choose") or not all(np.array_equal(getattr(teacher, k), getattr(ref, k))
                                                     for k in ("_ang", "_speed", "_switch_half")):
            raise ValueError(f"teacher {dc.teacher!r} does not choose among the plan policy's candidate plans")
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    data: dict[str, list] = {"obs": [], "act": [], "ret": []}
    log, next_seed = [], first_seed

    def student(o: dict[str, np.ndarray]) -> np.ndarray:
        a, _ = model.predict(o, deterministic=True)
        if not plans:
            return a
        return plan_velocities(o["robot"][None], np.asarray(a).reshape(1))[0]

    for r in range(dc.rounds):
        seeds = list(range(next_seed, next_seed + dc.episodes_per_round))
        next_seed += dc.episodes_per_round
        p_student = 0.0 if r == 0 else 1.0 - dc.beta ** r
        obs, act, ret, outcomes = collect(student, cfg, env, teacher, seeds, p_student, rng, dc.gamma, progress,
                                          plans=features, plan_labels=plans, temperature=dc.temperature)
        # before the fit: how far the student that (partly) drove this round agrees with the teacher there
        agreement = plan_agreement(model.policy, obs, act) if plans else {}
        data["obs"].append(obs)
        data["act"].append(act)
        data["ret"].append(ret)
        all_obs = {k: np.concatenate([o[k] for o in data["obs"]]) for k in obs}
        loss = fit(model.policy, all_obs, np.concatenate(data["act"]), np.concatenate(data["ret"]), dc, gen)
        row = {"round": r, "teacher": dc.teacher, **({"temperature": dc.temperature} if dc.temperature else {}),
               "p_student": p_student,
               "samples": int(len(np.concatenate(data["act"]))), "loss": loss, **agreement, **{f"executed_{k}": v for k, v in outcomes.items()}}
        log.append(row)
        print(f"dagger {row}", file=sys.stderr, flush=True)  # a log line per round, progress bar or not
    if not plans:  # a categorical policy over plans has no std to set
        with torch.no_grad():
            model.policy.log_std.fill_(dc.log_std_after)
    env.close()
    return log


__all__ = ["DaggerConfig", "check_teacher", "dagger", "dagger_env_forecaster", "collect", "fit", "plan_agreement"]


def imitate(args: "Args", model: Any, cfg: Any, fc: Any, out: Path, meta: dict[str, Any],
            env_kwargs: dict[str, Any]) -> list[dict[str, Any]]:
    """``agents.train``'s DAgger stage: :func:`dagger` as ``args`` say on envs made with
    ``env_kwargs``; writes ``dagger.jsonl`` and the resume checkpoint; returns the per-round log."""
    from .policy_agent import save_agent

    if args.algo != "ppo":
        raise SystemExit("--dagger-rounds needs --algo ppo (it fits PPO's policy: the action mean or the plan logits)")
    dc = DaggerConfig(rounds=args.dagger_rounds, episodes_per_round=args.dagger_episodes, gamma=args.gamma,
                      teacher=args.dagger_teacher, temperature=args.dagger_temperature)
    log = dagger(model, cfg, fc, env_kwargs, 2000 + 1000 * args.seed + 500_000, dc, args.seed, args.progress,
                 policy=args.policy)
    with open(out / "dagger.jsonl", "w") as fh:
        fh.writelines(json.dumps(row) + "\n" for row in log)
    save_agent(model, out / "checkpoint.zip", {**meta, "num_timesteps": 0, "dagger": log})
    return log

