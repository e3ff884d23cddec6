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
    box_cylinder_distance_xyz_eq5,
    cable_length_margin_eq6,
    cable_state_eq1,
    capacity_margin_eq7,
    gamma_k_eq10_11,
    gram_eigvals,
    segment_cylinder_distance_xyz_eq5,
    tipping_coefficients_eq12_13,
)
from mcdpr_gym.model.statics_kernels import (
    POCS_SHRINK,
    RANK_TOL,
    closed_form_upright_of_polygons,
    gram_inverse,
    pocs_rounds_eq7,
)

# isort: split
import numba  # after mcdpr_gym.model.kernels has settled numba's cache folder

_pjit = numba.njit(cache=True, error_model="numpy", parallel=True)
# The per-state helpers are inlined (numba IR) into their callers: a call increfs and decrefs
# every array it is passed (atomic operations, on counters the threads share), which cost more
# than the helpers' arithmetic.
_ijit = numba.njit(cache=True, error_model="numpy", inline="always")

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


@_ijit
def unicycle_step(pose, speed, turn, dt, d):
    """Differential drive for ``dt`` [s], exact for constant commands: the axle centre (``d``
    [m] behind the column) moves at ``speed`` [m/s] along the heading while the heading turns at
    ``turn`` [rad/s]; ``pose (3,)`` = (x, y, θ) is updated in place, θ wrapped to (−π, π]
    (backends.unicycle: its ``atan2(sin θ, cos θ)`` wrap is the identity there but for rounding,
    so it runs only for a θ outside, and the column uses cos θ, sin θ of the unwrapped θ)."""
    th0 = pose[2]
    c0, s0 = math.cos(th0), math.sin(th0)
    x_axle = pose[0] - d * c0
    y_axle = pose[1] - d * s0
    th1 = th0 + turn * dt
    c1, s1 = math.cos(th1), math.sin(th1)
    if abs(turn * dt) < TURN_TINY:
        dx, dy = speed * dt * c0, speed * dt * s0
    else:
        dx = speed / turn * (s1 - s0)
        dy = speed / turn * (c0 - c1)
    if not -math.pi < th1 <= math.pi:
        th1 = math.atan2(s1, c1)
    pose[0] = x_axle + dx + d * c1
    pose[1] = y_axle + dy + d * s1
    pose[2] = th1


@_ijit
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


@_ijit
def base_separation_margin_eq2(bases, L_m):
    """Eq. 2: ``min_{h<j} ‖m_h − m_j‖ − L_m`` [m]."""
    m = np.inf
    for h in range(4):
        for j in range(h + 1, 4):
            dx, dy = bases[h, 0] - bases[j, 0], bases[h, 1] - bases[j, 1]
            m = min(m, math.sqrt(dx * dx + dy * dy) - L_m)
    return m


@_ijit
def arena_margin(bases, arena, r_m):
    """Worst distance [m] of a base's safety circle inside ``arena = (xmin, ymin, xmax, ymax)``."""
    m = np.inf
    for j in range(4):
        x, y = bases[j, 0], bases[j, 1]
        m = min(m, min(min(x - arena[0], arena[2] - x), min(y - arena[1], arena[3] - y)))
    return m - r_m


@_ijit
def base_obstacle_margin_eq3(bases, obstacles, r_m):
    """Eq. 3: ``min_jq ‖m_j − o_q‖ − r_m − r_q`` [m] (``inf`` without obstacles)."""
    m = np.inf
    for j in range(4):
        for q in range(obstacles.shape[0]):
            dx, dy = bases[j, 0] - obstacles[q, 0], bases[j, 1] - obstacles[q, 1]
            m = min(m, math.sqrt(dx * dx + dy * dy) - r_m - obstacles[q, 2])
    return m


