"""Compiled kernels of the tension distribution: the mirror of :mod:`mcdpr_gym.model.statics`'
closed form (:func:`~mcdpr_gym.model.statics.closed_form_tensions`, ``ftp_centres``,
``closed_form_upright``, ``batched_tensions``), which stays the reference (the oracle of
``tests/model/test_statics_kernels.py``).

Each per-state kernel works on one state's small arrays (``u (8, 3)``, ``c0 (4, 3)`` [N·m],
``C (4, 3, 2)`` [m], tensions ``(8,)`` [N]) and writes its results into arrays it is given, so
that other compiled code (the env step, PyBullet's cable forces) can call it without Python in
between; the ``*_batch`` drivers loop over a leading axis of ``N`` states. ``f`` is the wrench
the cables hold, ``f = −m_e g`` [N] (``-RobotConfig.ee_weight``), ``(3,)``.

Compiled lazily (on first call) and cached on disk, with the decorator and cache folder of
:mod:`mcdpr_gym.model.kernels`. Pass C-contiguous, writable float64 arrays: other layouts
compile (and cache) a second specialisation.
"""

from __future__ import annotations

import numpy as np

from mcdpr_gym.config import RobotConfig
from mcdpr_gym.model.kernels import MAX_VERTS, _jit, capacity_margin_eq7, ftp_polygon_eq14

PIVOT_TINY = 1e-300  # a 3×3 pivot below this counts as zero (the matrix is then singular)
CLOSED_FORM_ROUNDS = 6  # m − n + 1 clamping rounds for 8 cables and 3 forces
BOUND_TOL = 1e-9  # [N] a tension this far outside its bounds still counts as inside
DET_TINY = 1e-12  # |det(W_a W_aᵀ)| [-] below this: the active cables span no 3-D space
RESIDUAL_TOL = 1e-6  # equilibrium residual ‖W t − f‖ allowed, relative to max(1, max|f|)


@_jit
def solve_3x3(A, b, x):
    """Solve ``A x = b`` for ``A (3, 3)``, ``b (3,)`` by Gaussian elimination with partial
    pivoting (LAPACK's ``getrf``/``getrs`` order); writes ``x (3,)`` and returns ``det A``
    (0 and ``x = b`` when a pivot vanishes). ``A`` and ``b`` are left unchanged."""
    M = A.copy()
    y = b.copy()
    det = 1.0
    for c in range(3):
        p = c
        for r in range(c + 1, 3):
            if abs(M[r, c]) > abs(M[p, c]):
                p = r
        if abs(M[p, c]) < PIVOT_TINY:
            x[:] = b
            return 0.0
        if p != c:
            det = -det
            for k in range(3):
                M[c, k], M[p, k] = M[p, k], M[c, k]
            y[c], y[p] = y[p], y[c]
        det *= M[c, c]
        for r in range(c + 1, 3):
            g = M[r, c] / M[c, c]
            for k in range(c, 3):
                M[r, k] -= g * M[c, k]
            y[r] -= g * y[c]
    for c in range(2, -1, -1):
        s = y[c]
        for k in range(c + 1, 3):
            s -= M[c, k] * x[k]
        x[c] = s / M[c, c]
    return det


@_jit
def _pseudo_inverse_round(u, f, t_m, fixed, active, t):
    """One round of Pott's method: ``t_a = t_m + W_aᵀ (W_a W_aᵀ)⁻¹ (f − W t_ref)`` on the active
    cables, the fixed ones at their clamp; returns whether ``W_a W_aᵀ`` was invertible (when not,
    the identity stands in for it, as in the reference)."""
    A = np.zeros((3, 3))
    rhs = f.copy()
    for c in range(8):
        ref = t_m[c] if active[c] else fixed[c]
        for i in range(3):
            rhs[i] -= u[c, i] * ref
            if active[c]:
                for k in range(3):
                    A[i, k] += u[c, i] * u[c, k]
    y = np.empty(3)
    solvable = abs(solve_3x3(A, rhs, y)) > DET_TINY
    if not solvable:
        y[:] = rhs
    for c in range(8):
        t[c] = t_m[c] + (u[c, 0] * y[0] + u[c, 1] * y[1] + u[c, 2] * y[2]) if active[c] \
            else fixed[c]
    return solvable


