"""The kinematic env step as one compiled call: motion, model (eq. 1, 7, 10–14), margins
(eq. 2, 3, 5, 6, arena), goals, episode end, reward terms and observation of a batch of envs.

Each kernel mirrors a NumPy function of :mod:`mcdpr_gym.envs.core` or
:mod:`mcdpr_gym.envs.backends`, which stay the reference (``MCDPR_KERNELS=numpy`` runs them; the
oracle of ``tests/envs/test_step_kernels.py``). The model kernels come from
:mod:`mcdpr_gym.model.kernels` and :mod:`mcdpr_gym.model.statics_kernels`. Units: metres,
seconds, radians, newtons.

The drivers :func:`step_serial` and :func:`step_parallel` (numba ``prange`` over the envs) take
four named tuples of arrays — :class:`Params` (scalars), :class:`RobotArrays`, :class:`Pool` (the
scenarios the envs run) and :class:`Batch` (the envs' state and the step's outputs, written in
place) — so that one signature serves every env. :mod:`mcdpr_gym.envs.fused` holds the Python side.
Compiled lazily on first call, cached on disk (the cache of :mod:`mcdpr_gym.model.kernels`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mcdpr_gym.model.kernels import (
    MAX_VERTS,
    _jit,
    box_cylinder_distance_eq5,
    cable_length_margin_eq6,
    cable_state_eq1,
    gamma_k_eq10_11,
    polygon_area,
    segment_cylinder_distance_eq5,
    tipping_coefficients_eq12_13,
)
from mcdpr_gym.model.statics_kernels import ftp_polygons_eq14, tensions_of_polygons_eq7

# isort: split
import numba  # after mcdpr_gym.model.kernels has settled numba's cache folder

_pjit = numba.njit(cache=True, error_model="numpy", parallel=True)

# columns of Batch.margins: the collisions of core.COLLISIONS in order, then eq. 6
M_SEPARATION, M_BASE_OBSTACLE, M_CABLE_OBSTACLE, M_ARENA, M_CABLE_LENGTH = range(5)
# Batch.end codes: "" then core.ending's names (tipping, the collisions, cable_length, success)
END_NONE, END_TIPPING, END_COLLISION_0, END_CABLE_LENGTH, END_SUCCESS = 0, 1, 2, 6, 7
FAR_CLEARANCE = 10.0  # clearance [m] of a missing nearest obstacle (core.nearest_obstacles)
TURN_TINY = 1e-9  # |turn · dt| [rad] below which a base drives straight (backends.unicycle)
SEGMENT_TOL = 1e-10  # [m] accuracy of the eq. 5 segment distances (collision's default)
BOUND_SLACK = 1e-12  # [m] taken off the obstacles' bounding-box lower bounds (rounding)


class Params(NamedTuple):
    """Scalars of one env step (from RobotConfig, ConstraintConfig and EnvConfig)."""

    dt: float  # control period [s]
    axle: float  # the column is this far ahead of the driven wheels' axle [m]
    max_base_speed: float  # [m/s]
    max_turn_rate: float  # [rad/s]
    max_ee_speed: float  # [m/s] per axis
    t_min: float  # [N]
    t_max: float  # [N]
    base_weight: float  # [N]
    r_m: float  # base safety radius [m]
    L_m: float  # eq. 2 [m]
    L_c: float  # eq. 5 [m]
    l_min: float  # eq. 6 [m]
    l_max: float  # eq. 6 [m]
    cutoff: float  # eq. 5 exact below this distance [m] (L_c + core.MARGIN_CUTOFF)
    margin_band: float  # [m]
    gamma_ref: float  # the gamma potential's reference [-]
    horizon: float  # goal-conditioned: a violation's reward is −horizon
    goal_tol: float  # [m], compared in float32 as core.is_success
    ee_goal_tol: float  # [m]
    n_near: int  # nearest obstacles observed per base
    goal_conditioned: bool  # observation without goal differences; sparse reward


class RobotArrays(NamedTuple):
    heights: np.ndarray  # (8,) exit heights [m]
    anchors: np.ndarray  # (8, 3) b_ij [m]
    contacts: np.ndarray  # (3, 2) wheel contacts, base frame [m]
    com: np.ndarray  # (3,) centre of mass, base frame [m]
    half: np.ndarray  # (3,) half the cube's size [m]
    f: np.ndarray  # (3,) −m_e g [N]
    weights: np.ndarray  # (7,) reward weights in core.REWARD_TERMS order


class Pool(NamedTuple):
    """The scenarios, stacked: ``S`` of them, obstacle lists padded to ``Q``."""

    obstacles: np.ndarray  # (S, Q, 4) [x, y, r, h] [m]
    n_obstacles: np.ndarray  # (S,) int64: how many rows of obstacles are real
    arena: np.ndarray  # (S, 4) xmin, ymin, xmax, ymax [m]
    bases_start: np.ndarray  # (S, 4, 3)
    ee_start: np.ndarray  # (S, 3)
    goal_bases: np.ndarray  # (S, 4, 2)
    goal_ee: np.ndarray  # (S, 3)


class Batch(NamedTuple):
    """``N`` envs: inputs, the state (updated in place) and the step's outputs."""

    actions: np.ndarray  # (N, 11) in [-1, 1]
    restart: np.ndarray  # (N,) bool: put the env at its scenario's start instead of moving it
    scenario: np.ndarray  # (N,) int64: index into the Pool
    bases: np.ndarray  # (N, 4, 3) [m, rad]
    base_speeds: np.ndarray  # (N, 4, 2) [m/s, rad/s]
    ee: np.ndarray  # (N, 3) [m]
    ee_velocity: np.ndarray  # (N, 3) [m/s]
    distance: np.ndarray  # (N,) goal distance [m]: the last step's in, this step's out
    tensions: np.ndarray  # (N, 8) [N]
    gamma: np.ndarray  # (N, 2) γ_k, γ_s
    wrench_ok: np.ndarray  # (N,) bool: eq. 7
    margins: np.ndarray  # (N, 5) [m], columns M_*
    potential: np.ndarray  # (N, 3) Φ of core.potentials: the last step's in, this step's out
    start_potential: np.ndarray  # (N, 3) Φ at the episode's start
    terms: np.ndarray  # (N, 7) reward terms, core.REWARD_TERMS order
    reward: np.ndarray  # (N,)
    success: np.ndarray  # (N,) bool: core.is_success
    end: np.ndarray  # (N,) int64, END_* codes
    obs: np.ndarray  # (N, D) float32
    achieved: np.ndarray  # (N, 11) float32
    desired: np.ndarray  # (N, 11) float32