@_ijit
def reach_box(P, a, anchors, half, box):
    """The plane bounding box ``box = (xmin, ymin, xmax, ymax)`` [m] of the cables (exit points
    ``a (8, 3)`` to anchors ``P + b_ij``) and of the cube ``P ± half``."""
    box[0], box[1] = P[0] - half[0], P[1] - half[1]
    box[2], box[3] = P[0] + half[0], P[1] + half[1]
    for c in range(8):
        for x in range(2):
            lo, hi = min(a[c, x], P[x] + anchors[c, x]), max(a[c, x], P[x] + anchors[c, x])
            box[x], box[2 + x] = min(box[x], lo), max(box[2 + x], hi)


@_ijit
def cable_obstacle_margin_eq5(P, a, anchors, half, obstacles, L_c, cutoff, box, lb, order):
    """Eq. 5: least clearance − ``L_c`` [m] of the 8 cables and the cube over the obstacles, the
    value of :func:`mcdpr_gym.model.kernels.cable_obstacle_margin_eq5` (``inf`` without
    obstacles) but faster: obstacles are visited nearest first by the distance from their disk
    to :func:`reach_box`, a lower bound of every distance to them, and the rest skipped once that
    bound reaches the least value so far (which it then cannot change). ``box (4,)`` and ``lb,
    order (≥ Q,)`` are scratch."""
    q_n = obstacles.shape[0]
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
    for r in range(q_n):
        q = order[r]
        if lb[q] - L_c >= best:
            break
        cx, cy, r, h = obstacles[q, 0], obstacles[q, 1], obstacles[q, 2], obstacles[q, 3]
        for c in range(8):
            d = segment_cylinder_distance_xyz_eq5(P[0] + anchors[c, 0], P[1] + anchors[c, 1],
                                              P[2] + anchors[c, 2], a[c, 0], a[c, 1], a[c, 2],
                                              cx, cy, r, h, SEGMENT_TOL, cutoff)
            best = min(best, d - L_c)
        best = min(best, box_cylinder_distance_xyz_eq5(P[0], P[1], P[2], half[0], half[1], half[2],
                                                   cx, cy, r, h) - L_c)
    return best


@_ijit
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


@_ijit
def goal_distance(bases, ee, goal_bases, goal_ee):
    """``Σ_j ‖m_j − g_j‖ + ‖P − P_goal‖`` [m]."""
    d = 0.0
    for j in range(4):
        dx, dy = bases[j, 0] - goal_bases[j, 0], bases[j, 1] - goal_bases[j, 1]
        d += math.sqrt(dx * dx + dy * dy)
    ex, ey, ez = ee[0] - goal_ee[0], ee[1] - goal_ee[1], ee[2] - goal_ee[2]
    return d + math.sqrt(ex * ex + ey * ey + ez * ez)


@_ijit
def _f32(x, limit):
    return np.float32(min(max(x, -limit), limit))


@_ijit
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


@_ijit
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


@_ijit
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


@_ijit
def potentials_into(distance, margins, gamma, band, gamma_ref, phi):
    """core.potentials into ``phi (3,)``: ``Φ_progress = −distance``, ``Φ_margin = −Σ clip(1 −
    m / band, 0, 1)``, ``Φ_gamma = min(γ_k + γ_s, γ_ref) − γ_ref``."""
    pen = 0.0
    for c in range(5):
        pen += min(max(1.0 - margins[c] / band, 0.0), 1.0)
    phi[0] = -distance
    phi[1] = -pen
    phi[2] = min(gamma[0] + gamma[1], gamma_ref) - gamma_ref


@_ijit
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


@_ijit
def weighted_sum(terms, weights):
    """``Σ_k weights[k] · terms[k]`` (core.total_reward)."""
    total = 0.0
    for k in range(terms.shape[0]):
        total = total + weights[k] * terms[k]
    return total


# ---------------------------------------------------------------------------------------------
# Observation (core.observe)
# ---------------------------------------------------------------------------------------------


