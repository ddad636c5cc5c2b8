"""Compiled kernels: the social-force behaviour model and the robot's geometry checks.

The behaviour model is Helbing's social force in its circular form, acting on unit-mass
pedestrians: a relaxation towards the preferred velocity, exponential repulsion from other
pedestrians (anisotropic: people react more to those ahead) and from walls. pymunk then integrates
the velocities and resolves the remaining contacts, so bodies never overlap however the forces
are tuned. Kernels are numba-compiled because at 8 substeps per env step the per-call overhead of
numpy dominates at the crowd sizes used here (DESIGN §10).

A kernel that another kernel calls is ``inline="always"``: numba then compiles it into each
caller, under the caller's flags (so the callers are ``fastmath`` too). Why: with ordinary calls,
a caller loaded from numba's cache ran its ``fastmath`` callee differently from a freshly compiled
one, so the same seed gave pedestrian positions 1 ulp apart depending on whether the cache was
warm and what the process had called before (a test runs both). Keep such callees in this file:
numba's cache notices edits to the caller's file only.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Default parameters (units in names). Values follow the common social-force calibrations
# (Helbing & Molnar 1995; Moussaid et al. 2009) in their acceleration form.
RELAXATION_TIME_S = 0.5
PED_REPULSION_MPS2 = 2.1
PED_REPULSION_RANGE_M = 0.3
WALL_REPULSION_MPS2 = 10.0
WALL_REPULSION_RANGE_M = 0.2
ANISOTROPY = 0.35  # weight of people behind (1 = isotropic)
INTERACTION_CUTOFF_M = 3.0
MAX_SPEED_FACTOR = 1.3  # speed cap as a multiple of the preferred speed


@njit(cache=True, fastmath=True, inline="always")
def _closest_on_segment(px, py, x1, y1, x2, y2):
    dx = x2 - x1
    dy = y2 - y1
    ll = dx * dx + dy * dy
    t = 0.0
    if ll > 0.0:
        t = ((px - x1) * dx + (py - y1) * dy) / ll
        t = min(1.0, max(0.0, t))
    return x1 + t * dx, y1 + t * dy


@njit(cache=True, fastmath=True, inline="always")
def social_force_velocities(
    pos: np.ndarray,  # (N, 2) m
    vel: np.ndarray,  # (N, 2) m/s
    goal: np.ndarray,  # (N, 2) m
    v_pref: np.ndarray,  # (N,) m/s
    active: np.ndarray,  # (N,) bool: only active pedestrians move and repel
    walls: np.ndarray,  # (M, 4) segments x1, y1, x2, y2 in m
    radius_m: float,
    robot: np.ndarray,  # (3,) x, y, radius; radius <= 0 means the robot is invisible
    dt_s: float,
    out_vel: np.ndarray,  # (N, 2) m/s, written
) -> None:
    """One behaviour update: new velocities after ``dt_s`` of social force."""
    n = pos.shape[0]
    cutoff2 = INTERACTION_CUTOFF_M * INTERACTION_CUTOFF_M
    for i in range(n):
        if not active[i]:
            out_vel[i, 0] = 0.0
            out_vel[i, 1] = 0.0
            continue
        px = pos[i, 0]
        py = pos[i, 1]
        vx = vel[i, 0]
        vy = vel[i, 1]
        gx = goal[i, 0] - px
        gy = goal[i, 1] - py
        gd = np.sqrt(gx * gx + gy * gy)
        ex = 0.0
        ey = 0.0
        if gd > 1e-9:
            ex = gx / gd
            ey = gy / gd
        # slow down when arriving, so nobody orbits their goal
        speed_des = v_pref[i] * min(1.0, gd / 0.5)
        ax = (speed_des * ex - vx) / RELAXATION_TIME_S
        ay = (speed_des * ey - vy) / RELAXATION_TIME_S
        speed = np.sqrt(vx * vx + vy * vy)
        hx = ex
        hy = ey
        if speed > 0.1:
            hx = vx / speed
            hy = vy / speed
        for j in range(n):
            if j == i or not active[j]:
                continue
            dx = px - pos[j, 0]
            dy = py - pos[j, 1]
            d2 = dx * dx + dy * dy
            if d2 > cutoff2 or d2 < 1e-12:
                continue
            d = np.sqrt(d2)
            nx = dx / d
            ny = dy / d
            mag = PED_REPULSION_MPS2 * np.exp((2.0 * radius_m - d) / PED_REPULSION_RANGE_M)
            cos_phi = -(nx * hx + ny * hy)  # j ahead of i -> cos_phi > 0
            w = ANISOTROPY + (1.0 - ANISOTROPY) * 0.5 * (1.0 + cos_phi)
            ax += w * mag * nx
            ay += w * mag * ny
        if robot[2] > 0.0:
            dx = px - robot[0]
            dy = py - robot[1]
            d = np.sqrt(dx * dx + dy * dy)
            if d > 1e-9 and d < INTERACTION_CUTOFF_M:
                mag = PED_REPULSION_MPS2 * np.exp((radius_m + robot[2] - d) / PED_REPULSION_RANGE_M)
                ax += mag * dx / d
                ay += mag * dy / d
        for k in range(walls.shape[0]):
            cx, cy = _closest_on_segment(px, py, walls[k, 0], walls[k, 1], walls[k, 2], walls[k, 3])
            dx = px - cx
            dy = py - cy
            d = np.sqrt(dx * dx + dy * dy)
            if d > 1e-9 and d < 2.0:
                mag = WALL_REPULSION_MPS2 * np.exp((radius_m - d) / WALL_REPULSION_RANGE_M)
                ax += mag * dx / d
                ay += mag * dy / d
        nvx = vx + ax * dt_s
        nvy = vy + ay * dt_s
        sp = np.sqrt(nvx * nvx + nvy * nvy)
        cap = MAX_SPEED_FACTOR * v_pref[i]
        if sp > cap:
            nvx *= cap / sp
            nvy *= cap / sp
        out_vel[i, 0] = nvx
        out_vel[i, 1] = nvy


@njit(cache=True, fastmath=True)
def rollout_positions(
    pos: np.ndarray,  # (N, 2) m, now
    vel: np.ndarray,  # (N, 2) m/s, now
    goal: np.ndarray,  # (N, 2) m
    v_pref: np.ndarray,  # (N,) m/s
    walls: np.ndarray,  # (M, 4) segments, m
    radius_m: float,
    dt_s: float,
    substeps: int,  # behaviour updates per frame
    out: np.ndarray,  # (F, N, 2) m, written: positions at the end of each of the next F frames
) -> None:
    """The social force run forward from a tracked state, without pymunk's contact solver.

    For forecasting: the same behaviour update as the simulation, integrated like pymunk
    (velocity first, then position) and with everyone active and the robot invisible. Without
    contacts two people may overlap slightly where the simulation would push them apart."""
    n = pos.shape[0]
    p = pos.copy()
    v = vel.copy()
    nv = np.empty_like(v)
    active = np.ones(n, dtype=np.bool_)
    robot = np.array([0.0, 0.0, -1.0])
    for f in range(out.shape[0]):
        for _ in range(substeps):
            social_force_velocities(p, v, goal, v_pref, active, walls, radius_m, robot, dt_s, nv)
            for i in range(n):
                v[i, 0] = nv[i, 0]
                v[i, 1] = nv[i, 1]
                p[i, 0] += v[i, 0] * dt_s
                p[i, 1] += v[i, 1] * dt_s
        out[f] = p


@njit(cache=True, fastmath=True)
def robot_gaps(
    robot_path: np.ndarray,  # (S, 2) robot centre at each substep, m
    ped_path: np.ndarray,  # (S, N, 2) pedestrian centres at each substep, m
    active: np.ndarray,  # (N,) bool
    robot_radius_m: float,
    ped_radius_m: float,
) -> float:
    """Smallest surface-to-surface gap (m) between the robot and any pedestrian over the substeps.

    Negative means overlap, i.e. a collision. Returns +inf with no active pedestrian.
    """
    best = np.inf
    for s in range(robot_path.shape[0]):
        rx = robot_path[s, 0]
        ry = robot_path[s, 1]
        for j in range(ped_path.shape[1]):
            if not active[j]:
                continue
            dx = ped_path[s, j, 0] - rx
            dy = ped_path[s, j, 1] - ry
            g = np.sqrt(dx * dx + dy * dy) - robot_radius_m - ped_radius_m
            if g < best:
                best = g
    return best


@njit(cache=True, fastmath=True, inline="always")
def push_out_of_walls(pos: np.ndarray, radius_m: float, walls: np.ndarray) -> None:
    """Move a circle at ``pos`` (2,) out of any wall segment it penetrates (in place)."""
    for _ in range(2):
        for k in range(walls.shape[0]):
            cx, cy = _closest_on_segment(pos[0], pos[1], walls[k, 0], walls[k, 1], walls[k, 2], walls[k, 3])
            dx = pos[0] - cx
            dy = pos[1] - cy
            d = np.sqrt(dx * dx + dy * dy)
            if d < radius_m:
                if d < 1e-9:
                    # degenerate: push along the segment's normal
                    sx = walls[k, 2] - walls[k, 0]
                    sy = walls[k, 3] - walls[k, 1]
                    sl = np.sqrt(sx * sx + sy * sy) + 1e-12
                    dx = -sy / sl
                    dy = sx / sl
                    d = 1.0
                    pos[0] = cx + dx * radius_m
                    pos[1] = cy + dy * radius_m
                else:
                    pos[0] = cx + dx / d * radius_m
                    pos[1] = cy + dy / d * radius_m


@njit(cache=True, fastmath=True)
def substep_velocities(
    state: np.ndarray,  # (B, 4) x, y, vx, vy of every body in pymunk's native order
    rows: np.ndarray,  # (N,) native row of each pedestrian
    goal: np.ndarray,
    v_pref: np.ndarray,
    active: np.ndarray,
    walls: np.ndarray,
    radius_m: float,
    robot: np.ndarray,
    dt_s: float,
    pos: np.ndarray,  # (N, 2) written: current positions
    vel: np.ndarray,  # (N, 2) written: current velocities
    new_vel: np.ndarray,  # (N, 2) written: velocities for the next substep
    set_vel: np.ndarray,  # (B, 2) written: the same in native order, for pymunk.batch
) -> None:
    """Gather pedestrian state from pymunk's bulk buffer, update behaviour, scatter velocities."""
    for i in range(rows.shape[0]):
        r = rows[i]
        pos[i, 0] = state[r, 0]
        pos[i, 1] = state[r, 1]
        vel[i, 0] = state[r, 2]
        vel[i, 1] = state[r, 3]
    social_force_velocities(pos, vel, goal, v_pref, active, walls, radius_m, robot, dt_s, new_vel)
    for i in range(rows.shape[0]):
        r = rows[i]
        set_vel[r, 0] = new_vel[i, 0]
        set_vel[r, 1] = new_vel[i, 1]