# ---------------------------------------------------------------------------------------------
# Motion (backends.unicycle, KinematicRobot.advance)
# ---------------------------------------------------------------------------------------------


@_jit
def unicycle_step(pose, speed, turn, dt, d):
    """Differential drive for ``dt`` [s], exact for constant commands: the axle centre (``d``
    [m] behind the column) moves at ``speed`` [m/s] along the heading while the heading turns at
    ``turn`` [rad/s]; ``pose (3,)`` = (x, y, θ) is updated in place, θ wrapped to (−π, π]."""
    th0 = pose[2]
    x_axle = pose[0] - d * math.cos(th0)
    y_axle = pose[1] - d * math.sin(th0)
    th1 = th0 + turn * dt
    if abs(turn * dt) < TURN_TINY:
        dx, dy = speed * dt * math.cos(th0), speed * dt * math.sin(th0)
    else:
        dx = speed / turn * (math.sin(th1) - math.sin(th0))
        dy = speed / turn * (math.cos(th0) - math.cos(th1))
    th1 = math.atan2(math.sin(th1), math.cos(th1))
    pose[0] = x_axle + dx + d * math.cos(th1)
    pose[1] = y_axle + dy + d * math.sin(th1)
    pose[2] = th1


@_jit
def advance_commands(a, bases, base_speeds, ee, ee_velocity, p):
    """One env step of the action ``a (11,)`` (core.scale_action): per base (speed, turn)
    scaled by the robot's limits, then the end-effector velocity; updates the state in place."""
    for j in range(4):
        speed, turn = a[2 * j] * p.max_base_speed, a[2 * j + 1] * p.max_turn_rate
        unicycle_step(bases[j], speed, turn, p.dt, p.axle)
        base_speeds[j, 0], base_speeds[j, 1] = speed, turn
    for k in range(3):
        v = a[8 + k] * p.max_ee_speed
        ee[k] = ee[k] + v * p.dt
        ee_velocity[k] = v