@_ijit
def observe_into(bases, base_speeds, ee, ee_velocity, goal_bases, goal_ee, near, tensions,
                 gamma, t_max, goal_conditioned, limit, obs):
    """The flat observation of core.observe into ``obs (D,)`` float32, every value clipped to
    ±``limit``: per base x, y, cos θ, sin θ, speed, turn rate, [goal − position], the nearest
    obstacles; P, Ṗ, [P_goal − P]; tensions / t_max; γ_k, γ_s."""
    i = 0
    for j in range(4):
        x, y, th = bases[j, 0], bases[j, 1], bases[j, 2]
        obs[i], obs[i + 1] = _f32(x, limit), _f32(y, limit)
        obs[i + 2], obs[i + 3] = _f32(math.cos(th), limit), _f32(math.sin(th), limit)
        obs[i + 4] = _f32(base_speeds[j, 0], limit)
        obs[i + 5] = _f32(base_speeds[j, 1], limit)
        i += 6
        if not goal_conditioned:
            obs[i] = _f32(goal_bases[j, 0] - x, limit)
            obs[i + 1] = _f32(goal_bases[j, 1] - y, limit)
            i += 2
        for r in range(near.shape[1]):
            for c in range(3):
                obs[i + c] = _f32(near[j, r, c], limit)
            i += 3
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
# Feasible tension polygons (eq. 14) and the eq. 7 verdict, without allocations
# ---------------------------------------------------------------------------------------------


@_ijit
def clip_polygon(S, si, k, nx, ny, d, D, di):
    """One Sutherland–Hodgman round: the polygon ``S[si, :k]`` [N] clipped by the half-plane
    ``nx·t_0 + ny·t_1 + d ≤ 0`` [N·m] into ``D[di]`` (``S, D (·, MAX_VERTS, 2)``; rows by index,
    not views: a view costs a reference count); returns the vertex count."""
    kn, cap = 0, D.shape[1]
    for i in range(k):
        nxt = i + 1 if i + 1 < k else 0
        x0, y0, x1, y1 = S[si, i, 0], S[si, i, 1], S[si, nxt, 0], S[si, nxt, 1]
        s = x0 * nx + y0 * ny + d
        sn = x1 * nx + y1 * ny + d
        if s <= 0.0 and kn < cap:
            D[di, kn, 0], D[di, kn, 1] = x0, y0
            kn += 1
        if (s <= 0.0) != (sn <= 0.0) and kn < cap:
            frac = s / (s - sn)
            D[di, kn, 0] = x0 + frac * (x1 - x0)
            D[di, kn, 1] = y0 + frac * (y1 - y0)
            kn += 1
    return kn


@_ijit
def ftp_polygon_eq14(c0, C, j, t_min, t_max, shrink, V, W):
    """Eq. 14: base ``j``'s feasible tension polygon ``F_j`` [N], the square ``[t_min + shrink,
    t_max − shrink]²`` clipped by the tipping moments ``C[j, n]·t + c0[j, n] + shrink ≤ 0``
    [N·m], n = 0, 1, 2, into ``V[j] (MAX_VERTS, 2)`` counter-clockwise; returns the vertex
    count. The arithmetic of :func:`mcdpr_gym.model.kernels.ftp_polygon_eq14` (``shrink = 0``)
    and of :func:`mcdpr_gym.model.statics_kernels.shrunk_polygons_eq14`, vertex for vertex,
    without their allocation and copies: the rounds alternate between ``V[j]`` and the scratch
    ``W[0]`` (``W (1, MAX_VERTS, 2)``)."""
    lo, hi = t_min + shrink, t_max - shrink
    W[0, 0, 0], W[0, 0, 1], W[0, 1, 0], W[0, 1, 1] = lo, lo, hi, lo
    W[0, 2, 0], W[0, 2, 1], W[0, 3, 0], W[0, 3, 1] = hi, hi, lo, hi
    k = clip_polygon(W, 0, 4, C[j, 0, 0], C[j, 0, 1], c0[j, 0] + shrink, V, j)
    k = clip_polygon(V, j, k, C[j, 1, 0], C[j, 1, 1], c0[j, 1] + shrink, W, 0)
    return clip_polygon(W, 0, k, C[j, 2, 0], C[j, 2, 1], c0[j, 2] + shrink, V, j)


