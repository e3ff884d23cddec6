"""Compiled kernels of the PyBullet cable controller (:class:`mcdpr_gym.sim.mcdpr.MCDPRSim`):
the cable forces of every physics step and the feed-forward tensions of every env step.

The NumPy code they mirror stays the reference (``MCDPR_KERNELS=numpy``, the oracle of
``tests/sim/test_force_kernels.py``): :meth:`MCDPRSim.cable_forces` and
:meth:`MCDPRSim.feedforward` with :func:`mcdpr_gym.model.statics.upright_tensions`.

Bodies are numbered ``0–3`` (the bases) and ``4`` (the cube); cables ``c = 2j + i`` (base ``j``,
lower ``i = 0`` or upper ``i = 1``). PyBullet reports each body's centre-of-mass pose as
``(x, y, z, qx, qy, qz, qw)`` [m, -]. Units: metres, seconds, newtons, newton-metres.

Each kernel writes into the arrays it is given (C-contiguous, writable float64), compiled
lazily and cached on disk with :mod:`mcdpr_gym.model.kernels`' decorator.
"""

from __future__ import annotations

import math

import numpy as np

from mcdpr_gym.model.kernels import (
    _jit,
    cable_state_eq1,
    gamma_k_eq10_11,
    gamma_s_eq14,
    tipping_coefficients_eq12_13,
)
from mcdpr_gym.model.statics_kernels import closed_form_upright_eq7

N_BODIES = 5  # four bases and the cube
EE = 4  # the cube's body index
MARGIN_FLOOR = -1.0e4  # as mcdpr_gym.model.statics.MARGIN_FLOOR [N·m]
LP_TOL = 1e-9  # a reduced cost or pivot below this counts as zero [-]
LP_MAX_PIVOTS = 500  # pivots per phase before the simplex gives up
LP_OK, LP_INFEASIBLE, LP_FAILED = 0, 1, 2  # what :func:`simplex_bounded` returns


# ---------------------------------------------------------------------------------------------
# Body frames and the cable controller of one physics step
# ---------------------------------------------------------------------------------------------


@_jit
def rotation_from_quaternion(qx, qy, qz, qw, R):
    """Rotation matrix ``R (3, 3)`` of the unit quaternion ``(qx, qy, qz, qw)`` (PyBullet's
    order; :func:`mcdpr_gym.sim.bullet.rotation_matrix`)."""
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), \
        2 * (qx * qz + qy * qw)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), \
        2 * (qy * qz - qx * qw)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), \
        1 - 2 * (qx * qx + qy * qy)


@_jit
def body_frames(com_poses, com_offsets, origins, rotations):
    """Frame origins ``o = p − R g`` [m] and rotations ``R`` of bodies whose centre of mass
    ``p`` and orientation are ``com_poses (n, 7)``, ``g (n, 3)`` = ``com_offsets`` the centre of
    mass in the body frame [m] (:meth:`mcdpr_gym.sim.bullet.BulletWorld.pose_matrix`); writes
    ``origins (n, 3)``, ``rotations (n, 3, 3)``."""
    for b in range(com_poses.shape[0]):
        R = rotations[b]
        rotation_from_quaternion(com_poses[b, 3], com_poses[b, 4], com_poses[b, 5],
                                 com_poses[b, 6], R)
        for k in range(3):
            origins[b, k] = com_poses[b, k] - (R[k, 0] * com_offsets[b, 0]
                                               + R[k, 1] * com_offsets[b, 1]
                                               + R[k, 2] * com_offsets[b, 2])


@_jit
def cable_end_points(origins, rotations, heights, anchors, A, B):
    """Exit points ``A_ij = o_j + h_ij z_j`` on the (possibly tilted) columns and anchors
    ``B_ij = P + R_e b_ij`` on the (possibly rotated) cube [m], ``(8, 3)`` each, from the body
    frames of :func:`body_frames` (``heights (8,)``, ``anchors (8, 3)`` [m])."""
    for c in range(8):
        j = c // 2
        for k in range(3):
            A[c, k] = origins[j, k] + heights[c] * rotations[j, k, 2]
            B[c, k] = origins[EE, k] + (rotations[EE, k, 0] * anchors[c, 0]
                                        + rotations[EE, k, 1] * anchors[c, 1]
                                        + rotations[EE, k, 2] * anchors[c, 2])


