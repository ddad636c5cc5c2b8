"""SB3 vector env with one batched forecaster call per vector step, and the policy-obs adapter.

Why split the adapter between the subprocesses and the main process: a learned forecaster
(CrowdMAC) is far cheaper per sample in one batch of N than in N calls of batch 1, and one copy of
its weights beats N, so it runs once per vector step in the main process
(:class:`ForecastVecWrapper`). Everything else is done *inside* each subprocess env
(:class:`SubprocAdapter`): the robot features and the crops of the past maps, and, for the
oracle, the true future (which needs that env's simulator; only the forecast frames the policy
uses are rasterised). So only small crops cross the process pipes; the full 8 x 80 x 80 past
maps travel only when a learned forecaster needs them. (Measured: shipping the oracle's full
12 x 80 x 80 forecast through the pipes cost 3x the env-steps/s.)

Terminal observations (SB3 puts them in ``info["terminal_observation"]`` and PPO bootstraps
from them on time-outs) go into the *same* forecaster call, appended to the batch, so they are
adapted exactly like every other observation.

The result is identical to :func:`agents.observation.adapt_batch` on the env's raw obs (a test
checks it), which is what :class:`agents.policy_agent.PolicyAgent` uses at evaluation.

Crowd pool (``pool > 0``): every episode replays one of ``pool`` fixed crowds (episode seeds
``pool_base + j``, picked by each env's own generator). With the robot invisible and ``iid`` or
``track`` misses a crowd's maps do not depend on what the robot does, so a
:class:`~crowdnav_env.forecasters.MemoForecaster` answers every revisit from memory.

Maps on request (the forecaster is a ``MemoForecaster``): each subprocess sends a 16-byte
:func:`~crowdnav_env.forecasters.map_digest` of its past maps instead of the 200 kB maps, and
keeps its last two map stacks (the current obs and a terminal one); the main process fetches
the maps (``past_maps``, one ``env_method`` call in a vector step that has any) only for digests
the memo has not seen. Why: on a pool the memo answers ~95% of the samples, so shipping and digesting every
sample's maps in the main process was most of what remained of the forecasting overhead.
A forecaster that reads the detector's points (``crowdmac_tracks``, ``constant_velocity``) gets
them the same way: the subprocess keeps each stack's detections beside its maps
(``send_points``), and both travel on request, so training sees exactly the forecasts that
:class:`~crowdnav_env.env.CrowdNavEnv` gives at evaluation.

Forecast threads (``forecast_threads``): while the main process forecasts, the env subprocesses
have sent their observations and wait for the next action, so their cores are idle; the forecast
call alone runs with that many torch threads (the policy keeps its own setting).
"""

from __future__ import annotations

import contextlib
import sys
import time
import warnings
from typing import Any, Callable, Iterator, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecEnvWrapper, VecMonitor

from crowdnav_env.env import CrowdNavEnv
from crowdnav_env.forecasters import (T_OBS, T_PRED, Forecaster, MemoForecaster, RollingDigest, is_oracle,
                                      resolve_forecaster, run_forecast, shift_forecast, uses_points)

from .observation import ObsConfig, ego_maps, robot_features