@_ijit
def polygon_area_of(V, j, k):
    """Area [N²] of the polygon ``V[j, :k]`` (:func:`mcdpr_gym.model.kernels.polygon_area`, the
    shoelace formula, on a row by index)."""
    s = 0.0
    for i in range(k):
        nxt = i + 1 if i + 1 < k else 0
        s += V[j, i, 0] * V[j, nxt, 1] - V[j, i, 1] * V[j, nxt, 0]
    return 0.5 * abs(s)


@_ijit
def feasible_tensions_pocs_eq7(u, c0, C, f, t_min, t_max, V, k, W, Ainv, t):
    """A certificate of eq. 7 (:func:`mcdpr_gym.model.statics_kernels.feasible_tensions_pocs`,
    step for step): alternating projections between the equilibrium ``W t = f`` [N] and the
    feasible tension polygons shrunk by ``POCS_SHRINK`` [N, N·m] (built into ``V, k`` with the
    scratch ``W``), from their centres, at most ``POCS_ITERS`` rounds; True when tensions ``t
    (8,)`` [N] in equilibrium keep every bound and tipping moment ``STRICT`` inside. ``Ainv (3,
    3)`` is scratch."""
    if not gram_eigvals(u)[0] > RANK_TOL:
        return False
    for j in range(4):
        k[j] = ftp_polygon_eq14(c0, C, j, t_min, t_max, POCS_SHRINK, V, W)
        if k[j] == 0:
            return False
    if gram_inverse(u, Ainv) == 0.0:
        return False
    return pocs_rounds_eq7(u, Ainv, c0, C, f, t_min, t_max, V, k, t)


# ---------------------------------------------------------------------------------------------
# One env, and the drivers
# ---------------------------------------------------------------------------------------------


class Workspace(NamedTuple):
    """Scratch arrays of one thread (made by :func:`workspace`), reused env after env. The env's
    state and outputs are copied in and out of them value by value: the kernels then work on
    the thread's own arrays, not on views of the batch (a view costs an atomic reference count,
    on a counter every thread shares)."""

    bases: np.ndarray  # (4, 3) the env's base poses [m, rad]
    base_speeds: np.ndarray  # (4, 2) [m/s, rad/s]
    ee: np.ndarray  # (3,) [m]
    ee_velocity: np.ndarray  # (3,) [m/s]
    action: np.ndarray  # (11,)
    tensions: np.ndarray  # (8,) [N]
    gamma: np.ndarray  # (2,)
    margins: np.ndarray  # (5,) [m]
    arena: np.ndarray  # (4,) [m]
    goal_bases: np.ndarray  # (4, 2) [m]
    goal_ee: np.ndarray  # (3,) [m]
    achieved: np.ndarray  # (11,) float32
    desired: np.ndarray  # (11,) float32
    phi_prev: np.ndarray  # (3,) potentials of the last state
    phi_start: np.ndarray  # (3,) potentials at the episode's start
    phi: np.ndarray  # (3,) potentials of the new state
    terms: np.ndarray  # (7,) reward terms
    obs: np.ndarray  # (D,) float32
    a: np.ndarray  # (8, 3) exit points
    l: np.ndarray  # (8, 3) cable vectors
    u: np.ndarray  # (8, 3) unit cable vectors
    length: np.ndarray  # (8,)
    c0: np.ndarray  # (4, 3)
    C: np.ndarray  # (4, 3, 2)
    V: np.ndarray  # (4, MAX_VERTS, 2) feasible tension polygons
    k: np.ndarray  # (4,) int64 vertex counts
    W: np.ndarray  # (1, MAX_VERTS, 2) a polygon clipping's other buffer
    Vs: np.ndarray  # (4, MAX_VERTS, 2) the shrunk polygons of the eq. 7 certificate
    ks: np.ndarray  # (4,) int64 their vertex counts
    Ainv: np.ndarray  # (3, 3) (W Wᵀ)⁻¹
    t: np.ndarray  # (8,) the certificate's tensions
    near: np.ndarray  # (4, n_near, 3)
    clear: np.ndarray  # (Q,)
    box: np.ndarray  # (4,) eq. 5's reach box
    lb: np.ndarray  # (Q,) eq. 5's lower bounds
    order: np.ndarray  # (Q,) int64 eq. 5's visiting order
    obstacles: np.ndarray  # (Q, 4) the env's obstacles


