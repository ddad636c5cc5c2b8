"""The crowd: pedestrians as pymunk circles driven by the social force, advanced frame by frame.

A *frame* is one env step (0.4 s) made of ``substeps`` physics substeps (0.05 s each). At every
substep the behaviour model (compiled social force) updates every pedestrian's velocity from the
positions read in bulk with ``pymunk.batch``, the velocities are written back in bulk, and pymunk
integrates and resolves contacts. Positions at every substep are returned so the robot's collision
check does not tunnel through anybody.

The crowd never reads the robot unless ``robot_visible``: then the robot is a kinematic body that
pushes pedestrians and repels them through the social force.
"""

from __future__ import annotations

import copy

import numpy as np
import pymunk
import pymunk.batch as pb

from .scenarios import ARENA_HALF_M, PED_RADIUS_M, Scenario, preferred_speeds
from .social_force import substep_velocities

SUBSTEP_S = 0.05
SUBSTEPS_PER_FRAME = 8
FRAME_S = SUBSTEP_S * SUBSTEPS_PER_FRAME
_PARK_M = 1000.0  # where inactive pedestrians wait, far outside the arena


def arena_walls() -> np.ndarray:
    a = ARENA_HALF_M
    return np.array([[-a, -a, a, -a], [a, -a, a, a], [a, a, -a, a], [-a, a, -a, -a]], dtype=float)


