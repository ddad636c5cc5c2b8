"""CrowdNav-v0: a robot crosses a simulated crowd that it sees only as density maps."""

from __future__ import annotations

from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .density import WorldGrid
from .forecasters import (MAX_DENSITY, T_OBS, T_PRED, check_forecast_every, is_oracle, resolve_forecaster,
                          run_forecast, shift_forecast, uses_points)
from .perception import DetectionConfig, DetectionModel
from .replay import REPLAY_SCENES, ReplayCrowd
from .scenarios import ARENA_HALF_M, make_scenario
from .simulation import FRAME_S, SUBSTEP_S, SUBSTEPS_PER_FRAME, CrowdSimulation
from .social_force import robot_gaps, robot_path_kernel

ROBOT_OBS_FIELDS = ("goal_dx_m", "goal_dy_m", "vel_x_mps", "vel_y_mps", "pos_x_m", "pos_y_m",
                    "heading_cos", "heading_sin")
PERCEPTION_KEYS = ("miss_rate", "miss_mode", "position_noise", "false_positive_rate")


def default_config() -> dict[str, Any]:
    """Every keyword argument of :class:`CrowdNavEnv` with its default (units in the comments)."""
    return {
        "scenario": "crossing",  # one of crowdnav_env.SCENARIOS
        "num_pedestrians": None,  # None: the scenario's default
        "miss_rate": 0.0,  # probability a pedestrian is missed per frame, [0, 1]
        "miss_mode": "iid",  # iid | track | occlusion
        "position_noise": 0.0,  # detection noise std, m
        "false_positive_rate": 0.0,  # mean spurious detections per frame
        "robot_visible": False,  # pedestrians see (and are pushed by) the robot
        "forecaster": None,  # None | name | object with the Forecaster protocol
        "forecast_every": 1,  # env steps between forecaster runs; in between the last forecast, moved on
        "forecast_between": None,  # None | a cheaper forecaster run at the steps between (cell-wise max with it)
        "render_mode": None,  # None | "rgb_array"
        "kinematics": "holonomic",  # holonomic | unicycle
        "replay_scene": "zara1",  # eth_ucy scenario: which recording
        "robot_radius_m": 0.3,
        "v_max_mps": 1.0,
        "omega_max_radps": np.pi / 2,  # unicycle only
        "time_limit_s": 30.0,
        "success_reward": 1.0,
        "collision_penalty": -0.25,
        "discomfort_dist_m": 0.2,
        "discomfort_penalty_factor": 0.5,
        "progress_reward_per_m": 0.1,  # potential-based shaping: reward per metre closer to the goal
    }