@_jit
def workspace(n_near, q_n, obs_dim):
    """A :class:`Workspace` for ``n_near`` observed and ``q_n`` listed obstacles and
    observations of ``obs_dim``."""
    q = max(q_n, 1)
    e = np.empty
    return Workspace(e((4, 3)), e((4, 2)), e(3), e(3), e(11), e(8), e(2), e(5), e(4), e((4, 2)),
                     e(3), e(11, dtype=np.float32), e(11, dtype=np.float32), e(3), e(3), e(3),
                     e(7), e(obs_dim, dtype=np.float32), e((8, 3)), e((8, 3)), e((8, 3)), e(8),
                     e((4, 3)), e((4, 3, 2)), e((4, MAX_VERTS, 2)), e(4, dtype=np.int64),
                     e((1, MAX_VERTS, 2)), e((4, MAX_VERTS, 2)), e(4, dtype=np.int64),
                     e((3, 3)), e(8), e((4, n_near, 3)), e(q), e(4), e(q),
                     e(q, dtype=np.int64), e((q, 4)))


@_ijit
def tensions_eq7(u, c0, C, f, t_min, t_max, V, k, W, Vs, ks, Ainv, t_cert, t):
    """Tensions ``t (8,)`` [N] and the exact eq. 7 verdict given the polygons ``V, k`` of
    :func:`ftp_polygon_eq14`: :func:`mcdpr_gym.model.statics_kernels.tensions_of_polygons_eq7`
    (the closed form around the polygon centres, else :func:`feasible_tensions_pocs_eq7`, else
    the capacity margin; the tensions the closed form's, clipped to the bounds), with the
    scratch arrays ``W, Vs, ks, Ainv, t_cert`` of :class:`Workspace`."""
    ok = closed_form_upright_of_polygons(u, c0, C, f, t_min, t_max, 0.0, V, k, t)
    if not ok:
        ok = feasible_tensions_pocs_eq7(u, c0, C, f, t_min, t_max, Vs, ks, W, Ainv, t_cert) \
            or capacity_margin_eq7(u, c0, C, t_min, t_max, f) > 0.0
    for c in range(8):
        t[c] = min(max(t[c], t_min), t_max)
    return ok


@_ijit
def model_eq1_7(p, heights, anchors, contacts, com, f, bases, ee, a, l, length, u, c0, C, V, k,
                W, Vs, ks, Ainv, t_cert, tensions, gamma):
    """Eq. 1 (the cable state ``a, l, length, u``), eq. 12–13 (the tipping coefficients ``c0,
    C``), eq. 10–11 (γ_k), eq. 14 (the feasible tension polygons ``V, k``, γ_s) and eq. 7
    (``tensions`` [N], the verdict, returned) of the state ``bases (4, 3)``, ``ee (3,)``; ``γ_k,
    γ_s`` into ``gamma (2,)``."""
    cable_state_eq1(bases, ee, heights, anchors, a, l, length, u)
    tipping_coefficients_eq12_13(bases, a, u, contacts, com, p.base_weight, c0, C)
    gamma[0] = gamma_k_eq10_11(u)
    area = np.inf  # eq. 14: γ_s = min_j area(F_j) / Δt² (kernels.gamma_s_eq14)
    for j in range(4):
        k[j] = ftp_polygon_eq14(c0, C, j, p.t_min, p.t_max, 0.0, V, W)
        area = min(area, polygon_area_of(V, j, k[j]))
    gamma[1] = area / (p.t_max - p.t_min) ** 2
    return tensions_eq7(u, c0, C, f, p.t_min, p.t_max, V, k, W, Vs, ks, Ainv, t_cert, tensions)