@_jit
def cable_tensions_feedback(A, B, P, P_cmd, t_ff, prev_error, has_prev, gains, t_min, t_max,
                            t, u, error):
    """The cable controller: ``t = clip(t_ff + clip(K e + D ė, ±F), t_min, t_max)`` [N] with
    the length error ``e = ‖A − B‖ − ‖A − (B − P + P_cmd)‖`` [m] (commanded lengths from the
    actual exit points), ``ė = (e − prev_error) / dt`` (0 without ``has_prev``) and
    ``gains = (dt [s], K [N/m], D [N·s/m], F [N])``. Writes ``t (8,)``, the unit vectors
    ``u = (A − B) / ‖A − B‖ (8, 3)`` (from the cube towards the column) and ``error (8,)``."""
    dt, k_len, d_len, fb = gains[0], gains[1], gains[2], gains[3]
    for c in range(8):
        v0, v1, v2 = A[c, 0] - B[c, 0], A[c, 1] - B[c, 1], A[c, 2] - B[c, 2]
        length = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        u[c, 0], u[c, 1], u[c, 2] = v0 / length, v1 / length, v2 / length
        d0 = A[c, 0] - (B[c, 0] - P[0] + P_cmd[0])
        d1 = A[c, 1] - (B[c, 1] - P[1] + P_cmd[1])
        d2 = A[c, 2] - (B[c, 2] - P[2] + P_cmd[2])
        e = length - math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        rate = (e - prev_error[c]) / dt if has_prev else 0.0
        error[c] = e
        feedback = min(max(k_len * e + d_len * rate, -fb), fb)
        t[c] = min(max(t_ff[c] + feedback, t_min), t_max)


@_jit
def _add_force_at(force, torque, b, com, fx, fy, fz, p):
    """Add the force ``(fx, fy, fz)`` [N] acting at the point ``p (3,)`` [m] to body ``b``'s net
    force and its torque about the centre of mass ``com (3,)`` [N·m]."""
    r0, r1, r2 = p[0] - com[0], p[1] - com[1], p[2] - com[2]
    force[b, 0] += fx
    force[b, 1] += fy
    force[b, 2] += fz
    torque[b, 0] += r1 * fz - r2 * fy
    torque[b, 1] += r2 * fx - r0 * fz
    torque[b, 2] += r0 * fy - r1 * fx


