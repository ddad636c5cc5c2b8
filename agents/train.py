"""Train a navigation policy (PPO by default, SAC optional) on CrowdNav-v0.

    python -m agents.train --obs forecast --forecaster crowdmac --miss-rate 0.3 \
        --timesteps 300000 --n-envs 2 --seed 0 --out runs/agents/ppo_crowdmac_s0

Pipeline: N subprocess envs (no forecaster; the oracle's true future is filled inside them) ->
VecMonitor -> :class:`agents.vec.ForecastVecWrapper` (one batched forecaster call per vector
step, then robot-centred crops) -> PPO with :class:`agents.policies.CrowdCNN`.

Outputs in ``--out``: ``tb/`` (TensorBoard), ``checkpoint.zip`` (every ``--checkpoint-freq``
steps, written atomically; a rerun with the same ``--out`` resumes from it), ``best.zip`` (best
validation success on seeds 0..``--eval-episodes``-1), ``final.zip``, ``evaluations.jsonl`` (the
learning curve), each ``.zip`` with a ``.json`` sidecar holding the obs config, forecaster and the
command. Training episodes are seeded from ``2000 + 1000 * seed`` upwards, a resumed run from a seed
of its own (:func:`training_seed`); never a validation or test seed.
"""

from __future__ import annotations

import dataclasses
import json
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from crowdnav_env.cli import parse_dataclass

from .imitation import check_teacher, imitate
from .policy_agent import PLAN_POLICIES, POLICIES, meta_path, save_agent


@dataclass
class Args:
    obs: str = "forecast"
    """what the policy sees: state (robot only) | past (past maps) | forecast (past + forecast maps)"""
    forecaster: str = "crowdmac"
    """forecaster for --obs forecast: crowdmac | crowdmac_refined | crowdmac_tracks | persistence | flow | constant_velocity |
    constant_velocity_coast | oracle"""
    miss_rate: float = 0.3
    """probability a pedestrian is missed per frame during training"""
    miss_mode: str = "iid"
    """iid | track | occlusion"""
    scenario: str = "crossing"
    """CrowdNav-v0 scenario"""
    collision_penalty: float = -0.25
    """training reward on collision (env default -0.25, CrowdNav's); evaluation metrics do not use rewards"""
    timesteps: int = 200_000
    """total env steps (all envs together)"""
    n_envs: int = 2
    """parallel envs (subprocesses when > 1)"""
    seed: int = 0
    """training seed (torch, PPO and the training episodes' seeds 2000 + 1000 * seed + i)"""
    out: str = "runs/agents/run"
    """output folder; rerunning with the same folder resumes from its checkpoint"""
    algo: str = "ppo"
    """ppo | sac"""
    policy: str = "cnn"
    """cnn (a CNN on the crops, velocity actions) | plans (scores the MPC's candidate plans from the same crops; PPO only,
    agents/plan_policy.py) | cnn_plans (the CNN on the crops choosing one of those plans; PPO only)"""
    n_steps: int = 256
    """PPO rollout length per env"""
    batch_size: int = 256
    """minibatch size"""
    n_epochs: int = 5
    """PPO epochs per rollout"""
    learning_rate: float = 3e-4
    """Adam learning rate"""
    gamma: float = 0.99
    """discount"""
    ent_coef: float = 0.0
    """PPO entropy bonus"""
    crop_px: int = 32
    """side of the robot-centred map crop (px; 0.2 m each)"""
    pool: int = 1
    """average-pool the crop by this factor (e.g. --crop-px 64 --pool 2: 12.8 m seen at 0.4 m/px)"""
    dagger_rounds: int = 0
    """DAgger rounds from the --dagger-teacher planner before PPO (0: PPO from scratch; see agents/imitation.py;
    with --policy plans the teacher's plan index is imitated)"""
    dagger_episodes: int = 40
    """teacher/student episodes per DAgger round"""
    dagger_teacher: str = "forecast_mpc_oracle"
    """the DAgger teacher, a planner: forecast_mpc_oracle (the true future) or one on the student's own input
    (forecast_mpc_<--forecaster>; with --obs past, forecast_mpc_persistence)"""
    dagger_temperature: float = 0.0
    """> 0 (--policy plans / cnn_plans): imitate the teacher's scores of every candidate plan, softmax(-cost / T)
    with T in metres of goal progress, instead of only the plan it picks (distillation; 0: its pick)"""
    init_from: str = ""
    """start from this saved agent (e.g. a DAgger run's checkpoint.zip) when --out has no checkpoint yet; it must have
    the same --policy and observation; its DAgger log is carried into every sidecar of the new run"""
    eval_freq: int = 20_000
    """validate every this many env steps (0: never)"""
    eval_episodes: int = 100
    """validation episodes (seeds 0..N-1)"""
    checkpoint_freq: int = 10_000
    """checkpoint every this many env steps"""
    threads: int = 1
    """torch threads (leave 1 on a shared 2-core machine)"""
    forecast_every: int = 1
    """run the forecaster every K env steps; in between the policy sees the last forecast moved on (CrowdNavEnv
    forecast_every; evaluation uses the same K, from the sidecar)"""
    forecast_between: str = ""
    """with --forecast-every K > 1: a cheaper forecaster (e.g. constant_velocity_coast) run at the steps between,
    fused cell-wise (max) into the moved-on forecast (CrowdNavEnv forecast_between; saved in the sidecar)"""
    forecast_threads: int = 2
    """torch threads for the training envs' forecasts only (the env subprocesses wait then; 0: as --threads)"""
    progress: bool = True
    """show a progress bar"""
    subprocess: bool = True
    """run envs in subprocesses (SubprocVecEnv) rather than in-process (DummyVecEnv)"""
    crowd_pool: int = 0
    """train on this many fixed crowds (episode seeds 2000 + 1000 * seed + j, j < N <= 1000) in random order,
    so a learned forecaster's answers are reused from memory; 0: a new crowd every episode"""
    forecast_memo_gb: float = 4.0
    """memory for remembered forecasts (validation seeds, crowd pool; crowdnav_env.forecasters.MemoForecaster); 0: off"""
    prefill_pool: bool = False
    """with --crowd-pool, forecast every step of the pool's crowds up front in batches (agents.vec.prefill_pool;
    with --forecast-every K the forecaster's steps, and --forecast-between's the steps between);
    measured: no faster at 1 thread, 1.04-1.07x the env-steps/s at 2 threads on an idle machine"""
    prefill_threads: int = 2
    """torch threads while prefilling (the training envs wait then; on a busy machine use 1)"""