@_ijit
def margins_into(p, anchors, half, obstacles, arena, bases, ee, a, length, box, lb, order,
                 margins):
    """The margins [m] of eq. 2, 3, 5, 6 and the arena into ``margins (5,)`` (columns M_*) for
    the state ``bases, ee`` with its cable state ``a, length`` (eq. 1); the rest scratch."""
    margins[M_SEPARATION] = base_separation_margin_eq2(bases, p.L_m)
    margins[M_BASE_OBSTACLE] = base_obstacle_margin_eq3(bases, obstacles, p.r_m)
    margins[M_CABLE_OBSTACLE] = cable_obstacle_margin_eq5(ee, a, anchors, half, obstacles, p.L_c,
                                                          p.cutoff, box, lb, order)
    margins[M_ARENA] = arena_margin(bases, arena, p.r_m)
    margins[M_CABLE_LENGTH] = cable_length_margin_eq6(length, p.l_min, p.l_max)


@_ijit
def evaluate(p, weights, limit, restart, tipped, bases, base_speeds, ee, ee_velocity, tensions,
             gamma, margins, goal_bases, goal_ee, near, action, phi_prev, phi_start, phi, terms,
             achieved, desired, obs):
    """Goals, episode end, reward terms, reward and observation of one state (its model
    outputs, margins and nearest obstacles computed; ``tipped``: a base tipped; ``restart``: the
    episode's first state, whose potentials become ``phi_prev`` and ``phi_start``): writes
    ``phi``, ``terms``, ``achieved``, ``desired``, ``obs``; returns ``(end, success, distance,
    reward)``."""
    goals_f32(bases, ee, goal_bases, goal_ee, limit, achieved, desired)
    success = is_success_f32(achieved, desired, p.goal_tol, p.ee_goal_tol)
    end = END_NONE if restart else ending_code(margins, tipped, success)
    distance = goal_distance(bases, ee, goal_bases, goal_ee)
    potentials_into(distance, margins, gamma, p.margin_band, p.gamma_ref, phi)
    if restart:
        for x in range(3):
            phi_prev[x] = phi_start[x] = phi[x]
    reward_terms_into(phi_prev, phi, phi_start, action, end, terms)
    if restart:
        reward = 0.0
    elif p.goal_conditioned:
        if END_TIPPING <= end <= END_CABLE_LENGTH:
            reward = -p.horizon
        else:
            reward = 0.0 if success else -1.0
    else:
        reward = weighted_sum(terms, weights)
    observe_into(bases, base_speeds, ee, ee_velocity, goal_bases, goal_ee, near, tensions, gamma,
                 p.t_max, p.goal_conditioned, limit, obs)
    return end, success, distance, reward


@_ijit
def load_task(i, pool, b, w):
    """Copy env ``i``'s action and last potentials (``b``) and its scenario's goals, arena and
    obstacles (``pool``) into ``w``; returns the obstacle count."""
    s = b.scenario[i]
    for j in range(4):
        for x in range(2):
            w.goal_bases[j, x] = pool.goal_bases[s, j, x]
    for x in range(3):
        w.goal_ee[x] = pool.goal_ee[s, x]
        w.phi_prev[x], w.phi_start[x] = b.potential[i, x], b.start_potential[i, x]
    for x in range(4):
        w.arena[x] = pool.arena[s, x]
    for x in range(11):
        w.action[x] = b.actions[i, x]
    q_n = pool.n_obstacles[s]
    for q in range(q_n):
        for x in range(4):
            w.obstacles[q, x] = pool.obstacles[s, q, x]
    return q_n