@_jit
def closed_form_tensions_pott(u, f, t_ref, t_min, t_max, t):
    """Pott's improved closed-form tension distribution for one state (Pott 2013;
    :func:`mcdpr_gym.model.statics.closed_form_tensions`): ``t = t_ref + W⁺(f − W t_ref)`` with
    ``W = uᵀ``; while a tension leaves ``[t_min, t_max]`` [N], the worst is clamped to its bound
    and the rest recomputed. Writes the tensions ``t (8,)`` [N]; returns True when they are
    within bounds and in equilibrium (``‖W t − f‖`` below :data:`RESIDUAL_TOL`). Tipping is not
    considered."""
    active = np.ones(8, dtype=np.bool_)
    fixed = np.zeros(8)
    ok = False
    for _ in range(CLOSED_FORM_ROUNDS):
        solvable = _pseudo_inverse_round(u, f, t_ref, fixed, active, t)
        worst, worst_v = 0, -np.inf
        for c in range(8):
            v = max(t_min - t[c], t[c] - t_max) if active[c] else -np.inf
            if v > worst_v:
                worst, worst_v = c, v
        if solvable and worst_v <= BOUND_TOL:
            ok = True
            break
        if not solvable:
            break
        fixed[worst] = min(max(t[worst], t_min), t_max)
        active[worst] = False
    return ok and equilibrium_residual(u, f, t) < RESIDUAL_TOL * max(1.0, np.max(np.abs(f)))


@_jit
def equilibrium_residual(u, f, t):
    """``‖W t − f‖`` [N] with ``W = uᵀ``: how far tensions ``t (8,)`` are from holding ``f``."""
    s = 0.0
    for i in range(3):
        r = -f[i]
        for c in range(8):
            r += u[c, i] * t[c]
        s += r * r
    return np.sqrt(s)


@_jit
def ftp_centres_eq14(c0, C, t_min, t_max, centre):
    """Vertex centroid [N] of each base's feasible tension polygon ``F_j`` (eq. 14's polygons),
    written as tensions ``centre (8,)``; a base with an empty polygon gets the mid tension
    (:func:`mcdpr_gym.model.statics.ftp_centres`)."""
    V = np.empty((MAX_VERTS, 2))
    for j in range(4):
        k = ftp_polygon_eq14(c0[j], C[j], t_min, t_max, V)
        if k == 0:
            centre[2 * j] = centre[2 * j + 1] = 0.5 * (t_min + t_max)
            continue
        s0, s1 = 0.0, 0.0
        for v in range(k):
            s0 += V[v, 0]
            s1 += V[v, 1]
        centre[2 * j], centre[2 * j + 1] = s0 / k, s1 / k


@_jit
def upright_eq12_13(c0, C, t, min_margin):
    """Eq. 12–13: every tipping moment ``c0[j, n] + C[j, n]·(t_0j, t_1j)`` [N·m] is below
    ``−min_margin`` for tensions ``t (8,)`` [N]."""
    for j in range(4):
        for n in range(3):
            if not c0[j, n] + C[j, n, 0] * t[2 * j] + C[j, n, 1] * t[2 * j + 1] < -min_margin:
                return False
    return True


@_jit
def closed_form_upright_eq7(u, c0, C, f, t_min, t_max, min_margin, t):
    """Closed-form tensions around the centres of the feasible tension polygons, written into
    ``t (8,)`` [N]; True when they are in equilibrium, within bounds and keep every tipping
    moment below ``−min_margin`` [N·m] (a sufficient test of eq. 7;
    :func:`mcdpr_gym.model.statics.closed_form_upright`)."""
    centre = np.empty(8)
    ftp_centres_eq14(c0, C, t_min, t_max, centre)
    ok = closed_form_tensions_pott(u, f, centre, t_min, t_max, t)
    return ok and upright_eq12_13(c0, C, t, min_margin)