@njit(cache=True, fastmath=True)
def rasterize_kernel(uv: np.ndarray, mass: np.ndarray, height: int, width: int, sigma_px: float,
                     out: np.ndarray) -> None:
    """Add one Gaussian of ``mass[n]`` (over the map) per point of ``uv`` ``(N, 2)`` to ``out``.

    Callers pass only points inside the map (``density.rasterize_px`` filters them)."""
    gu = np.empty(width)
    gv = np.empty(height)
    inv = -0.5 / (sigma_px * sigma_px)
    for n in range(uv.shape[0]):
        u = uv[n, 0]
        v = uv[n, 1]
        su = 0.0
        for c in range(width):
            d = c + 0.5 - u
            gu[c] = np.exp(d * d * inv)
            su += gu[c]
        sv = 0.0
        for r in range(height):
            d = r + 0.5 - v
            gv[r] = np.exp(d * d * inv)
            sv += gv[r]
        norm = mass[n] / (su * sv)
        # beyond 5 sigma a pixel holds < 4e-6 of the mass: skip the work, keep the normaliser exact
        reach = 5.0 * sigma_px
        c0 = max(0, int(u - reach))
        c1 = min(width, int(u + reach) + 1)
        r0 = max(0, int(v - reach))
        r1 = min(height, int(v + reach) + 1)
        for r in range(r0, r1):
            wr = gv[r] * norm
            for c in range(c0, c1):
                out[r, c] += wr * gu[c]