@_ijit
def store_env(i, b, w, ok, end, success, distance, reward):
    """Copy the state and the step's outputs in ``w`` into env ``i`` of ``b``."""
    for j in range(4):
        for x in range(3):
            b.bases[i, j, x] = w.bases[j, x]
        b.base_speeds[i, j, 0], b.base_speeds[i, j, 1] = w.base_speeds[j, 0], w.base_speeds[j, 1]
    for x in range(3):
        b.ee[i, x], b.ee_velocity[i, x] = w.ee[x], w.ee_velocity[x]
        b.potential[i, x], b.start_potential[i, x] = w.phi[x], w.phi_start[x]
    for c in range(8):
        b.tensions[i, c] = w.tensions[c]
    b.gamma[i, 0], b.gamma[i, 1] = w.gamma[0], w.gamma[1]
    for c in range(5):
        b.margins[i, c] = w.margins[c]
    for c in range(7):
        b.terms[i, c] = w.terms[c]
    for c in range(11):
        b.achieved[i, c], b.desired[i, c] = w.achieved[c], w.desired[c]
    for c in range(b.obs.shape[1]):
        b.obs[i, c] = w.obs[c]
    b.wrench_ok[i], b.end[i], b.success[i] = ok, end, success
    b.distance[i], b.reward[i] = distance, reward


@_jit
def local_robot(ra):
    """A copy of the :class:`RobotArrays`: a thread's own, whose reference counts stay in its
    cache."""
    return RobotArrays(ra.heights.copy(), ra.anchors.copy(), ra.contacts.copy(), ra.com.copy(),
                       ra.half.copy(), ra.f.copy(), ra.weights.copy())


@_ijit
def evaluate_state(p, ra, limit, restart, ok, tipped, q_n, w):
    """Margins, nearest obstacles, goals, end, reward terms, reward and observation of the state
    in ``w`` (pose, speeds, the cable state of eq. 1, tensions and γ computed; the task of
    :func:`load_task` loaded); returns :func:`evaluate`'s ``(end, success, distance,
    reward)``."""
    obstacles = w.obstacles[:q_n]
    margins_into(p, ra.anchors, ra.half, obstacles, w.arena, w.bases, w.ee, w.a, w.length, w.box,
                 w.lb, w.order, w.margins)
    nearest_obstacles_into(w.bases, obstacles, p.r_m, w.near, w.clear)
    return evaluate(p, ra.weights, limit, restart, tipped, w.bases, w.base_speeds, w.ee,
                    w.ee_velocity, w.tensions, w.gamma, w.margins, w.goal_bases, w.goal_ee,
                    w.near, w.action, w.phi_prev, w.phi_start, w.phi, w.terms, w.achieved,
                    w.desired, w.obs)


@_jit
def step_range(lo, hi, p, ra, pool, b, limit, hold, w):
    """Envs ``lo … hi − 1`` of the batch, each: restart or move it (or, with ``hold``, leave an
    env that does not restart as it is), then evaluate the new state (model, margins, goals,
    end, reward terms, reward, observation) into the batch's outputs; ``ra`` a thread's own
    (:func:`local_robot`).

    The env's state is copied value by value into the thread's workspace ``w`` and the outputs
    back, the workspace's arrays are taken out of their tuple once, before the loop, and the
    compiled helpers are inlined: a call increfs and decrefs every array it is passed (and a
    view, its parent's counter), atomic operations that cost more than the arithmetic did, and
    on counters the threads share, more still."""
    heights, anchors, contacts, com, f = ra.heights, ra.anchors, ra.contacts, ra.com, ra.f
    bases, base_speeds, ee, ee_velocity = w.bases, w.base_speeds, w.ee, w.ee_velocity
    a, l, length, u, c0, C, V, k = w.a, w.l, w.length, w.u, w.c0, w.C, w.V, w.k
    W, Vs, ks, Ainv, t_cert, tensions, gamma = w.W, w.Vs, w.ks, w.Ainv, w.t, w.tensions, w.gamma
    half, weights, arena, margins = ra.half, ra.weights, w.arena, w.margins
    box, lb, order = w.box, w.lb, w.order
    near, clear, goal_bases, goal_ee, action = w.near, w.clear, w.goal_bases, w.goal_ee, w.action
    phi_prev, phi_start, phi, terms = w.phi_prev, w.phi_start, w.phi, w.terms
    achieved, desired, obs, obstacles_w = w.achieved, w.desired, w.obs, w.obstacles
    for i in range(lo, hi):
        restart = b.restart[i]
        if hold and not restart:
            continue
        q_n = load_task(i, pool, b, w)
        s = b.scenario[i]
        if restart:
            for j in range(4):
                for x in range(3):
                    bases[j, x] = pool.bases_start[s, j, x]
                base_speeds[j, 0] = base_speeds[j, 1] = 0.0
            for x in range(3):
                ee[x], ee_velocity[x] = pool.ee_start[s, x], 0.0
        else:
            for j in range(4):
                for x in range(3):
                    bases[j, x] = b.bases[i, j, x]
            for x in range(3):
                ee[x] = b.ee[i, x]
            advance_commands(action, bases, base_speeds, ee, ee_velocity, p)
        ok = model_eq1_7(p, heights, anchors, contacts, com, f, bases, ee, a, l, length, u, c0, C,
                         V, k, W, Vs, ks, Ainv, t_cert, tensions, gamma)
        obstacles = obstacles_w[:q_n]  # evaluate_state, on the arrays taken out of w once
        margins_into(p, anchors, half, obstacles, arena, bases, ee, a, length, box, lb, order,
                     margins)
        nearest_obstacles_into(bases, obstacles, p.r_m, near, clear)
        end, success, distance, reward = evaluate(
            p, weights, limit, restart, not ok, bases, base_speeds, ee, ee_velocity, tensions,
            gamma, margins, goal_bases, goal_ee, near, action, phi_prev, phi_start, phi, terms,
            achieved, desired, obs)
        store_env(i, b, w, ok, end, success, distance, reward)