# ---------------------------------------------------------------------------------------------
# Margins (core.margins) and the nearest obstacles (core.nearest_obstacles)
# ---------------------------------------------------------------------------------------------


@_jit
def base_separation_margin_eq2(bases, L_m):
    """Eq. 2: ``min_{h<j} ‖m_h − m_j‖ − L_m`` [m]."""
    m = np.inf
    for h in range(4):
        for j in range(h + 1, 4):
            dx, dy = bases[h, 0] - bases[j, 0], bases[h, 1] - bases[j, 1]
            m = min(m, math.sqrt(dx * dx + dy * dy) - L_m)
    return m


@_jit
def arena_margin(bases, arena, r_m):
    """Worst distance [m] of a base's safety circle inside ``arena = (xmin, ymin, xmax, ymax)``."""
    m = np.inf
    for j in range(4):
        x, y = bases[j, 0], bases[j, 1]
        m = min(m, min(min(x - arena[0], arena[2] - x), min(y - arena[1], arena[3] - y)))
    return m - r_m


@_jit
def base_obstacle_margin_eq3(bases, obstacles, r_m):
    """Eq. 3: ``min_jq ‖m_j − o_q‖ − r_m − r_q`` [m] (``inf`` without obstacles)."""
    m = np.inf
    for j in range(4):
        for q in range(obstacles.shape[0]):
            dx, dy = bases[j, 0] - obstacles[q, 0], bases[j, 1] - obstacles[q, 1]
            m = min(m, math.sqrt(dx * dx + dy * dy) - r_m - obstacles[q, 2])
    return m


@_jit
def reach_box(P, a, anchors, half, box):
    """The plane bounding box ``box = (xmin, ymin, xmax, ymax)`` [m] of the cables (exit points
    ``a (8, 3)`` to anchors ``P + b_ij``) and of the cube ``P ± half``."""
    box[0], box[1] = P[0] - half[0], P[1] - half[1]
    box[2], box[3] = P[0] + half[0], P[1] + half[1]
    for c in range(8):
        for x in range(2):
            lo, hi = min(a[c, x], P[x] + anchors[c, x]), max(a[c, x], P[x] + anchors[c, x])
            box[x], box[2 + x] = min(box[x], lo), max(box[2 + x], hi)