def parse_args(argv: Sequence[str] | None = None) -> Args:
    """``--field-name value`` for every field of :class:`Args`; booleans take ``--x/--no-x``."""
    args = parse_dataclass(Args, argv, __doc__.split("\n\n")[0])
    if args.obs not in ("state", "past", "forecast"):
        raise SystemExit(f"--obs {args.obs!r}; valid: state, past, forecast")
    if args.algo not in ("ppo", "sac"):
        raise SystemExit(f"--algo {args.algo!r}; valid: ppo, sac")
    if args.policy not in POLICIES:
        raise SystemExit(f"--policy {args.policy!r}; valid: {', '.join(POLICIES)}")
    if args.policy in PLAN_POLICIES and (args.algo != "ppo" or args.obs == "state"):
        raise SystemExit(f"--policy {args.policy} needs --algo ppo and --obs past or forecast")
    from crowdnav_env.forecasters import FORECASTERS, check_forecast_every

    try:
        check_forecast_every(args.forecast_every)
    except ValueError as e:
        raise SystemExit(f"--forecast-every: {e}") from None
    if args.forecast_between and (args.forecast_every == 1 or args.obs != "forecast" or args.forecaster == "oracle"):
        raise SystemExit(f"--forecast-between {args.forecast_between}: needs --obs forecast with a learned or "
                         "classical --forecaster and --forecast-every > 1")
    if args.forecast_every > 1 and args.obs != "forecast":
        raise SystemExit(f"--forecast-every {args.forecast_every} with --obs {args.obs}: only forecast obs have a "
                         "forecaster to run less often")
    if args.forecast_between:
        if args.forecast_between not in FORECASTERS or args.forecast_between == "oracle":
            valid = sorted(set(FORECASTERS) - {"oracle"})
            raise SystemExit(f"--forecast-between {args.forecast_between!r}; valid: {valid}")
    if args.init_from and args.dagger_rounds:
        raise SystemExit("--init-from and --dagger-rounds: choose one start (the --init-from agent's own DAgger log is kept)")
    if args.dagger_temperature < 0 or (args.dagger_temperature and args.policy not in PLAN_POLICIES):
        raise SystemExit(f"--dagger-temperature {args.dagger_temperature}: needs a value >= 0 and --policy plans or "
                         "cnn_plans (a policy over the teacher's candidate plans)")
    if args.dagger_rounds:
        try:
            check_teacher(args.dagger_teacher, args.obs, args.forecaster)
        except ValueError as e:
            raise SystemExit(f"--dagger-teacher: {e}") from None
    if not 0 <= args.crowd_pool <= 1000:
        raise SystemExit(f"--crowd-pool {args.crowd_pool}: need 0..1000 (a seed's training crowds are 1000 seeds wide)")
    return args