class SubprocAdapter(gym.Wrapper):
    """Inside a subprocess: raw obs -> ``robot`` features, ``maps`` (past crops [+ oracle crops]),
    and, when ``send_density``, the robot's pixel position ``uv`` and the full ``density``, or
    with ``maps_on_request`` its ``digest`` (the maps then come from :meth:`past_maps`, with the
    detections in map pixels when ``send_points``)."""

    RECENT = 2  # map stacks kept for past_maps: the current obs and a terminal one

    def __init__(self, env: CrowdNavEnv, cfg: ObsConfig, oracle: bool, send_density: bool,
                 pool: int = 0, pool_base: int = 0, maps_on_request: bool = False, send_points: bool = False):
        super().__init__(env)
        self.cfg, self.oracle, self.send_density = cfg, oracle, send_density
        self.maps_on_request = send_density and maps_on_request
        if send_points and not self.maps_on_request:
            raise ValueError("send_points needs maps_on_request: detections travel only with fetched maps")
        self.send_points = send_points
        self._recent: dict[bytes, Any] = {}  # digest -> past maps [, detections], the last RECENT obs
        self._digest = RollingDigest()  # map_digest, each frame hashed once
        if pool < 0:
            raise ValueError(f"pool must be >= 0 crowds, got {pool}")
        self.pool, self.pool_base = pool, pool_base
        self._pick = np.random.default_rng(pool_base)  # which pool crowd each episode replays
        self.episode_seed: int | None = None  # the seed of the current episode, when the adapter chose it
        s = cfg.map_px
        n_maps = 0 if cfg.mode == "state" else len(cfg.past_frames) + (len(cfg.forecast_frames) if oracle else 0)
        sp: dict[str, spaces.Space] = {"robot": spaces.Box(-np.inf, np.inf, (7,), dtype=np.float32)}
        if n_maps:
            sp["maps"] = spaces.Box(0.0, np.inf, (n_maps, s, s), dtype=np.float32)
        self.forecast_every = int(env.unwrapped.config["forecast_every"])
        if oracle and self.forecast_every > 1 and env.unwrapped.config["robot_visible"]:
            # _oracle_maps moves on the future simulated now; CrowdNavEnv shows the one simulated at
            # the last forecast, and with a visible robot the two differ (the crowd reacts to it)
            raise ValueError("oracle forecasts with forecast_every > 1 and robot_visible=True are not supported "
                             "in the training envs")
        if send_density and self.forecast_every > 1:
            sp["age"] = spaces.Box(0, self.forecast_every - 1, (1,), dtype=np.int64)  # steps since a forecast was due
        if send_density:
            m = env.unwrapped.grid.size_px
            if self.maps_on_request:
                sp["digest"] = spaces.Box(0, 255, (16,), dtype=np.uint8)
            else:
                sp["density"] = spaces.Box(0.0, np.inf, (T_OBS, m, m), dtype=np.float32)
            sp["uv"] = spaces.Box(-np.inf, np.inf, (2,), dtype=np.float64)  # float64: floor() must match
        self.observation_space = spaces.Dict(sp)

    def _adapt(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        cfg, env = self.cfg, self.env.unwrapped
        out = {"robot": robot_features(obs["robot"][None], cfg.v_max_mps)[0]}
        if cfg.mode == "state":
            return out
        uv = cfg.grid.world_to_px(obs["robot"][4:6].astype(np.float64))[None]
        maps = obs["density"][list(cfg.past_frames)]
        if self.oracle:
            maps = np.concatenate([maps, self._oracle_maps(env)])
        out["maps"] = ego_maps(maps[None], uv, cfg)[0]
        if self.send_density:
            out["uv"] = uv[0]
            if self.forecast_every > 1:
                out["age"] = np.array([env.steps % self.forecast_every], dtype=np.int64)
            if self.maps_on_request:
                key = self._digest(obs["density"])
                self._recent.pop(key, None)
                self._recent[key] = (obs["density"], env.detections_px()) if self.send_points else obs["density"]
                while len(self._recent) > self.RECENT:
                    del self._recent[next(iter(self._recent))]
                out["digest"] = np.frombuffer(key, dtype=np.uint8).copy()
            else:
                out["density"] = obs["density"]
        return out

    def past_maps(self, keys: list[bytes]) -> dict[bytes, Any]:
        """The past maps of those ``keys`` this env sent last (``maps_on_request``); with
        ``send_points``, ``(maps, detections)`` pairs."""
        return {k: self._recent[k] for k in keys if k in self._recent}

    def _oracle_maps(self, env: CrowdNavEnv) -> np.ndarray:
        """The true future frames the policy uses. With the robot invisible the future does not
        depend on the robot, so a frame rasterised now is reused two steps later (frames are every
        other one): one new raster per step instead of six."""
        frames = self.cfg.forecast_frames
        fut = env.true_future_positions(max(frames) + 1)
        if env.config["robot_visible"]:
            self._cache.clear()  # the future is re-simulated every step
        out = []
        age = env.steps % self.forecast_every  # forecast_every > 1: the true future as of `age` steps ago
        for k in frames:
            k = min(k, T_PRED - 1 - age)  # past that answer's horizon: its last frame (CrowdNavEnv's shift)
            key = env.steps + k + 1  # absolute frame index
            if key not in self._cache:
                self._cache[key] = env.grid.rasterize(fut[k])
            out.append(self._cache[key])
        for key in [key for key in self._cache if key <= env.steps]:
            del self._cache[key]
        return np.stack(out)

    def reset(self, **kwargs):
        self._cache: dict[int, np.ndarray] = {}
        if self.pool:
            if kwargs.get("seed") is not None:  # venv.seed(): reseeds the choice of crowds, not the pool
                self._pick = np.random.default_rng(kwargs["seed"])
            self.episode_seed = self.pool_base + int(self._pick.integers(self.pool))
            kwargs = {**kwargs, "seed": self.episode_seed}
        obs, info = self.env.reset(**kwargs)
        return self._adapt(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._adapt(obs), reward, terminated, truncated, info


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the body with ``n`` torch intra-op threads, then restore the previous count; ``n`` <= 0
    leaves them alone. (torch is always there: stable-baselines3 needs it.)"""
    import torch

    if n <= 0 or torch.get_num_threads() == n:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class ForecastVecWrapper(VecEnvWrapper):
    """Subprocess-adapted obs -> policy obs, forecasting all envs (and terminal obs) in one call.

    Args:
        venv: SB3 VecEnv of :class:`SubprocAdapter`-wrapped CrowdNav-v0 envs.
        cfg: the policy observation config.
        forecaster: a learned/map forecaster (name or object), or None (past/state/oracle).
        forecast_threads: torch threads for the forecast call only (module docstring); 0 leaves
            the process's setting.
        between: with envs that run the forecaster every K > 1 steps, a cheaper forecaster for the
            steps between, fused cell-wise (max) into the moved-on answer (CrowdNavEnv's
            ``forecast_between``); remembered like ``forecaster`` when that is a memo.
    """

    def __init__(self, venv: VecEnv, cfg: ObsConfig, forecaster: str | Forecaster | None = None,
                 forecast_threads: int = 0, between: str | Forecaster | None = None):
        super().__init__(venv, observation_space=cfg.observation_space())
        self.cfg = cfg
        if forecast_threads < 0:
            raise ValueError(f"forecast_threads must be >= 0, got {forecast_threads}")
        self.forecast_threads = forecast_threads
        self.forecaster = resolve_forecaster(forecaster) if cfg.mode == "forecast" else None
        if is_oracle(self.forecaster):
            raise ValueError("the oracle is filled inside the envs (SubprocAdapter(oracle=True)); pass forecaster=None")
        sent = venv.observation_space.spaces
        if uses_points(self.forecaster) and "digest" not in sent:
            warnings.warn(f"{getattr(self.forecaster, 'name', self.forecaster)!r} reads detections, but training envs send "
                          "maps only: it finds people as map peaks here (weaker), while CrowdNavEnv at evaluation "
                          "hands it the detector's points (remember it, MemoForecaster, to send them)", stacklevel=2)
        if self.forecaster is not None and "density" not in sent and "digest" not in sent:
            raise ValueError("a forecaster needs envs adapted with send_density=True")
        if "digest" in sent and not isinstance(self.forecaster, MemoForecaster):
            raise ValueError("envs that send map digests (maps_on_request) need a MemoForecaster, "
                             f"got {type(self.forecaster).__name__}")
        self.between = resolve_forecaster(between) if self.forecaster is not None else None
        if self.between is not None:
            if is_oracle(self.between):
                raise ValueError("the oracle cannot be the forecaster between runs")
            if "age" not in sent:
                raise ValueError("a forecaster between runs needs envs with forecast_every > 1")
            if isinstance(self.forecaster, MemoForecaster) and not isinstance(self.between, MemoForecaster):
                self.between = MemoForecaster(self.between, self.forecaster.max_bytes)
        self._fresh: dict[int, np.ndarray] = {}  # env -> its last forecast (envs with forecast_every > 1)
        self.forecast_calls = 0  # one per reset/step that forecasts: tests check the batching
        self.maps_fetched = 0  # map stacks fetched from the envs (maps_on_request)
        self.pool_seeds: range = range(0)  # the episode seeds of the crowd pool (make_vec_env sets them)

    def _forecast(self, batch: dict[str, np.ndarray], owners: list[int], forecaster: Any = None) -> np.ndarray:
        """``forecaster``'s (default: the wrapper's) forecasts for the batch; ``owners[i]``: the env that sent row i."""
        forecaster = self.forecaster if forecaster is None else forecaster
        if "density" in batch:
            return run_forecast(forecaster, batch["density"])  # maps only: points stay in the subprocesses
        keys = [d.tobytes() for d in batch["digest"]]

        def fetch(missing: list[bytes]) -> np.ndarray:
            want = set(missing)
            envs = sorted({i for i, k in zip(owners, keys) if k in want})
            got: dict[bytes, np.ndarray] = {}
            for part in self.venv.env_method("past_maps", missing, indices=envs):
                got.update(part)
            lost = [k.hex() for k in missing if k not in got]
            if lost:
                raise RuntimeError(f"envs {envs} no longer hold the maps of digests {lost}")
            self.maps_fetched += len(missing)
            rows = [got[k] for k in missing]
            if not isinstance(rows[0], tuple):  # maps only: the envs send no points
                if forecaster.needs_points:
                    raise RuntimeError(f"{forecaster.name!r} reads detections, but the envs send maps only "
                                       "(make_vec_env sets send_points for the forecasters it is given)")
                return np.stack(rows)
            maps = np.stack([r[0] for r in rows])  # (maps, detections) pairs
            return (maps, [r[1] for r in rows]) if forecaster.needs_points else maps

        return forecaster.forecast_keys(keys, fetch)

    def _forecasts(self, batch: dict[str, np.ndarray], owners: list[int], n: int) -> np.ndarray:
        """Every row's forecast: the forecaster's, for the rows whose env is due one (all rows unless
        the envs run with ``forecast_every`` > 1), and for the others their env's last answer
        moved on by the steps since (``CrowdNavEnv``'s rule), fused with ``between``'s answer when
        there is one. Rows ``< n`` are the envs' current observations, which alone renew an env's
        last answer (a terminal observation belongs to the episode that just ended)."""
        ages = batch["age"][:, 0] if "age" in batch else np.zeros(len(owners), dtype=np.int64)
        due = np.flatnonzero(ages == 0)
        fc: np.ndarray | None = None
        if len(due):
            with torch_threads(self.forecast_threads):
                got = self._forecast({k: v[due] for k, v in batch.items()} if len(due) < len(owners) else batch,
                                     [owners[i] for i in due])
            self.forecast_calls += 1
            if len(due) == len(owners):
                fc = got
            else:
                fc = np.empty((len(owners),) + got.shape[1:], dtype=got.dtype)
                fc[due] = got
        late = np.flatnonzero(ages > 0)
        cheap = None
        if self.between is not None and len(late):
            cheap = self._forecast({k: v[late] for k, v in batch.items()}, [owners[i] for i in late], self.between)
        for j, i in enumerate(late):
            last = self._fresh.get(owners[i])
            if last is None:
                raise RuntimeError(f"env {owners[i]} is {ages[i]} steps past a forecast this wrapper never made")
            if fc is None:
                fc = np.empty((len(owners),) + last.shape, dtype=last.dtype)
            fc[i] = shift_forecast(last, int(ages[i]), None if cheap is None else cheap[j])
        for i in due[due < n]:
            self._fresh[owners[i]] = fc[i]
        return fc

    def _adapt(self, obs: dict[str, np.ndarray], extra: list[dict[str, np.ndarray]], extra_env: list[int] = ()
               ) -> tuple[dict[str, np.ndarray], list[dict[str, np.ndarray]]]:
        n = obs["robot"].shape[0]
        batch = {k: np.asarray(v) for k, v in obs.items()}
        if extra:
            batch = {k: np.concatenate([batch[k], np.stack([e[k] for e in extra])]) for k in batch}
        out = {"robot": batch["robot"]}
        if "maps" in batch:
            out["maps"] = batch["maps"]
        if self.forecaster is not None:
            fc = self._forecasts(batch, list(range(n)) + list(extra_env), n)
            crops = ego_maps(fc[:, list(self.cfg.forecast_frames)], batch["uv"].astype(np.float64), self.cfg)
            out["maps"] = np.concatenate([out["maps"], crops], axis=1)
        main = {k: v[:n] for k, v in out.items()}
        rest = [{k: v[n + i] for k, v in out.items()} for i in range(len(extra))]
        return main, rest

    def reset(self) -> dict[str, np.ndarray]:
        obs, _ = self._adapt(self.venv.reset(), [])
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        term_idx = [i for i, info in enumerate(infos) if "terminal_observation" in info]
        obs, terms = self._adapt(obs, [infos[i]["terminal_observation"] for i in term_idx], term_idx)
        for i, t in zip(term_idx, terms):
            infos[i]["terminal_observation"] = t
        return obs, rewards, dones, infos


def env_factory(cfg: ObsConfig, oracle: bool, send_density: bool, env_kwargs: dict[str, Any],
                pool: int = 0, pool_base: int = 0, maps_on_request: bool = False,
                send_points: bool = False) -> Callable[[], gym.Env]:
    """A picklable constructor for a subprocess env (SubprocVecEnv seeds it via ``venv.seed``)."""

    def make() -> gym.Env:
        return SubprocAdapter(CrowdNavEnv(**env_kwargs), cfg, oracle, send_density, pool, pool_base, maps_on_request,
                              send_points)

    return make


def make_vec_env(cfg: ObsConfig, n_envs: int, seed: int, forecaster: str | Forecaster | None = None,
                 subprocess: bool = True, monitor: bool = True, pool: int = 0, pool_base: int | None = None,
                 forecast_threads: int = 0, forecast_between: str | Forecaster | None = None,
                 **env_kwargs: Any) -> ForecastVecWrapper:
    """N CrowdNav-v0 envs -> VecMonitor -> ForecastVecWrapper (policy obs), seeded ``seed + i``.

    ``pool`` > 0: episodes replay the crowds ``pool_base .. pool_base + pool - 1`` (``pool_base``
    defaults to ``seed``; module docstring). A :class:`MemoForecaster` gets its maps (and
    detections, when it reads them) on request (module docstring); so does any forecaster that
    reads detections, behind a memo of 1 byte, as CrowdNavEnv hands it them. ``forecast_threads``, and
    ``forecast_between`` (CrowdNavEnv's, run here: the envs have no forecaster): see
    :class:`ForecastVecWrapper`. Episode statistics
    are taken *below* the adapter so they are the env's own rewards/lengths.
    """
    fc = forecaster if cfg.mode == "forecast" else None
    oracle = fc is not None and (fc == "oracle" if isinstance(fc, str) else is_oracle(fc))
    if oracle:
        fc = None
    base = seed if pool_base is None else pool_base
    on_request = isinstance(fc, MemoForecaster)
    if forecast_between is not None and fc is None:
        why = (f"obs mode {cfg.mode!r} shows no forecast" if cfg.mode != "forecast"
               else "the oracle's future is exact at every step" if oracle else "no forecaster was given")
        raise ValueError(f"forecast_between={forecast_between!r} needs forecast obs from a learned or classical "
                         f"forecaster: {why}")
    between = resolve_forecaster(forecast_between)
    if fc is not None and not on_request:
        fc = resolve_forecaster(fc)
        if uses_points(fc) or uses_points(between):
            # a forecaster that reads detections (the main one or the one between) needs the envs to send
            # them, as CrowdNavEnv hands them over: only the memo route does; a memo of 1 byte remembers
            # nothing but takes that route
            fc, on_request = MemoForecaster(fc, max_bytes=1), True
    points = on_request and (fc.needs_points or uses_points(between))
    SubprocAdapter(CrowdNavEnv(**env_kwargs), cfg, oracle, fc is not None, pool, base)  # errors here, not in a subprocess
    fns = [env_factory(cfg, oracle, fc is not None, env_kwargs, pool, base, on_request, points) for _ in range(n_envs)]
    venv: VecEnv = SubprocVecEnv(fns, start_method="fork") if subprocess and n_envs > 1 else DummyVecEnv(fns)
    venv.seed(seed)
    if monitor:
        venv = VecMonitor(venv, info_keywords=("is_success", "collision", "timeout"))
    wrapped = ForecastVecWrapper(venv, cfg, fc, forecast_threads, between)
    wrapped.pool_seeds = range(base, base + pool)
    return wrapped


def prefill_pool(memo: MemoForecaster, seeds: Sequence[int], env_kwargs: dict[str, Any], batch: int = 16,
                 progress: bool = False, between: MemoForecaster | None = None) -> dict[str, Any]:
    """Forecast the pool's crowds step by step up front, in batches of ``batch``, into ``memo``.

    With ``forecast_every`` K > 1 in ``env_kwargs`` only the steps at which the envs run the
    forecaster (0, K, 2K, ...) go to ``memo``; the steps between go to ``between`` (the
    ``forecast_between`` forecaster's memo) when there is one, and nowhere otherwise (the last
    answer is moved on there, nothing is forecast).

    Why: during training the first visit of a (crowd, step) is forecast in a batch of one or two
    while the env subprocesses wait; up front the forecaster gets whole batches and, with the envs
    idle, a second thread (measured: 1.04-1.07x the training env-steps/s at 2 threads on an
    idle machine, no gain at 1). The crowd needs no robot, because with the robot invisible and
    ``iid``/``track`` misses its maps are the same whatever the robot does
    (``tests/crowdnav_env/test_env.py``). So a standing robot
    produces the maps of every step of the episode, including those after it would have collided.
    The memo stays exact either way (answers are keyed by the maps' digest); where the maps do
    depend on the robot (``robot_visible``, ``occlusion``) nothing is prefilled.

    Returns ``{"samples", "seconds", "skipped"}`` (``skipped``: why nothing was done, else None).
    """
    t0 = time.perf_counter()
    env = CrowdNavEnv(**{k: v for k, v in env_kwargs.items() if k != "forecast_between"})  # the envs forecast nothing
    every = int(env.config["forecast_every"])
    if between is not None and every == 1:
        env.close()
        raise ValueError("a forecaster between runs needs forecast_every > 1 in env_kwargs")
    steps = env.max_steps + 1  # the reset obs and every step's, the truncation step's included
    due = -(-steps // every)  # steps 0, K, 2K, ...: the forecaster's
    wanted = [(memo, due)] + ([(between, steps - due)] if between is not None else [])  # (memo, answers per crowd)
    skipped = None
    if env.config["robot_visible"] or env.config["miss_mode"] == "occlusion":
        skipped = "the maps depend on the robot"
    for m, n in wanted:
        per_answer = m.t_pred * env.grid.size_px**2 * 4  # bytes of one float32 forecast
        fits = max(0, (m.max_bytes - m.bytes) // per_answer)
        if skipped is None and fits < len(seeds) * n:
            skipped = (f"the memo of {m.name!r} holds {fits} more answers, the pool needs {len(seeds) * n} "
                       "(raise --forecast-memo-gb)")
    if skipped:
        env.close()
        return {"samples": 0, "seconds": 0.0, "skipped": skipped}
    it: Any = seeds
    if progress:
        from tqdm import tqdm

        it = tqdm(seeds, desc="forecasting the crowd pool", unit="crowd", file=sys.stderr)
    lanes = [(m, [], []) for m, _ in wanted]  # per memo: its past-map stacks and, if it reads them, their detections

    def record(obs: dict[str, np.ndarray]) -> None:
        lane = 0 if env.steps % every == 0 else 1  # the forecaster's step, or one between its runs
        if lane < len(lanes):
            m, stacks, points = lanes[lane]
            stacks.append(obs["density"])
            if m.needs_points:
                points.append(env.detections_px())

    def forecast(m: MemoForecaster, stacks: list, points: list, n: int) -> int:
        run_forecast(m, np.stack(stacks[:n]), points[:n] if m.needs_points else None)
        del stacks[:n], points[:n]
        return n

    samples = 0
    still = np.zeros(2, dtype=np.float32)
    for seed in it:
        record(env.reset(seed=int(seed))[0])
        for _ in range(env.max_steps):  # the truncation step's obs too: PPO bootstraps from it
            record(env.step(still)[0])
        for m, stacks, points in lanes:
            while len(stacks) >= batch:
                samples += forecast(m, stacks, points, batch)
    for m, stacks, points in lanes:
        if stacks:
            samples += forecast(m, stacks, points, len(stacks))
    env.close()
    return {"samples": samples, "seconds": time.perf_counter() - t0, "skipped": None}