@_jit
def cable_obstacle_margin_eq5(P, a, anchors, half, obstacles, L_c, cutoff):
    """Eq. 5: least clearance − ``L_c`` [m] of the 8 cables and the cube over the obstacles, the
    value of :func:`mcdpr_gym.model.kernels.cable_obstacle_margin_eq5` (``inf`` without
    obstacles) but faster: obstacles are visited nearest first by the distance from their disk
    to :func:`reach_box`, a lower bound of every distance to them, and the rest skipped once that
    bound reaches the least value so far (which it then cannot change)."""
    q_n = obstacles.shape[0]
    box, lb = np.empty(4), np.empty(q_n)
    order = np.empty(q_n, dtype=np.int64)
    reach_box(P, a, anchors, half, box)
    for q in range(q_n):
        gx = max(box[0] - obstacles[q, 0], 0.0, obstacles[q, 0] - box[2])
        gy = max(box[1] - obstacles[q, 1], 0.0, obstacles[q, 1] - box[3])
        lb[q] = max(math.sqrt(gx * gx + gy * gy) - obstacles[q, 2], 0.0) - BOUND_SLACK
        m = q  # insertion sort by the bound
        while m > 0 and lb[order[m - 1]] > lb[q]:
            order[m] = order[m - 1]
            m -= 1
        order[m] = q
    best = np.inf
    B = np.empty(3)
    for r in range(q_n):
        q = order[r]
        if lb[q] - L_c >= best:
            break
        for c in range(8):
            for x in range(3):
                B[x] = P[x] + anchors[c, x]
            d = segment_cylinder_distance_eq5(B, a[c], obstacles[q], SEGMENT_TOL, cutoff)
            best = min(best, d - L_c)
        best = min(best, box_cylinder_distance_eq5(P, half, obstacles[q]) - L_c)
    return best


@_jit
def nearest_obstacles_into(bases, obstacles, r_m, near, clear):
    """For each base its ``k`` nearest obstacles ``(dx, dy, clearance)`` [m] into ``near (4, k,
    3)``, nearest first (ties: the first listed); missing ones read ``(0, 0, FAR_CLEARANCE)``.
    ``clear (≥ Q,)`` is scratch space."""
    k, q_n = near.shape[1], obstacles.shape[0]
    for j in range(4):
        for q in range(q_n):
            clear[q] = math.hypot(obstacles[q, 0] - bases[j, 0], obstacles[q, 1] - bases[j, 1]) \
                - obstacles[q, 2] - r_m
        last = -np.inf  # select in order of (clearance, index), each above the last picked
        last_q = -1
        for r in range(k):
            best = -1
            for q in range(q_n):
                c = clear[q]
                after = c > last or (c == last and q > last_q)
                if after and (best < 0 or c < clear[best]):
                    best = q
            if best < 0:
                near[j, r, 0], near[j, r, 1], near[j, r, 2] = 0.0, 0.0, FAR_CLEARANCE
                continue
            last, last_q = clear[best], best
            near[j, r, 0] = obstacles[best, 0] - bases[j, 0]
            near[j, r, 1] = obstacles[best, 1] - bases[j, 1]
            near[j, r, 2] = clear[best]


# ---------------------------------------------------------------------------------------------
# Goals, episode end and reward (core.goal_distance, is_success, ending, reward_terms)
# ---------------------------------------------------------------------------------------------


@_jit
def goal_distance(bases, ee, goal_bases, goal_ee):
    """``Σ_j ‖m_j − g_j‖ + ‖P − P_goal‖`` [m]."""
    d = 0.0
    for j in range(4):
        dx, dy = bases[j, 0] - goal_bases[j, 0], bases[j, 1] - goal_bases[j, 1]
        d += math.sqrt(dx * dx + dy * dy)
    ex, ey, ez = ee[0] - goal_ee[0], ee[1] - goal_ee[1], ee[2] - goal_ee[2]
    return d + math.sqrt(ex * ex + ey * ey + ez * ez)


@_jit
def _f32(x, limit):
    return np.float32(min(max(x, -limit), limit))


@_jit
def goals_f32(bases, ee, goal_bases, goal_ee, limit, achieved, desired):
    """The 11-vectors of core.flat_goal (the bases' x, y then P [m], clipped to ±``limit``,
    float32) of the state and of the goals."""
    for j in range(4):
        for x in range(2):
            achieved[2 * j + x] = _f32(bases[j, x], limit)
            desired[2 * j + x] = _f32(goal_bases[j, x], limit)
    for x in range(3):
        achieved[8 + x] = _f32(ee[x], limit)
        desired[8 + x] = _f32(goal_ee[x], limit)