def command_line(args: Args) -> str:
    """The command that reproduces ``args``: every valued field, and each boolean that differs from
    its default as ``--x`` / ``--no-x`` (``--prefill-pool`` changes how the forecasts are batched,
    so a command without it is not the run's); an empty path that is empty by default is left out."""
    parts = []
    for f in dataclasses.fields(Args):
        flag, value = f.name.replace("_", "-"), getattr(args, f.name)
        if isinstance(value, bool):
            if value != f.default:
                parts.append(f"--{flag}" if value else f"--no-{flag}")
        elif value == "" == f.default:  # an unset path (--init-from)
            continue
        else:
            parts.append(f"--{flag} {shlex.quote(str(value))}")
    return "python -m agents.train " + " ".join(parts)


def build(args: Args, forecaster_obj: Any = None):
    """(venv, obs config, resolved forecaster or its name) for ``args``.

    A forecaster is wrapped in a :class:`MemoForecaster` for validation, whose
    seeds repeat at every check, and for training only with a crowd pool: fresh crowds never
    repeat, and their answers would push the validation ones out. (A forecaster that reads
    detections and is not remembered here, make_vec_env puts behind a memo that keeps nothing: the
    route that brings the detections from the envs.)"""
    from crowdnav_env.forecasters import MemoForecaster, remembered, resolve_forecaster

    from .observation import ObsConfig
    from .vec import make_vec_env

    cfg = ObsConfig(mode=args.obs, crop_px=args.crop_px, pool=args.pool)
    fc: Any = None
    train_fc: Any = None
    if args.obs == "forecast":
        fc = "oracle" if args.forecaster == "oracle" else (forecaster_obj or resolve_forecaster(args.forecaster))
        train_fc = fc
        if fc != "oracle":
            fc = remembered(fc, args.forecast_memo_gb)
            if args.crowd_pool and isinstance(fc, MemoForecaster):
                train_fc = fc
    seed = training_seed(args.seed)  # also the first crowd of a pool, which a resumed run keeps
    venv = make_vec_env(cfg, args.n_envs, seed, train_fc, subprocess=args.subprocess, pool=args.crowd_pool, pool_base=seed,
                        forecast_threads=args.forecast_threads, **env_kwargs(args))
    return venv, cfg, fc


def env_kwargs(args: Args) -> dict[str, Any]:
    """The CrowdNav-v0 arguments of the training envs."""
    return dict(scenario=args.scenario, miss_rate=args.miss_rate, miss_mode=args.miss_mode,
                collision_penalty=args.collision_penalty, forecast_every=args.forecast_every,
                forecast_between=args.forecast_between or None)


def prefill(args: Args, venv: Any) -> dict[str, Any] | None:
    """Forecast the crowd pool's steps up front (:func:`agents.vec.prefill_pool`) when training on a
    pool with a remembered forecaster; None otherwise."""
    from crowdnav_env.forecasters import MemoForecaster

    from .vec import prefill_pool, torch_threads

    if not (args.crowd_pool and args.prefill_pool and isinstance(venv.forecaster, MemoForecaster)):
        return None
    with torch_threads(args.prefill_threads):
        filled = prefill_pool(venv.forecaster, venv.pool_seeds, env_kwargs(args), progress=args.progress,
                              between=venv.between)  # a memo too: the wrapper remembers it beside the forecaster
    if filled["skipped"]:
        print(f"--prefill-pool: nothing prefilled, {filled['skipped']}", file=sys.stderr)
    return filled


NO_SCORE = (-1.0, -float("inf"))  # below every validation score


def training_seed(seed: int, resumed_at: int = 0) -> int:
    """Seed of the first training env (env i gets this + i): ``2000 + 1000 * seed`` for a fresh run.
    A run resumed at ``resumed_at`` steps gets a seed derived from (seed, resumed_at), >= 10000, so it
    meets new crowds instead of replaying its first episodes; never a validation or test seed."""
    if resumed_at <= 0:
        return 2000 + 1000 * seed
    return 10_000 + int(np.random.SeedSequence([seed, resumed_at]).generate_state(1)[0] % 2**30)