@_jit
def step_serial(p, ra, pool, b, limit, hold):
    """:func:`step_range` over the whole batch."""
    w = workspace(p.n_near, pool.obstacles.shape[1], b.obs.shape[1])
    step_range(0, b.bases.shape[0], p, local_robot(ra), pool, b, limit, hold, w)


@_pjit
def step_parallel(p, ra, pool, b, limit, hold, chunk):
    """:func:`step_range` over chunks of ``chunk`` envs spread over numba's threads
    (``prange``), one :class:`Workspace` per chunk."""
    n = b.bases.shape[0]
    for c in numba.prange((n + chunk - 1) // chunk):
        w = workspace(p.n_near, pool.obstacles.shape[1], b.obs.shape[1])
        step_range(c * chunk, min(n, (c + 1) * chunk), p, local_robot(ra), pool, b, limit, hold,
                   w)


@_jit
def evaluate_measured(p, ra, pool, b, limit, tipped):
    """The PyBullet env's step outputs for env 0 of ``b``, whose state PyBullet measured: its
    ``bases``, ``base_speeds``, ``ee``, ``ee_velocity``, ``tensions``, ``gamma`` and ``wrench_ok``
    are inputs, ``tipped`` whether a base tilted over; with ``b.restart[0]`` the episode's first
    state. The cable state at the measured poses (eq. 1), then :func:`evaluate_state` (margins,
    goals, end, reward terms, reward, observation) into ``b``, as :func:`step_serial` does for a
    kinematic env."""
    w = workspace(p.n_near, pool.obstacles.shape[1], b.obs.shape[1])
    q_n = load_task(0, pool, b, w)
    for j in range(4):
        for x in range(3):
            w.bases[j, x] = b.bases[0, j, x]
        w.base_speeds[j, 0], w.base_speeds[j, 1] = b.base_speeds[0, j, 0], b.base_speeds[0, j, 1]
    for x in range(3):
        w.ee[x], w.ee_velocity[x] = b.ee[0, x], b.ee_velocity[0, x]
    for c in range(8):
        w.tensions[c] = b.tensions[0, c]
    w.gamma[0], w.gamma[1] = b.gamma[0, 0], b.gamma[0, 1]
    cable_state_eq1(w.bases, w.ee, ra.heights, ra.anchors, w.a, w.l, w.length, w.u)
    ok = b.wrench_ok[0]
    end, success, distance, reward = evaluate_state(p, ra, limit, b.restart[0], ok, tipped, q_n,
                                                    w)
    store_env(0, b, w, ok, end, success, distance, reward)