@njit(cache=True, fastmath=True)
def robot_path_kernel(
    start: np.ndarray,  # (2,) m
    heading_rad: float,
    action: np.ndarray,  # (2,) in [-1, 1]
    unicycle: bool,
    v_max_mps: float,
    omega_max_radps: float,
    radius_m: float,
    walls: np.ndarray,
    substeps: int,
    dt_s: float,
    path: np.ndarray,  # (substeps + 1, 2) written
) -> float:
    """Integrate the robot over one frame, walls stopping it; returns the final heading."""
    p = start.copy()
    path[0, 0] = p[0]
    path[0, 1] = p[1]
    vx = action[0] * v_max_mps
    vy = action[1] * v_max_mps
    if not unicycle:
        sp = np.sqrt(vx * vx + vy * vy)
        if sp > v_max_mps:
            vx *= v_max_mps / sp
            vy *= v_max_mps / sp
        if sp > 1e-6:
            heading_rad = np.arctan2(vy, vx)
    for s in range(substeps):
        if unicycle:
            heading_rad += action[1] * omega_max_radps * dt_s
            vx = action[0] * v_max_mps * np.cos(heading_rad)
            vy = action[0] * v_max_mps * np.sin(heading_rad)
        p[0] += vx * dt_s
        p[1] += vy * dt_s
        push_out_of_walls(p, radius_m, walls)
        path[s + 1, 0] = p[0]
        path[s + 1, 1] = p[1]
    return heading_rad
