"""Scenarios: where pedestrians start, where they go, what happens when they arrive.

One registry (:data:`SCENARIOS`) lists every scenario; the env, the tests and the benchmarks read it,
so a new scenario is one class and one registry line. Coordinates are metres in the 16 m arena
centred on the origin; the arena's outer walls are added by the simulation, a scenario only lists
its interior walls.
"""

from __future__ import annotations

import numpy as np

ARENA_HALF_M = 8.0
PED_RADIUS_M = 0.3
GOAL_TOLERANCE_M = 0.5
PREFERRED_SPEED_MPS = (1.2, 0.2)  # mean, std; clipped to [0.6, 1.8]


def preferred_speeds(rng: np.random.Generator, n: int) -> np.ndarray:
    mean, std = PREFERRED_SPEED_MPS
    return np.clip(rng.normal(mean, std, n), 0.6, 1.8)


def _free(p: np.ndarray, others: np.ndarray, min_dist_m: float) -> bool:
    return others.shape[0] == 0 or bool(np.min(np.hypot(*(others - p).T)) >= min_dist_m)


class Scenario:
    """Base: subclasses set ``name``, ``default_num_pedestrians`` and the spawn rules."""

    name: str = ""
    default_num_pedestrians: int = 20
    summary: str = ""
    is_replay = False

    def walls(self) -> np.ndarray:
        """Interior wall segments ``(M, 4)``: x1, y1, x2, y2 in metres."""
        return np.zeros((0, 4))

    def robot_start_goal(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def sample_start_goal(self, rng: np.random.Generator, i: int) -> tuple[np.ndarray, np.ndarray]:
        """A fresh (start, goal) for pedestrian ``i`` at episode start."""
        raise NotImplementedError

    def respawn(self, rng: np.random.Generator, i: int, pos: np.ndarray, goal: np.ndarray
                ) -> tuple[np.ndarray | None, np.ndarray]:
        """Pedestrian ``i`` reached ``goal``: return (new position or None to stay, new goal)."""
        start, new_goal = self.sample_start_goal(rng, i)
        return start, new_goal

    def reached(self, pos: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return np.hypot(*(pos - goal).T) < GOAL_TOLERANCE_M

    def spawn(self, rng: np.random.Generator, n: int, avoid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Initial positions and goals for ``n`` pedestrians, not overlapping each other or ``avoid``."""
        pos = np.zeros((n, 2))
        goal = np.zeros((n, 2))
        placed = avoid.reshape(-1, 2)
        for i in range(n):
            for attempt in range(200):
                s, g = self.initial_state(rng, i)
                if _free(s, placed, 2 * PED_RADIUS_M + 0.2):
                    break
            pos[i], goal[i] = s, g
            placed = np.vstack([placed, s[None]])
        return pos, goal

    def initial_state(self, rng: np.random.Generator, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Where pedestrian ``i`` is at episode start (flows start mid-way, not at the entry)."""
        return self.sample_start_goal(rng, i)


class CircleCrossing(Scenario):
    """CrowdNav's circle crossing: humans on a 4 m circle head for the antipode and walk back."""

    name = "circle_crossing"
    default_num_pedestrians = 10
    summary = "humans on a 4 m circle cross to the antipode (CrowdNav)"
    circle_radius_m = 4.0

    def robot_start_goal(self, rng):
        return np.array([0.0, -self.circle_radius_m]), np.array([0.0, self.circle_radius_m])

    def sample_start_goal(self, rng, i):
        angle = rng.uniform(0, 2 * np.pi)
        noise = rng.uniform(-0.5, 0.5, 2) * 1.0
        start = self.circle_radius_m * np.array([np.cos(angle), np.sin(angle)]) + noise
        return start, -start

    def respawn(self, rng, i, pos, goal):
        return None, -goal


class SquareCrossing(Scenario):
    """CrowdNav's square crossing: start on one side of a 10 m square, goal on the other."""

    name = "square_crossing"
    default_num_pedestrians = 10
    summary = "humans cross a 10 m square from one side to the other (CrowdNav)"
    width_m = 10.0

    def robot_start_goal(self, rng):
        return np.array([0.0, -4.0]), np.array([0.0, 4.0])

    def _side_point(self, rng, sign):
        return np.array([sign * rng.uniform(0, 0.5) * self.width_m, (rng.uniform() - 0.5) * self.width_m])

    def sample_start_goal(self, rng, i):
        sign = 1.0 if rng.uniform() > 0.5 else -1.0
        return self._side_point(rng, sign), self._side_point(rng, -sign)

    def respawn(self, rng, i, pos, goal):
        sign = -1.0 if goal[0] > 0 else 1.0
        return None, self._side_point(rng, sign)


class _Flows(Scenario):
    """Pedestrians enter along an edge, walk to the far side, and re-enter: a steady flow."""

    # each flow: (axis of travel 0=x/1=y, direction +1/-1, lateral range (lo, hi) in m)
    flows: tuple[tuple[int, int, tuple[float, float]], ...] = ()
    entry_m = ARENA_HALF_M - 0.5

    def _flow_of(self, i: int):
        return self.flows[i % len(self.flows)]

    def _point(self, axis, along, lateral):
        p = np.zeros(2)
        p[axis] = along
        p[1 - axis] = lateral
        return p

    def sample_start_goal(self, rng, i):
        axis, direction, (lo, hi) = self._flow_of(i)
        start = self._point(axis, -direction * self.entry_m, rng.uniform(lo, hi))
        goal = self._point(axis, direction * self.entry_m, rng.uniform(lo, hi))
        return start, goal

    def initial_state(self, rng, i):
        start, goal = self.sample_start_goal(rng, i)
        frac = rng.uniform(0.0, 0.9)
        return start + frac * (goal - start), goal


class Crossing(_Flows):
    """The default: two perpendicular flows (eastward and northward) with continuous respawn."""

    name = "crossing"
    default_num_pedestrians = 20
    summary = "two perpendicular flows with continuous respawn (default)"
    flows = ((0, 1, (-5.0, 5.0)), (1, 1, (-5.0, 5.0)))

    def robot_start_goal(self, rng):
        jitter = rng.uniform(-0.5, 0.5, 4)
        return np.array([6.5, -6.5]) + jitter[:2], np.array([-6.5, 6.5]) + jitter[2:]


class Corridor(_Flows):
    """Bidirectional flow in a 5 m wide corridor; the robot walks its length."""

    name = "corridor"
    default_num_pedestrians = 20
    summary = "bidirectional flow between walls 5 m apart"
    half_width_m = 2.5
    flows = ((0, 1, (-2.0, 2.0)), (0, -1, (-2.0, 2.0)))

    def walls(self):
        h, a = self.half_width_m, ARENA_HALF_M
        return np.array([[-a, h, a, h], [-a, -h, a, -h]])

    def robot_start_goal(self, rng):
        return np.array([-6.5, rng.uniform(-1, 1)]), np.array([6.5, rng.uniform(-1, 1)])


class Bottleneck(Scenario):
    """A wall across the arena with a 2 m doorway; a flow passes through it left to right."""

    name = "bottleneck"
    default_num_pedestrians = 20
    summary = "a flow squeezes through a 2 m doorway"
    door_half_m = 1.0

    def walls(self):
        a, h = ARENA_HALF_M, self.door_half_m
        return np.array([[0.0, -a, 0.0, -h], [0.0, h, 0.0, a]])

    def robot_start_goal(self, rng):
        return np.array([-6.5, -3.0 + rng.uniform(-1, 1)]), np.array([6.5, 3.0 + rng.uniform(-1, 1)])

    def _door(self, rng):
        return np.array([0.8, rng.uniform(-0.4, 0.4) * self.door_half_m])

    def sample_start_goal(self, rng, i):
        return np.array([-7.5, rng.uniform(-6, 6)]), self._door(rng)

    def initial_state(self, rng, i):
        if rng.uniform() < 0.3:  # already through the door
            return np.array([rng.uniform(1.0, 6.5), rng.uniform(-6, 6)]), np.array([7.5, rng.uniform(-6, 6)])
        return np.array([rng.uniform(-7.5, -1.5), rng.uniform(-6, 6)]), self._door(rng)

    def reached(self, pos, goal):
        through_door = (goal[:, 0] < 1.0) & (pos[:, 0] > 0.4)
        return through_door | super().reached(pos, goal)

    def respawn(self, rng, i, pos, goal):
        if goal[0] < 1.0:  # passed the doorway waypoint: head for the far side
            return None, np.array([7.5, rng.uniform(-6, 6)])
        return self.sample_start_goal(rng, i)


class Plaza(Scenario):
    """An open square where everyone walks to random goals, then picks a new one."""

    name = "plaza"
    default_num_pedestrians = 20
    summary = "random goals in an open square"

    def _point(self, rng):
        return rng.uniform(-7.0, 7.0, 2)

    def robot_start_goal(self, rng):
        side = rng.integers(4)
        a = rng.uniform(-5, 5)
        starts = [(-7, a), (7, -a), (a, -7), (-a, 7)]
        s = np.array(starts[side], dtype=float)
        return s, -s

    def sample_start_goal(self, rng, i):
        return self._point(rng), self._point(rng)

    def respawn(self, rng, i, pos, goal):
        return None, self._point(rng)


class EthUcyReplay(Scenario):
    """Pedestrians replay recorded ETH-UCY trajectories (metres) as kinematic bodies."""

    name = "eth_ucy"
    default_num_pedestrians = 0  # set by the recording
    summary = "recorded ETH-UCY pedestrians replayed (kinematic)"
    is_replay = True

    def robot_start_goal(self, rng):
        a = rng.uniform(-4, 4)
        if rng.uniform() < 0.5:
            return np.array([-6.5, a]), np.array([6.5, -a])
        return np.array([a, -6.5]), np.array([-a, 6.5])


SCENARIOS: dict[str, type[Scenario]] = {
    cls.name: cls for cls in (Crossing, CircleCrossing, SquareCrossing, Corridor, Bottleneck, Plaza, EthUcyReplay)
}
DEFAULT_SCENARIO = "crossing"


def make_scenario(name: str) -> Scenario:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; valid choices: {sorted(SCENARIOS)}")
    return SCENARIOS[name]()