class CrowdSimulation:
    """Social-force pedestrians in a pymunk space.

    Args:
        scenario: spawn and goal rules.
        num_pedestrians: crowd size.
        rng: the generator every draw comes from (the env passes one derived from ``np_random``).
        robot_start: robot position at reset; nobody spawns on top of it.
        robot_radius_m: robot radius (used only when the robot is visible).
        robot_visible: whether pedestrians see and are pushed by the robot.
    """

    def __init__(self, scenario: Scenario, num_pedestrians: int, rng: np.random.Generator,
                 robot_start: np.ndarray, robot_goal: np.ndarray, robot_radius_m: float = 0.3,
                 robot_visible: bool = False, substeps: int = SUBSTEPS_PER_FRAME,
                 substep_s: float = SUBSTEP_S):
        self.scenario = scenario
        self.n = int(num_pedestrians)
        self.rng = rng
        self.substeps = substeps
        self.substep_s = substep_s
        self.robot_visible = robot_visible
        self.robot_radius_m = robot_radius_m
        self.ped_radius_m = PED_RADIUS_M
        self.walls = np.vstack([arena_walls(), scenario.walls()]).astype(np.float64)
        avoid = np.vstack([robot_start, robot_goal]).reshape(-1, 2)
        self.pos, self.goal = scenario.spawn(rng, self.n, avoid)
        self.v_pref = preferred_speeds(rng, self.n)
        self.vel = np.zeros((self.n, 2))
        self.active = np.ones(self.n, dtype=bool)
        self._robot = np.array([robot_start[0], robot_start[1], robot_radius_m if robot_visible else -1.0])
        self._build_space(robot_start)
        self._new_vel = np.zeros((self.n, 2))

    def clone(self) -> "CrowdSimulation":
        """An independent copy (own space and generator) to simulate ahead without touching this one."""
        other = object.__new__(CrowdSimulation)
        for k in ("scenario", "n", "substeps", "substep_s", "robot_visible", "robot_radius_m",
                  "ped_radius_m", "walls", "v_pref"):
            setattr(other, k, getattr(self, k))
        other.rng = copy.deepcopy(self.rng)
        for k in ("pos", "goal", "vel", "active", "_robot", "_new_vel"):
            setattr(other, k, getattr(self, k).copy())
        other._build_space(self._robot[:2])
        for body, v in zip(other.bodies, other.vel):
            body.velocity = tuple(v)
        return other

    # --- pymunk plumbing -------------------------------------------------------------------------
    def _build_space(self, robot_start: np.ndarray) -> None:
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.iterations = 5
        space.collision_slop = 0.01  # m of tolerated overlap (pymunk default 0.1 is a third of a body)
        for x1, y1, x2, y2 in self.walls:
            seg = pymunk.Segment(space.static_body, (x1, y1), (x2, y2), 0.02)
            seg.elasticity = 0.0
            seg.friction = 0.0
            space.add(seg)
        self.bodies = []
        for i in range(self.n):
            body = pymunk.Body(mass=1.0, moment=float("inf"))
            body.position = tuple(self.pos[i])
            shape = pymunk.Circle(body, self.ped_radius_m)
            shape.elasticity = 0.0
            shape.friction = 0.0
            space.add(body, shape)
            self.bodies.append(body)
        self.robot_body = None
        if self.robot_visible:
            self.robot_body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            self.robot_body.position = tuple(robot_start)
            space.add(self.robot_body, pymunk.Circle(self.robot_body, self.robot_radius_m))
        self.space = space
        # bulk access: learn the native body order once
        ids = pb.Buffer()
        pb.get_space_bodies(space, pb.BodyFields.BODY_ID, ids)
        order = np.frombuffer(ids.int_buf(), dtype=np.int64)
        id_to_ped = {b.id: i for i, b in enumerate(self.bodies)}
        robot_id = self.robot_body.id if self.robot_body is not None else None
        self._native_ped = np.array([id_to_ped.get(int(b), -1) for b in order])
        self._native_is_robot = np.array([int(b) == robot_id for b in order])
        self._ped_rows = np.array([int(np.flatnonzero(self._native_ped == i)[0]) for i in range(self.n)],
                                  dtype=np.int64)  # ped index -> native row
        self._robot_row = int(np.flatnonzero(self._native_is_robot)[0]) if self.robot_body is not None else -1
        self._get_fields = pb.BodyFields.POSITION | pb.BodyFields.VELOCITY
        self._get_buf = pb.Buffer()
        self._set_vel = np.zeros((len(order), 2), dtype=np.float64)
        self._set_buf = pb.Buffer()
        self._set_buf.set_float_buf(self._set_vel.reshape(-1))

    def _state(self) -> np.ndarray:
        self._get_buf.clear()
        pb.get_space_bodies(self.space, self._get_fields, self._get_buf)
        return np.frombuffer(self._get_buf.float_buf(), dtype=np.float64).reshape(-1, 4)

    # --- stepping --------------------------------------------------------------------------------
    def step_frame(self, robot_path: np.ndarray | None = None) -> np.ndarray:
        """Advance one frame; return pedestrian centres at every substep end, ``(S, N, 2)``.

        ``robot_path`` ``(S + 1, 2)`` is the robot's position at the start and at every substep
        end; it matters only when the robot is visible.
        """
        out = np.empty((self.substeps, self.n, 2))
        if self.robot_body is not None and robot_path is not None:
            self.robot_body.position = tuple(robot_path[0])
        for s in range(self.substeps):
            if self.robot_body is not None and robot_path is not None:
                self._robot[0:2] = robot_path[s]
                self._set_vel[self._robot_row] = (robot_path[s + 1] - robot_path[s]) / self.substep_s
            substep_velocities(self._state(), self._ped_rows, self.goal, self.v_pref, self.active, self.walls,
                               self.ped_radius_m, self._robot, self.substep_s, self.pos, self.vel,
                               self._new_vel, self._set_vel)
            if s > 0:
                out[s - 1] = self.pos
            pb.set_space_bodies(self.space, pb.BodyFields.VELOCITY, self._set_buf)
            self.space.step(self.substep_s)
        state = self._state()
        self.pos[:] = state[self._ped_rows, 0:2]
        self.vel[:] = state[self._ped_rows, 2:4]
        out[-1] = self.pos  # where everyone was at the frame's end, before anybody respawns
        self._handle_arrivals()
        return out

    def _handle_arrivals(self) -> None:
        """Give arrived pedestrians a new goal or respawn them; re-enter parked ones when free."""
        arrived = self.scenario.reached(self.pos, self.goal) | ~self.active
        if not arrived.any():
            return
        for i in np.flatnonzero(arrived):
            if self.active[i]:
                new_pos, new_goal = self.scenario.respawn(self.rng, int(i), self.pos[i].copy(), self.goal[i].copy())
            else:  # parked after a blocked entry: try a fresh entry
                new_pos, new_goal = self.scenario.sample_start_goal(self.rng, int(i))
            if new_pos is not None:
                others = self.pos[self.active & (np.arange(self.n) != i)]
                if self._robot[2] > 0:
                    others = np.vstack([others, self._robot[None, 0:2]])
                free = others.shape[0] == 0 or np.min(np.hypot(*(others - new_pos).T)) > 2 * self.ped_radius_m + 0.1
                if not free:  # entry blocked: wait outside the arena, retry next frame
                    self.active[i] = False
                    new_pos = np.array([_PARK_M + 3.0 * i, _PARK_M])
                else:
                    self.active[i] = True
                self.pos[i] = new_pos
                self.vel[i] = 0.0
                self.bodies[i].position = tuple(new_pos)
                self.bodies[i].velocity = (0.0, 0.0)
            self.goal[i] = new_goal