@_jit
def cable_wrenches(A, B, com_poses, t, u, force, torque):
    """Net cable force ``(5, 3)`` [N] and torque about each body's centre of mass ``(5, 3)``
    [N·m]: cable ``c`` pulls its base at ``A_c`` with ``−t_c u_c`` and the cube with
    ``t_c u_c`` through the cube's centre (the model's end-effector is a point that does not
    turn, :mod:`mcdpr_gym.sim.mcdpr`; the cable's direction is that of its anchor ``B_c``). The
    same wrenches as the 8 point forces on the bases and the 8 forces at the cube's centre."""
    force[:] = 0.0
    torque[:] = 0.0
    for c in range(8):
        fx, fy, fz = t[c] * u[c, 0], t[c] * u[c, 1], t[c] * u[c, 2]
        _add_force_at(force, torque, EE, com_poses[EE], fx, fy, fz, com_poses[EE])
        _add_force_at(force, torque, c // 2, com_poses[c // 2], -fx, -fy, -fz, A[c])


@_jit
def substep_cable_wrenches(com_poses, com_offsets, heights, anchors, P_from, P_to, s, t_ff,
                           prev_error, has_prev, gains, t_min, t_max, origins, rotations, A, B,
                           t, u, error, force, torque):
    """One physics step of the cable controller: body frames (:func:`body_frames`), cable end
    points (:func:`cable_end_points`), tensions towards ``P_cmd = P_from + s (P_to − P_from)``
    [m] (:func:`cable_tensions_feedback`) and the net wrench on each body
    (:func:`cable_wrenches`); every output array is written."""
    body_frames(com_poses, com_offsets, origins, rotations)
    cable_end_points(origins, rotations, heights, anchors, A, B)
    P_cmd = np.empty(3)
    for k in range(3):
        P_cmd[k] = P_from[k] + s * (P_to[k] - P_from[k])
    cable_tensions_feedback(A, B, origins[EE], P_cmd, t_ff, prev_error, has_prev, gains, t_min,
                            t_max, t, u, error)
    cable_wrenches(A, B, com_poses, t, u, force, torque)


@_jit
def base_poses_from_frames(origins, rotations, out):
    """Base poses ``(4, 3)``: frame origin x, y [m] and yaw ``atan2(R_10, R_00)`` [rad]."""
    for j in range(4):
        out[j, 0], out[j, 1] = origins[j, 0], origins[j, 1]
        out[j, 2] = math.atan2(rotations[j, 1, 0], rotations[j, 0, 0])


@_jit
def model_state(bases, P, heights, anchors, contacts, com, base_weight, t_min, t_max, a, l,
                length, u, c0, C):
    """The model at base poses ``bases (4, 3)`` [m, rad] and the cube at ``P (3,)`` [m]: the
    cable state (eq. 1; writes ``a, l, u (8, 3)``, ``length (8,)``), the tipping coefficients
    (eq. 12–13; ``c0 (4, 3)`` [N·m], ``C (4, 3, 2)`` [m]) and returns ``(γ_k, γ_s)`` (eq. 10–11
    and 14) (:func:`mcdpr_gym.model.indices.cable_state`, :func:`mcdpr_gym.envs.core.indices`)."""
    cable_state_eq1(bases, P, heights, anchors, a, l, length, u)
    tipping_coefficients_eq12_13(bases, a, u, contacts, com, base_weight, c0, C)
    return gamma_k_eq10_11(u), gamma_s_eq14(c0, C, t_min, t_max)


# ---------------------------------------------------------------------------------------------
# A small dense simplex: the two LPs of mcdpr_gym.model.statics.upright_tensions
# ---------------------------------------------------------------------------------------------


@_jit
def _dot(a, b):
    """``aᵀb`` of two vectors (a loop: no BLAS for tiny vectors)."""
    s = 0.0
    for k in range(a.shape[0]):
        s += a[k] * b[k]
    return s


@_jit
def _pivot(T, basis, r, c):
    """Gauss–Jordan pivot of the tableau ``T`` on row ``r``, column ``c``."""
    inv = 1.0 / T[r, c]
    for k in range(T.shape[1]):
        T[r, k] *= inv
    for i in range(T.shape[0]):
        if i != r and T[i, c] != 0.0:
            g = T[i, c]
            for k in range(T.shape[1]):
                T[i, k] -= g * T[r, k]
    basis[r] = c


@_jit
def _simplex_phase(T, basis, n_enter):
    """Minimise the objective in ``T``'s last row (reduced costs, ``−value`` in the corner)
    over columns ``< n_enter`` by Bland's rule (no cycling); False after
    :data:`LP_MAX_PIVOTS` pivots or an unbounded direction."""
    m = T.shape[0] - 1
    rhs = T.shape[1] - 1
    for _ in range(LP_MAX_PIVOTS):
        c = -1
        for k in range(n_enter):
            if T[m, k] < -LP_TOL:
                c = k
                break
        if c < 0:
            return True
        r, best = -1, np.inf
        for i in range(m):
            if T[i, c] > LP_TOL:
                ratio = T[i, rhs] / T[i, c]
                if ratio < best - LP_TOL or (ratio <= best + LP_TOL and r >= 0
                                             and basis[i] < basis[r]):
                    r, best = i, ratio
        if r < 0:
            return False
        _pivot(T, basis, r, c)
    return False


@_jit
def _constraint_rows(G, h, Aeq, beq, lo, hi):
    """The constraints on ``y = x − lo ≥ 0``: rows ``(m, n)`` and right-hand sides ``(m,)``,
    first the ``G`` rows and one row per finite upper bound (``≤``), then the equalities; and
    the number of ``≤`` rows."""
    n = lo.shape[0]
    n_hi = 0
    for k in range(n):
        if hi[k] < np.inf:
            n_hi += 1
    m_ub = G.shape[0] + n_hi
    rows = np.zeros((m_ub + Aeq.shape[0], n))
    b = np.empty(m_ub + Aeq.shape[0])
    for i in range(G.shape[0]):
        rows[i] = G[i]
        b[i] = h[i] - _dot(G[i], lo)
    r = G.shape[0]
    for k in range(n):
        if hi[k] < np.inf:
            rows[r, k] = 1.0
            b[r] = hi[k] - lo[k]
            r += 1
    for i in range(Aeq.shape[0]):
        rows[m_ub + i] = Aeq[i]
        b[m_ub + i] = beq[i] - _dot(Aeq[i], lo)
    return rows, b, m_ub


@_jit
def _phase1_tableau(rows, b, m_ub):
    """Tableau ``(m + 1, n + m_ub + n_art + 1)`` of ``rows y (+ slacks) = b`` with ``b ≥ 0``
    (rows of negative ``b`` negated), an artificial variable on every equality and negated row,
    and the phase-1 objective (their sum) in the last row; and the basis ``(m,)``."""
    m, n = rows.shape
    n_art = 0
    for i in range(m):
        if i >= m_ub or b[i] < 0.0:
            n_art += 1
    n_all = n + m_ub + n_art
    T = np.zeros((m + 1, n_all + 1))
    basis = np.empty(m, dtype=np.int64)
    a = n + m_ub
    for i in range(m):
        sign = -1.0 if b[i] < 0.0 else 1.0
        T[i, :n] = sign * rows[i]
        T[i, n_all] = sign * b[i]
        if i < m_ub:
            T[i, n + i] = sign
        if i >= m_ub or sign < 0.0:
            T[i, a] = 1.0
            basis[i] = a
            a += 1
            T[m] -= T[i]
            T[m, basis[i]] += 1.0
        else:
            basis[i] = n + i
    return T, basis


@_jit
def simplex_bounded(cost, G, h, Aeq, beq, lo, hi, x):
    """``min costᵀx`` subject to ``G x ≤ h``, ``Aeq x = beq`` and ``lo ≤ x ≤ hi`` (``lo``
    finite, ``hi`` may be ``inf``): two-phase dense tableau simplex with Bland's rule, for the
    few-variable LPs of the feed-forward. Writes ``x (n,)``; returns :data:`LP_OK`,
    :data:`LP_INFEASIBLE` or :data:`LP_FAILED`."""
    n = cost.shape[0]
    rows, b, m_ub = _constraint_rows(G, h, Aeq, beq, lo, hi)
    T, basis = _phase1_tableau(rows, b, m_ub)
    m, rhs, n_real = rows.shape[0], T.shape[1] - 1, n + m_ub
    if not _simplex_phase(T, basis, n_real):
        return LP_FAILED
    if T[m, rhs] < -1e-7 * max(1.0, np.max(np.abs(b))):
        return LP_INFEASIBLE
    for i in range(m):  # drive the artificials left at zero out of the basis
        if basis[i] >= n_real:
            for k in range(n_real):
                if abs(T[i, k]) > LP_TOL:
                    _pivot(T, basis, i, k)
                    break
    T[m] = 0.0
    T[m, :n] = cost
    for i in range(m):
        if basis[i] < n and cost[basis[i]] != 0.0:
            T[m] -= cost[basis[i]] * T[i]
    T[m, n_real:rhs] = 0.0  # artificials never re-enter
    if not _simplex_phase(T, basis, n_real):
        return LP_FAILED
    x[:] = lo
    for i in range(m):
        if basis[i] < n:
            x[basis[i]] += T[i, rhs]
    return LP_OK


@_jit
def _tip_rows(C, G):
    """The 12 tipping rows ``C t`` of eq. 12–13 into ``G[:12, :8]``."""
    for j in range(4):
        for n in range(3):
            G[3 * j + n, 2 * j] = C[j, n, 0]
            G[3 * j + n, 2 * j + 1] = C[j, n, 1]


@_jit
def max_margin_lp(u, c0, C, f, t_min, t_max, target, t):
    """LP 1 of :func:`mcdpr_gym.model.statics.upright_tensions`: the largest ``m ≤ target``
    [N·m] with tensions ``t ∈ [t_min, t_max]`` [N] in equilibrium (``W t = f``) and every
    tipping moment ``c0 + C t ≤ −m``; writes those tensions into ``t (8,)`` and returns ``m``
    (``-inf`` when no tensions hold the end-effector)."""
    G = np.zeros((12, 9))
    _tip_rows(C, G)
    G[:, 8] = 1.0
    h = -c0.reshape(12)
    Aeq = np.zeros((3, 9))
    Aeq[:, :8] = u.T
    cost = np.zeros(9)
    cost[8] = -1.0
    lo, hi = np.full(9, t_min), np.full(9, t_max)
    lo[8], hi[8] = MARGIN_FLOOR, target
    x = np.empty(9)
    if simplex_bounded(cost, G, h, Aeq, f, lo, hi, x) != LP_OK:
        return -np.inf
    t[:] = x[:8]
    return x[8]


@_jit
def closest_upright_lp(u, c0, C, f, t_min, t_max, t_ref, m, t):
    """LP 2 of :func:`mcdpr_gym.model.statics.upright_tensions`: tensions ``t ∈ [t_min,
    t_max]`` [N] in equilibrium with every tipping moment ``≤ −m`` [N·m], the closest to
    ``t_ref (8,)`` in the L1 norm; writes them into ``t (8,)`` and returns whether they exist."""
    G = np.zeros((28, 16))
    _tip_rows(C, G)
    h = np.empty(28)
    h[:12] = -c0.reshape(12) - m
    for c in range(8):  # |t − t_ref| ≤ e
        G[12 + c, c], G[12 + c, 8 + c] = 1.0, -1.0
        G[20 + c, c], G[20 + c, 8 + c] = -1.0, -1.0
        h[12 + c], h[20 + c] = t_ref[c], -t_ref[c]
    Aeq = np.zeros((3, 16))
    Aeq[:, :8] = u.T
    cost = np.zeros(16)
    cost[8:] = 1.0
    lo, hi = np.zeros(16), np.full(16, np.inf)
    lo[:8], hi[:8] = t_min, t_max
    x = np.empty(16)
    if simplex_bounded(cost, G, h, Aeq, f, lo, hi, x) != LP_OK:
        return False
    t[:] = x[:8]
    return True


@_jit
def upright_tensions_lp(u, c0, C, f, t_min, t_max, t_ref, target, t):
    """:func:`mcdpr_gym.model.statics.upright_tensions` compiled: tensions ``t (8,)`` [N] in
    equilibrium within the bounds keeping every tipping moment ``≤ −m``, ``m = min(target, m*)``
    [N·m], the closest to ``t_ref`` (L1); returns ``m`` (``-inf`` and ``t_ref`` clipped when no
    tensions hold the end-effector). LP 2 is tried at ``m = target`` first: where it is feasible
    LP 1 would return ``target`` too, so one LP does."""
    m = target - 1e-9 * max(1.0, abs(target))
    if not closest_upright_lp(u, c0, C, f, t_min, t_max, t_ref, m, t):
        t_max_margin = np.empty(8)
        m = max_margin_lp(u, c0, C, f, t_min, t_max, target, t_max_margin)
        if m == -np.inf:
            for c in range(8):
                t[c] = min(max(t_ref[c], t_min), t_max)
            return m
        m -= 1e-9 * max(1.0, abs(m))
        if not closest_upright_lp(u, c0, C, f, t_min, t_max, t_ref, m, t):
            t[:] = t_max_margin
    for c in range(8):
        t[c] = min(max(t[c], t_min), t_max)
    return m


@_jit
def feedforward_tensions(bases, P, heights, anchors, contacts, com, base_weight, f, t_min,
                         t_max, ff_margin, t):
    """The cable controller's feed-forward at base poses ``bases (4, 3)`` [m, rad] and the
    commanded end-effector position ``P (3,)`` [m]: the closed form around the feasible tension
    polygons' centres where it keeps every base ``ff_margin`` [N·m] from tipping (Pott's method,
    :func:`mcdpr_gym.model.statics_kernels.closed_form_upright_eq7`), else the closest tensions
    to it that keep ``min(ff_margin, m*)`` (:func:`upright_tensions_lp`). Writes ``t (8,)`` [N];
    returns the margin kept (``ff_margin`` for the closed form; ``≤ 0``: the model sees no
    equilibrium without tipping) (:meth:`mcdpr_gym.sim.mcdpr.MCDPRSim.feedforward`)."""
    a, l, u = np.empty((8, 3)), np.empty((8, 3)), np.empty((8, 3))
    length, c0, C = np.empty(8), np.empty((4, 3)), np.empty((4, 3, 2))
    cable_state_eq1(bases, P, heights, anchors, a, l, length, u)
    tipping_coefficients_eq12_13(bases, a, u, contacts, com, base_weight, c0, C)
    t_ref = np.empty(8)
    if closed_form_upright_eq7(u, c0, C, f, t_min, t_max, ff_margin, t_ref):
        t[:] = t_ref
        return ff_margin
    return upright_tensions_lp(u, c0, C, f, t_min, t_max, t_ref, ff_margin, t)