class CrowdNavEnv(gym.Env):
    """
    ## Description
    A robot (radius 0.3 m, up to 1 m/s) must reach its goal across a crowd of pedestrians simulated
    with pymunk and a social-force model. It never sees the pedestrians themselves: it sees crowd
    density maps (80 x 80 px over the 16 m arena, 0.2 m/px) rasterised from imperfect detections,
    and optionally forecasts of the next 12 maps. By default the robot is invisible to pedestrians
    (CrowdNav's protocol), so it alone must avoid collisions.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``. Holonomic (default): the robot's velocity ``(vx, vy) * v_max``,
    its norm capped at ``v_max``. Unicycle: ``(linear, angular)`` scaled by ``v_max`` and
    ``omega_max_radps``. NaN or infinite actions raise ``ValueError``.

    ## Observation Space
    ``Dict``:
    * ``"robot"``: float32 ``(8,)`` = goal offset x, y (m), velocity x, y (m/s), position x, y (m),
      heading cos, sin (world frame, x right, y up);
    * ``"density"``: float32 ``(8, 80, 80)``, observed density maps, oldest first, one per 0.4 s;
    * ``"forecast"``: float32 ``(12, 80, 80)``, only when ``forecaster`` is set. With
      ``forecast_every=k`` > 1 the forecaster runs at steps 0, k, 2k, ... of the episode; at the
      steps between, the last forecast is moved on by the steps since (frame j shows the frame
      j + age of that answer, the last one repeated), as a robot whose forecaster runs at a lower
      rate than its control loop would use it. With ``forecast_between`` set as well, those steps
      show the cell-wise larger of that moved-on forecast and the cheaper forecaster's fresh one,
      so the newest detections are not lost between runs.

    ## Rewards
    +1 on success, -0.25 on collision, ``(gap - 0.2) * 0.5 * 0.4`` when the robot's gap to the
    nearest pedestrian is under 0.2 m, plus potential-based progress shaping of 0.1 per metre gained
    towards the goal.

    ## Episode End
    Terminated on success (within one robot radius of the goal) or collision (robot-pedestrian
    contact, checked at every 0.05 s substep); truncated at 30 s (75 steps).

    ## Arguments
    See :func:`default_config`. ``reset(options=...)`` also accepts the perception knobs
    (``miss_rate``, ``miss_mode``, ``position_noise``, ``false_positive_rate``) for the episode.

    ## Version History
    * v0: initial release; ``forecast_every`` and ``forecast_between`` added 24 Dec 2026 (defaults 1
      and None: every step, as before).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1.0 / FRAME_S}

    def __init__(self, **kwargs: Any):
        cfg = default_config()
        unknown = sorted(set(kwargs) - set(cfg))
        if unknown:
            raise ValueError(f"unknown keyword argument(s) {unknown}; valid: {sorted(cfg)}")
        cfg.update(kwargs)
        self.config = cfg
        self.scenario = make_scenario(cfg["scenario"])
        if cfg["render_mode"] not in (None, "rgb_array"):
            raise ValueError(f"render_mode={cfg['render_mode']!r}; valid choices: [None, 'rgb_array']")
        if cfg["kinematics"] not in ("holonomic", "unicycle"):
            raise ValueError(f"kinematics={cfg['kinematics']!r}; valid choices: ['holonomic', 'unicycle']")
        if cfg["replay_scene"] not in REPLAY_SCENES:
            raise ValueError(f"replay_scene={cfg['replay_scene']!r}; valid choices: {list(REPLAY_SCENES)}")
        n = cfg["num_pedestrians"]
        if self.scenario.is_replay:
            if n is not None:
                raise ValueError("num_pedestrians must be None for scenario 'eth_ucy' (the recording sets it)")
        elif n is None:
            n = self.scenario.default_num_pedestrians
        elif isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= n <= 500:
            raise ValueError(f"num_pedestrians={n!r} is out of range; valid: an integer in [0, 500] or None")
        self.num_pedestrians = n
        for key in ("robot_radius_m", "v_max_mps", "omega_max_radps", "time_limit_s"):
            v = cfg[key]
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not np.isfinite(v) or v <= 0:
                raise ValueError(f"{key}={v!r} is out of range; valid: a finite number > 0")
        for key in ("success_reward", "collision_penalty", "discomfort_dist_m", "discomfort_penalty_factor",
                    "progress_reward_per_m"):
            v = cfg[key]
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not np.isfinite(v):
                raise ValueError(f"{key}={v!r} is out of range; valid: a finite number")
        if not isinstance(cfg["robot_visible"], (bool, np.bool_)):
            raise ValueError(f"robot_visible={cfg['robot_visible']!r}; valid choices: [True, False]")
        self.detection_config = self._detection_config(cfg)
        self.forecaster = resolve_forecaster(cfg["forecaster"])
        k = check_forecast_every(cfg["forecast_every"])
        self.between_forecaster = resolve_forecaster(cfg["forecast_between"])
        if self.between_forecaster is not None and (self.forecaster is None or k == 1 or is_oracle(self.between_forecaster)):
            raise ValueError(f"forecast_between={cfg['forecast_between']!r} needs a forecaster and forecast_every > 1, "
                             "and cannot be the oracle")
        self.render_mode = cfg["render_mode"]
        self.grid = WorldGrid()
        self.max_steps = int(round(cfg["time_limit_s"] / FRAME_S))

        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        m = self.grid.size_px
        obs_spaces = {
            "robot": spaces.Box(-25.0, 25.0, (len(ROBOT_OBS_FIELDS),), dtype=np.float32),
            "density": spaces.Box(0.0, MAX_DENSITY, (T_OBS, m, m), dtype=np.float32),
        }
        if self.forecaster is not None:
            obs_spaces["forecast"] = spaces.Box(0.0, MAX_DENSITY, (T_PRED, m, m), dtype=np.float32)
        self.observation_space = spaces.Dict(obs_spaces)
        self._crowd = None

    @staticmethod
    def _detection_config(values: dict[str, Any]) -> DetectionConfig:
        return DetectionConfig(**{k: values[k] for k in PERCEPTION_KEYS}).validate()

    # --- Gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(PERCEPTION_KEYS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid: {list(PERCEPTION_KEYS)}")
        # the knobs hold for this episode only: a reset without options goes back to the config
        self.detection_config = self._detection_config({**self.config, **options})
        crowd_seed, detect_seed = self.np_random.integers(0, 2**63 - 1, size=2)
        crowd_rng = np.random.default_rng(crowd_seed)
        self.robot_start, self.robot_goal = self.scenario.robot_start_goal(crowd_rng)
        self.robot_pos = np.array(self.robot_start, dtype=np.float64)
        self.robot_vel = np.zeros(2)
        goal_dir = self.robot_goal - self.robot_pos
        self.robot_heading = float(np.arctan2(goal_dir[1], goal_dir[0]))
        rr = self.config["robot_radius_m"]
        if self.scenario.is_replay:
            self._crowd = ReplayCrowd(self.config["replay_scene"], crowd_rng,
                                      min_frames=T_OBS + self.max_steps + T_PRED)
        else:
            self._crowd = CrowdSimulation(self.scenario, self.num_pedestrians, crowd_rng, self.robot_start,
                                          self.robot_goal, rr, bool(self.config["robot_visible"]))
        self._walls = self._crowd.walls
        self._ahead: deque = deque()  # crowd frames simulated ahead of the robot (invisible robot)
        self._ahead_maps: deque = deque()  # their true maps, rasterised once when first asked for
        self.detector = DetectionModel(self.detection_config, np.random.default_rng(detect_seed), ARENA_HALF_M)
        self.detector.reset(self._crowd.n)
        self._obs_maps: deque = deque(maxlen=T_OBS)
        self._detected: deque = deque(maxlen=T_OBS)
        self._record_frame(self._crowd.pos.copy(), self._crowd.active.copy())
        still = np.repeat(self.robot_pos[None], SUBSTEPS_PER_FRAME + 1, axis=0)
        for _ in range(T_OBS - 1):  # warm up: the first observation holds 8 real past maps
            _, pos, active = self._next_crowd_frame(still)
            self._record_frame(pos, active)
        self.steps = 0
        self.min_gap_m = np.inf
        self._last_gap_m = np.inf
        self._goal_dist_m = float(np.hypot(*(self.robot_goal - self.robot_pos)))
        self.robot_trail = [self.robot_pos.copy()]
        self._last_forecast = None
        self._fresh_forecast = None  # the forecaster's last answer (forecast_every > 1 moves it on)
        self._outcome = {"is_success": False, "collision": False, "timeout": False}
        return self._observation(), self._info()

    def step(self, action):
        if self._crowd is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,); got {np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains NaN or infinite values: {a}")
        a = np.clip(a, -1.0, 1.0)
        robot_path = self._simulate_robot(a)
        ped_path, pos, active = self._next_crowd_frame(robot_path)
        self._record_frame(pos, active)
        self.steps += 1
        gap = robot_gaps(robot_path[1:], ped_path, np.ones(ped_path.shape[1], dtype=np.bool_),  # parked: far away
                         self.config["robot_radius_m"], self._crowd.ped_radius_m)
        self._last_gap_m = float(gap)
        self.min_gap_m = min(self.min_gap_m, self._last_gap_m)
        goal_dists = np.hypot(*(robot_path[1:] - self.robot_goal).T)
        collision = gap < 0.0
        success = (not collision) and bool(goal_dists.min() < self.config["robot_radius_m"])
        timeout = (not collision and not success) and self.steps >= self.max_steps
        reward = self._reward(collision, success, float(goal_dists[-1]))
        self._goal_dist_m = float(goal_dists[-1])
        self._outcome = {"is_success": success, "collision": bool(collision), "timeout": timeout}
        return self._observation(), reward, bool(collision or success), timeout, self._info()

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .rendering import render_frame

        return render_frame(self)

    # --- internals -------------------------------------------------------------------------------
    def _simulate_robot(self, a: np.ndarray) -> np.ndarray:
        """Robot centre at the start and at every substep end, ``(S + 1, 2)``; walls stop it."""
        cfg = self.config
        path = np.empty((SUBSTEPS_PER_FRAME + 1, 2))
        self.robot_heading = robot_path_kernel(
            self.robot_pos, self.robot_heading, a, cfg["kinematics"] == "unicycle", cfg["v_max_mps"],
            cfg["omega_max_radps"], cfg["robot_radius_m"], self._walls, SUBSTEPS_PER_FRAME, SUBSTEP_S, path)
        p = path[-1].copy()
        self.robot_vel = (path[-1] - path[0]) / FRAME_S
        self.robot_pos = p
        self.robot_trail.append(p.copy())
        return path

    def _next_crowd_frame(self, robot_path: np.ndarray):
        if self._ahead:
            if self._ahead_maps:
                self._ahead_maps.popleft()
            return self._ahead.popleft()
        ped_path = self._crowd.step_frame(robot_path)
        return ped_path, self._crowd.pos.copy(), self._crowd.active.copy()

    def _record_frame(self, pos: np.ndarray, active: np.ndarray) -> None:
        det = self.detector.detect(pos, active, self.robot_pos)
        self._obs_maps.append(self.grid.rasterize(det.positions_m))
        self._detected.append((pos, active, det))

    def _reward(self, collision: bool, success: bool, goal_dist_m: float) -> float:
        cfg = self.config
        if collision:
            return float(cfg["collision_penalty"])
        if success:
            return float(cfg["success_reward"])
        reward = cfg["progress_reward_per_m"] * (self._goal_dist_m - goal_dist_m)
        if self._last_gap_m < cfg["discomfort_dist_m"]:
            reward += (self._last_gap_m - cfg["discomfort_dist_m"]) * cfg["discomfort_penalty_factor"] * FRAME_S
        return float(reward)

    def _observation(self) -> dict[str, np.ndarray]:
        g = self.robot_goal - self.robot_pos
        robot = np.array([g[0], g[1], self.robot_vel[0], self.robot_vel[1], self.robot_pos[0], self.robot_pos[1],
                          np.cos(self.robot_heading), np.sin(self.robot_heading)], dtype=np.float32)
        obs = {"robot": robot, "density": np.stack(self._obs_maps)}
        if self.forecaster is not None:
            age = self.steps % self.config["forecast_every"]
            if age:
                fresh = None
                if self.between_forecaster is not None:
                    points = [self.detections_px()] if uses_points(self.between_forecaster) else None
                    fresh = run_forecast(self.between_forecaster, obs["density"][None], points)[0]
                forecast = shift_forecast(self._fresh_forecast, age, fresh)
            elif is_oracle(self.forecaster):
                forecast = self.true_future(T_PRED)
            else:
                points = [self.detections_px()] if uses_points(self.forecaster) else None
                forecast = run_forecast(self.forecaster, obs["density"][None], points)[0]
            if not age:
                self._fresh_forecast = forecast
            self._last_forecast = forecast
            obs["forecast"] = forecast
        return obs

    def _info(self) -> dict[str, Any]:
        pos, active, det = self._detected[-1]
        inside = active & (np.abs(pos) < ARENA_HALF_M).all(axis=1)
        return {
            **self._outcome,
            "min_distance": float(self._last_gap_m),
            "num_pedestrians": int(inside.sum()),
            "num_detected": int((det.detected & inside).sum()),
        }

    def _observed(self) -> deque:
        """The 8 observed frames (true positions, who is present, detections), oldest first."""
        if not hasattr(self, "_detected"):
            raise RuntimeError("call reset() before reading the observed frames")
        return self._detected

    def detections(self) -> list[np.ndarray]:
        """What the detector reported in the 8 observed frames: positions ``(M_t, 2)`` in metres.

        The maps in ``obs["density"]`` are rasterised from exactly these; trajectory-based
        forecasters (``constant_velocity``) and planners can use them instead of the maps.
        """
        return [det.positions_m.copy() for _, _, det in self._observed()]

    def detections_px(self) -> list[np.ndarray]:
        """:meth:`detections` in map pixels ``(u, v)``, the coordinates of the density maps."""
        return [self.grid.world_to_px(det.positions_m) for _, _, det in self._observed()]

    # --- ground truth, for oracles and benchmarks ------------------------------------------------
    def true_density(self) -> np.ndarray:
        """Maps of all pedestrians (what a perfect detector would see) for the 8 observed frames."""
        return np.stack([self.grid.rasterize(pos[active]) for pos, active, _ in self._observed()])

    def detection_ids(self) -> list[np.ndarray]:
        """Which pedestrian each detection of :meth:`detections` is, per observed frame: int arrays
        ``(M_t,)`` in the same order, -1 for a false positive.

        Why: a tracker given these has perfect data association, so comparing it with one that links
        detections itself separates the cost of linking from the cost of the detections themselves
        (``benchmarks/experiments/tracking_ceiling.py``). Ground truth: no agent may read it.
        """
        return [np.concatenate([np.flatnonzero(det.detected), np.full(det.num_false_positives, -1)])
                for _, _, det in self._observed()]

    def true_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Every pedestrian now, detected or not: positions ``(N, 2)`` in metres, indexed as
        :meth:`detection_ids`, and whether each one is in the scene ``(N,)``. Ground truth, so that a
        benchmark can measure what knowing where the missed people are would be worth to a planner."""
        pos, active, _ = self._observed()[-1]
        return pos.copy(), active.copy()

    def true_future_positions(self, n: int) -> list[np.ndarray]:
        """True positions ``(N_t, 2)`` of the next ``n`` frames.

        With the robot invisible, the crowd does not depend on the robot, so the frames are simulated
        ahead once and replayed by later steps: exact and free. With a visible robot, a copy of the
        world is advanced assuming the robot keeps its current velocity.
        """
        if self._crowd is None:
            raise RuntimeError("call reset() before true_future()")
        if self.config["robot_visible"] and not self.scenario.is_replay:
            sim = self._crowd.clone()
            out, p = [], self.robot_pos.copy()
            for _ in range(n):
                path = p + np.arange(SUBSTEPS_PER_FRAME + 1)[:, None] * self.robot_vel * SUBSTEP_S
                p = path[-1]
                sim.step_frame(path)
                out.append(sim.pos[sim.active].copy())
            return out
        while len(self._ahead) < n:
            ped_path = self._crowd.step_frame(None)
            self._ahead.append((ped_path, self._crowd.pos.copy(), self._crowd.active.copy()))
        return [pos[active] for _, pos, active in list(self._ahead)[:n]]

    def true_future(self, n: int = T_PRED) -> np.ndarray:
        """The next ``n`` true density maps, ``(n, 80, 80)`` float32."""
        positions = self.true_future_positions(n)
        if self.config["robot_visible"] and not self.scenario.is_replay:
            maps = [self.grid.rasterize(p) for p in positions]
        else:  # frames replayed later: rasterise each once, however often it is asked for
            while len(self._ahead_maps) < n:
                self._ahead_maps.append(self.grid.rasterize(positions[len(self._ahead_maps)]))
            maps = list(self._ahead_maps)[:n]
        return np.stack(maps).reshape(n, self.grid.size_px, self.grid.size_px)