@_jit
def tensions_eq7(u, c0, C, f, t_min, t_max, t):
    """Tensions ``t (8,)`` [N] (closed form around the polygon centres, clipped to the bounds)
    and the exact eq. 7 verdict: True iff equilibrium tensions exist with no base tipping — the
    closed form's own test, or where it fails the capacity margin of
    :func:`mcdpr_gym.model.kernels.capacity_margin_eq7` (one state of
    :func:`mcdpr_gym.model.statics.batched_tensions`). Where only the capacity test passes, the
    tensions are not in equilibrium."""
    ok = closed_form_upright_eq7(u, c0, C, f, t_min, t_max, 0.0, t)
    if not ok:
        ok = capacity_margin_eq7(u, c0, C, t_min, t_max, f) > 0.0
    for c in range(8):
        t[c] = min(max(t[c], t_min), t_max)
    return ok


# ---------------------------------------------------------------------------------------------
# Batch drivers over a leading axis of N states
# ---------------------------------------------------------------------------------------------


@_jit
def closed_form_tensions_batch(u, f, t_ref, t_min, t_max):
    """:func:`closed_form_tensions_pott` for ``u (N, 8, 3)``, ``t_ref (N, 8)`` [N]: tensions
    ``(N, 8)`` [N] and ``ok (N,)``."""
    n = u.shape[0]
    t, ok = np.empty((n, 8)), np.empty(n, dtype=np.bool_)
    for r in range(n):
        ok[r] = closed_form_tensions_pott(u[r], f, t_ref[r], t_min, t_max, t[r])
    return t, ok


@_jit
def ftp_centres_batch(c0, C, t_min, t_max):
    """:func:`ftp_centres_eq14` for ``c0 (N, 4, 3)``, ``C (N, 4, 3, 2)``: ``(N, 8)`` [N]."""
    out = np.empty((c0.shape[0], 8))
    for r in range(c0.shape[0]):
        ftp_centres_eq14(c0[r], C[r], t_min, t_max, out[r])
    return out


@_jit
def closed_form_upright_batch(u, c0, C, f, t_min, t_max, min_margin):
    """:func:`closed_form_upright_eq7` for ``N`` states: tensions ``(N, 8)`` [N], ``ok (N,)``."""
    n = u.shape[0]
    t, ok = np.empty((n, 8)), np.empty(n, dtype=np.bool_)
    for r in range(n):
        ok[r] = closed_form_upright_eq7(u[r], c0[r], C[r], f, t_min, t_max, min_margin, t[r])
    return t, ok


@_jit
def tensions_eq7_batch(u, c0, C, f, t_min, t_max):
    """:func:`tensions_eq7` for ``N`` states: tensions ``(N, 8)`` [N] and the eq. 7 verdict
    ``(N,)`` (:func:`mcdpr_gym.model.statics.batched_tensions`)."""
    n = u.shape[0]
    t, ok = np.empty((n, 8)), np.empty(n, dtype=np.bool_)
    for r in range(n):
        ok[r] = tensions_eq7(u[r], c0[r], C[r], f, t_min, t_max, t[r])
    return t, ok


def batched_tensions(u: np.ndarray, c0: np.ndarray, C: np.ndarray, robot: RobotConfig
                     ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mcdpr_gym.model.statics.batched_tensions` on the kernels, for any leading axes:
    ``u (..., 8, 3)``, ``c0 (..., 4, 3)``, ``C (..., 4, 3, 2)`` → tensions ``(..., 8)`` [N] and
    the eq. 7 verdict ``(...)``."""
    lead = np.shape(u)[:-2]
    u2 = np.ascontiguousarray(np.reshape(u, (-1, 8, 3)), dtype=float)
    c02 = np.ascontiguousarray(np.reshape(np.broadcast_to(c0, lead + (4, 3)), (-1, 4, 3)),
                               dtype=float)
    C2 = np.ascontiguousarray(np.reshape(np.broadcast_to(C, lead + (4, 3, 2)), (-1, 4, 3, 2)),
                              dtype=float)
    f = np.ascontiguousarray(-robot.ee_weight, dtype=float)
    t, ok = tensions_eq7_batch(u2, c02, C2, f, float(robot.t_min), float(robot.t_max))
    return t.reshape(lead + (8,)), ok.reshape(lead)