def _score(rec: dict) -> tuple[float, float]:
    """Validation ranking of a checkpoint: success rate, then fewer collisions."""
    return rec["success_rate"], -rec["collision_rate"]


def make_callbacks(args: Args, cfg: Any, fc: Any, meta: dict[str, Any], out: Path):
    """Checkpoint + validation callbacks (SB3 ``BaseCallback``)."""
    from stable_baselines3.common.callbacks import BaseCallback

    from .evaluate import evaluate
    from .policy_agent import PolicyAgent

    class Checkpoint(BaseCallback):
        """Atomic ``checkpoint.zip`` every ``checkpoint_freq`` steps (the resume point)."""

        def __init__(self) -> None:
            super().__init__()
            self.last = 0

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last >= args.checkpoint_freq:
                self.last = self.num_timesteps
                save_agent(self.model, out / "checkpoint.zip", {**meta, "num_timesteps": self.num_timesteps})
            return True

    class Validation(BaseCallback):
        """Success rate on validation seeds 0..N-1 (``info["is_success"]``); keeps ``best.zip``
        (highest success; ties, such as every point at 0 early in training, go to fewer collisions)."""

        def __init__(self) -> None:
            super().__init__()
            self.last = 0
            self.best = NO_SCORE
            log = out / "evaluations.jsonl"
            if log.exists():
                for line in log.read_text().splitlines():
                    rec = json.loads(line)
                    self.best, self.last = max(self.best, _score(rec)), rec["timesteps"]

        def _on_step(self) -> bool:
            if args.eval_freq <= 0 or self.num_timesteps - self.last < args.eval_freq:
                return True
            self.last = self.num_timesteps
            self.best = validate(self.model, self.num_timesteps, self.best, self.logger)
            return True

    def validate(model: Any, timesteps: int, best: tuple[float, float], logger: Any = None) -> tuple[float, float]:
        """Validation episodes -> evaluations.jsonl; keeps best.zip. Returns the new best."""
        agent = PolicyAgent(model, cfg, fc, name="validation", policy=args.policy,
                            forecast_every=args.forecast_every, forecast_between=args.forecast_between or None)
        rec = evaluate(agent, args.eval_episodes, args.miss_rate, args.miss_mode, args.scenario,
                       seeds=range(args.eval_episodes), progress=False, threads=args.threads)
        if logger is not None:
            for k in ("success_rate", "collision_rate", "timeout_rate", "nav_time_s"):
                logger.record(f"eval/{k}", rec[k])
        row = {"timesteps": timesteps, "wall_s": time.time() - t_start,
               **{k: rec[k] for k in ("success_rate", "collision_rate", "timeout_rate", "nav_time_s")}}
        with open(out / "evaluations.jsonl", "a") as fh:
            fh.write(json.dumps(row) + "\n")
        if _score(rec) > best:
            best = _score(rec)
            save_agent(model, out / "best.zip", {**meta, "num_timesteps": timesteps, "validation": row})
        return best

    t_start = time.time()
    return [Checkpoint(), Validation()], validate


def initial_agent(args: Args, meta: dict[str, Any]) -> Path:
    """The ``--init-from`` agent's path, after checking that it is one this run can continue."""
    path = Path(args.init_from)
    side = meta_path(path)
    if path.suffix != ".zip" or not path.exists() or not side.exists():
        raise SystemExit(f"--init-from {path}: need a saved agent (.zip) with its .json sidecar")
    try:
        other = json.loads(side.read_text())
    except json.JSONDecodeError as exc:  # a checkpoint whose sidecar was cut short
        raise SystemExit(f"--init-from {path}: its sidecar {side} is not JSON ({exc})") from exc
    for key in (k for k in ("algo", "policy", "obs") if other.get(k) != meta[k]):
        raise SystemExit(f"--init-from {path}: its {key} is {other.get(key)!r}, this run's {meta[key]!r}")
    return path