@_jit
def is_success_f32(achieved, desired, tol, ee_tol):
    """core.is_success on the float32 goal vectors: every base within ``tol`` [m] of its goal
    and the end-effector within ``ee_tol`` [m] (distances and tolerances in float32)."""
    for j in range(4):
        dx, dy = achieved[2 * j] - desired[2 * j], achieved[2 * j + 1] - desired[2 * j + 1]
        if not np.sqrt(dx * dx + dy * dy) < np.float32(tol):
            return False
    ex, ey = achieved[8] - desired[8], achieved[9] - desired[9]
    ez = achieved[10] - desired[10]
    return np.sqrt(ex * ex + ey * ey + ez * ez) < np.float32(ee_tol)


@_jit
def ending_code(margins, tipped, success):
    """Why the episode ends (core.ending): END_TIPPING, END_COLLISION_0 + the first collision
    margin ≤ 0, END_CABLE_LENGTH for a cable length margin < 0, END_SUCCESS, else END_NONE."""
    if tipped:
        return END_TIPPING
    for c in range(4):
        if margins[c] <= 0.0:
            return END_COLLISION_0 + c
    if margins[M_CABLE_LENGTH] < 0.0:
        return END_CABLE_LENGTH
    return END_SUCCESS if success else END_NONE


@_jit
def potentials_into(distance, margins, gamma, band, gamma_ref, phi):
    """core.potentials into ``phi (3,)``: ``Φ_progress = −distance``, ``Φ_margin = −Σ clip(1 −
    m / band, 0, 1)``, ``Φ_gamma = min(γ_k + γ_s, γ_ref) − γ_ref``."""
    pen = 0.0
    for c in range(5):
        pen += min(max(1.0 - margins[c] / band, 0.0), 1.0)
    phi[0] = -distance
    phi[1] = -pen
    phi[2] = min(gamma[0] + gamma[1], gamma_ref) - gamma_ref


@_jit
def reward_terms_into(phi_prev, phi, phi_start, a, end, terms):
    """core.reward_terms into ``terms (7,)``: the shaping ``Φ(s') − Φ(s)`` of progress, margin,
    gamma (``Φ(s') := Φ(s_0)`` when ``end`` is a violation); effort ``−mean(a²)``; collision
    (incl. cable length), tipping (−1) and success (+1) by ``end``."""
    violation = END_TIPPING <= end <= END_CABLE_LENGTH
    for k in range(3):
        terms[k] = (phi_start[k] if violation else phi[k]) - phi_prev[k]
    effort = 0.0
    for k in range(a.shape[0]):
        effort += a[k] * a[k]
    terms[3] = -effort / a.shape[0]
    terms[4] = -1.0 if END_COLLISION_0 <= end <= END_CABLE_LENGTH else 0.0
    terms[5] = -1.0 if end == END_TIPPING else 0.0
    terms[6] = 1.0 if end == END_SUCCESS else 0.0


@_jit
def weighted_sum(terms, weights):
    """``Σ_k weights[k] · terms[k]`` (core.total_reward)."""
    total = 0.0
    for k in range(terms.shape[0]):
        total = total + weights[k] * terms[k]
    return total


# ---------------------------------------------------------------------------------------------
# Observation (core.observe)
# ---------------------------------------------------------------------------------------------


@_jit
def observe_into(bases, base_speeds, ee, ee_velocity, goal_bases, goal_ee, near, tensions,
                 gamma, t_max, goal_conditioned, limit, obs):
    """The flat observation of core.observe into ``obs (D,)`` float32, every value clipped to
    ±``limit``: per base x, y, cos θ, sin θ, speed, turn rate, [goal − position], the nearest
    obstacles; P, Ṗ, [P_goal − P]; tensions / t_max; γ_k, γ_s."""
    i = 0
    buf = np.empty(8 + near.shape[1] * 3)
    for j in range(4):
        buf[0], buf[1] = bases[j, 0], bases[j, 1]
        buf[2], buf[3] = math.cos(bases[j, 2]), math.sin(bases[j, 2])
        buf[4], buf[5] = base_speeds[j, 0], base_speeds[j, 1]
        m = 6
        if not goal_conditioned:
            buf[6], buf[7] = goal_bases[j, 0] - bases[j, 0], goal_bases[j, 1] - bases[j, 1]
            m = 8
        for r in range(near.shape[1]):
            for x in range(3):
                buf[m] = near[j, r, x]
                m += 1
        for c in range(m):
            obs[i] = _f32(buf[c], limit)
            i += 1
    for x in range(3):
        obs[i + x] = _f32(ee[x], limit)
        obs[i + 3 + x] = _f32(ee_velocity[x], limit)
    i += 6
    if not goal_conditioned:
        for x in range(3):
            obs[i + x] = _f32(goal_ee[x] - ee[x], limit)
        i += 3
    for c in range(8):
        obs[i + c] = _f32(tensions[c] / t_max, limit)
    obs[i + 8], obs[i + 9] = _f32(gamma[0], limit), _f32(gamma[1], limit)


# ---------------------------------------------------------------------------------------------
# One env, and the drivers
# ---------------------------------------------------------------------------------------------


class Workspace(NamedTuple):
    """Scratch arrays of one thread (made by :func:`workspace`), reused env after env."""

    a: np.ndarray  # (8, 3) exit points
    l: np.ndarray  # (8, 3) cable vectors
    u: np.ndarray  # (8, 3) unit cable vectors
    length: np.ndarray  # (8,)
    c0: np.ndarray  # (4, 3)
    C: np.ndarray  # (4, 3, 2)
    V: np.ndarray  # (4, MAX_VERTS, 2) feasible tension polygons
    k: np.ndarray  # (4,) int64 vertex counts
    near: np.ndarray  # (4, n_near, 3)
    clear: np.ndarray  # (Q,)
    phi: np.ndarray  # (3,) potentials of the new state


@_jit
def workspace(n_near, q_n):
    """A :class:`Workspace` for ``n_near`` observed and ``q_n`` listed obstacles."""
    return Workspace(np.empty((8, 3)), np.empty((8, 3)), np.empty((8, 3)), np.empty(8),
                     np.empty((4, 3)), np.empty((4, 3, 2)), np.empty((4, MAX_VERTS, 2)),
                     np.empty(4, dtype=np.int64), np.empty((4, n_near, 3)),
                     np.empty(max(q_n, 1)), np.empty(3))


@_jit
def model_state(bases, ee, p, ra, tensions, gamma, margins, obstacles, arena, w):
    """Eq. 1 (cable state), eq. 10–14 (γ_k, γ_s), eq. 7 (tensions, verdict; returned) and the
    margins of eq. 2, 3, 5, 6 and the arena into ``margins (5,)`` for one state."""
    cable_state_eq1(bases, ee, ra.heights, ra.anchors, w.a, w.l, w.length, w.u)
    tipping_coefficients_eq12_13(bases, w.a, w.u, ra.contacts, ra.com, p.base_weight, w.c0, w.C)
    gamma[0] = gamma_k_eq10_11(w.u)
    ftp_polygons_eq14(w.c0, w.C, p.t_min, p.t_max, w.V, w.k)
    area = np.inf  # eq. 14: γ_s = min_j area(F_j) / Δt² (kernels.gamma_s_eq14)
    for j in range(4):
        area = min(area, polygon_area(w.V[j], w.k[j]))
    gamma[1] = area / (p.t_max - p.t_min) ** 2
    ok = tensions_of_polygons_eq7(w.u, w.c0, w.C, ra.f, p.t_min, p.t_max, w.V, w.k, tensions)
    margins[M_SEPARATION] = base_separation_margin_eq2(bases, p.L_m)
    margins[M_BASE_OBSTACLE] = base_obstacle_margin_eq3(bases, obstacles, p.r_m)
    margins[M_CABLE_OBSTACLE] = cable_obstacle_margin_eq5(ee, w.a, ra.anchors, ra.half,
                                                          obstacles, p.L_c, p.cutoff)
    margins[M_ARENA] = arena_margin(bases, arena, p.r_m)
    margins[M_CABLE_LENGTH] = cable_length_margin_eq6(w.length, p.l_min, p.l_max)
    return ok