def train(args: Args, forecaster_obj: Any = None) -> Path:
    """Train (or resume) as ``args`` says; returns the path of ``final.zip``."""
    import torch
    from stable_baselines3 import PPO, SAC

    from crowdnav_env.forecasters import MemoForecaster

    from .plan_policy import PlanIndexVecWrapper, PlanPolicy, PlanVecWrapper
    from .policies import CrowdCNN

    torch.set_num_threads(args.threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    venv, cfg, fc = build(args, forecaster_obj)
    filled = prefill(args, venv)  # its time counts in env_steps_per_s: it is part of training
    if args.policy == "plans":
        venv = PlanVecWrapper(venv, cfg)
    elif args.policy == "cnn_plans":
        venv = PlanIndexVecWrapper(venv)
    cmd = command_line(args)
    meta = {"algo": args.algo, "policy": args.policy, "obs": cfg.to_dict(), "forecaster": args.forecaster if args.obs == "forecast" else None,
            "miss_rate": args.miss_rate, "miss_mode": args.miss_mode, "scenario": args.scenario, "seed": args.seed,
            "timesteps": args.timesteps, "forecast_every": args.forecast_every,
            "forecast_between": args.forecast_between or None, "command": cmd, **({"init_from": args.init_from} if args.init_from else {})}
    algo = PPO if args.algo == "ppo" else SAC
    ckpt = out / "checkpoint.zip"
    start = ckpt if ckpt.exists() else (initial_agent(args, meta) if args.init_from else None)
    if start is not None:
        side = start.with_suffix(".json")  # a checkpoint copied without its sidecar resumes, without the log
        if "dagger" in (start_meta := json.loads(side.read_text()) if side.exists() else {}):
            meta["dagger"] = start_meta["dagger"]  # imitation happened before this start: its log stays along
        model = algo.load(str(start), env=venv, device="cpu", tensorboard_log=str(out / "tb"))
        venv.seed(training_seed(args.seed, model.num_timesteps))  # applied at learn()'s first reset
        print(f"resuming from {start} at {model.num_timesteps} steps", file=sys.stderr)
    else:
        policy_kwargs = dict(features_extractor_class=CrowdCNN, net_arch=dict(pi=[128], vf=[128]) if
                             args.algo == "ppo" else [256, 256])
        policy: Any = "MultiInputPolicy"
        if args.policy == "plans":
            policy, policy_kwargs = PlanPolicy, {}
        common = dict(learning_rate=args.learning_rate, gamma=args.gamma, batch_size=args.batch_size,
                      policy_kwargs=policy_kwargs, tensorboard_log=str(out / "tb"), seed=args.seed,
                      device="cpu", verbose=0)
        if args.algo == "ppo":
            model = PPO(policy, venv, n_steps=args.n_steps, n_epochs=args.n_epochs,
                        ent_coef=args.ent_coef, **common)
        else:
            model = SAC("MultiInputPolicy", venv, buffer_size=100_000, learning_starts=1000, **common)
    if not ckpt.exists() and args.dagger_rounds > 0:
        meta = {**meta, "dagger": imitate(args, model, cfg, fc, out, meta, env_kwargs(args))}  # in every sidecar from here on
        if args.eval_freq > 0:  # the imitated policy is the first candidate for best.zip
            make_callbacks(args, cfg, fc, meta, out)[1](model, 0, NO_SCORE)
    callbacks, _ = make_callbacks(args, cfg, fc, meta, out)  # reads the validation log so far
    remaining = max(0, args.timesteps - model.num_timesteps)
    t0, s0 = time.time(), model.num_timesteps
    if remaining:
        model.learn(remaining, callback=callbacks, reset_num_timesteps=False,
                    tb_log_name=args.algo, progress_bar=args.progress)
    dt = time.time() - t0 + (filled["seconds"] if filled else 0.0)
    final = out / "final.zip"
    memo = ({"forecast_memo": {"hits": fc.hits, "misses": fc.misses, "gib": fc.bytes / 2**30,
                               "maps_fetched": venv.maps_fetched,  # map stacks sent by the envs on request
                               "prefill": filled}}  # its samples count both memos'
            if isinstance(fc, MemoForecaster) else {})
    if memo and isinstance(venv.between, MemoForecaster):  # the --forecast-between forecaster's own memo
        b = venv.between
        memo["forecast_memo"]["between"] = {"hits": b.hits, "misses": b.misses, "gib": b.bytes / 2**30}
    save_agent(model, final, {**meta, "num_timesteps": model.num_timesteps,
                              "env_steps_per_s": (model.num_timesteps - s0) / max(dt, 1e-9), **memo})
    save_agent(model, ckpt, {**meta, "num_timesteps": model.num_timesteps})
    venv.close()
    return final


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    final = train(args)
    print(json.dumps({"final": str(final), "best": str(Path(args.out) / "best.zip")}))


if __name__ == "__main__":
    main()