@_jit
def env_step(i, p, ra, pool, b, limit, hold, w):
    """Env ``i`` of the batch: restart or move it (or, with ``hold``, leave an env that does not
    restart as it is), then evaluate the new state (model, margins, goals, end, reward terms,
    reward, observation) into the batch's outputs."""
    s = b.scenario[i]
    restart = b.restart[i]
    if hold and not restart:
        return
    if restart:
        b.bases[i] = pool.bases_start[s]
        b.ee[i] = pool.ee_start[s]
        b.base_speeds[i] = 0.0
        b.ee_velocity[i] = 0.0
    else:
        advance_commands(b.actions[i], b.bases[i], b.base_speeds[i], b.ee[i], b.ee_velocity[i], p)
    obstacles = pool.obstacles[s, : pool.n_obstacles[s]]
    bases, ee, gb, ge = b.bases[i], b.ee[i], pool.goal_bases[s], pool.goal_ee[s]
    ok = model_state(bases, ee, p, ra, b.tensions[i], b.gamma[i], b.margins[i], obstacles,
                     pool.arena[s], w)
    b.wrench_ok[i] = ok
    goals_f32(bases, ee, gb, ge, limit, b.achieved[i], b.desired[i])
    success = is_success_f32(b.achieved[i], b.desired[i], p.goal_tol, p.ee_goal_tol)
    b.success[i] = success
    end = END_NONE if restart else ending_code(b.margins[i], not ok, success)
    b.end[i] = end
    distance = goal_distance(bases, ee, gb, ge)
    b.distance[i] = distance
    potentials_into(distance, b.margins[i], b.gamma[i], p.margin_band, p.gamma_ref, w.phi)
    if restart:
        b.potential[i] = w.phi
        b.start_potential[i] = w.phi
    reward_terms_into(b.potential[i], w.phi, b.start_potential[i], b.actions[i], end,
                      b.terms[i])
    b.potential[i] = w.phi
    if restart:
        b.reward[i] = 0.0
    elif p.goal_conditioned:
        if END_TIPPING <= end <= END_CABLE_LENGTH:
            b.reward[i] = -p.horizon
        else:
            b.reward[i] = 0.0 if success else -1.0
    else:
        b.reward[i] = weighted_sum(b.terms[i], ra.weights)
    nearest_obstacles_into(bases, obstacles, p.r_m, w.near, w.clear)
    observe_into(bases, b.base_speeds[i], ee, b.ee_velocity[i], gb, ge, w.near, b.tensions[i],
                 b.gamma[i], p.t_max, p.goal_conditioned, limit, b.obs[i])


@_jit
def step_serial(p, ra, pool, b, limit, hold):
    """:func:`env_step` for every env of the batch, one after the other."""
    w = workspace(p.n_near, pool.obstacles.shape[1])
    for i in range(b.bases.shape[0]):
        env_step(i, p, ra, pool, b, limit, hold, w)


@_pjit
def step_parallel(p, ra, pool, b, limit, hold, chunk):
    """:func:`env_step` for every env of the batch in chunks of ``chunk`` envs spread over
    numba's threads (``prange``), one :class:`Workspace` per chunk."""
    n = b.bases.shape[0]
    for c in numba.prange((n + chunk - 1) // chunk):
        w = workspace(p.n_near, pool.obstacles.shape[1])
        for i in range(c * chunk, min(n, (c + 1) * chunk)):
            env_step(i, p, ra, pool, b, limit, hold, w)
