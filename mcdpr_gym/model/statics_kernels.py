"""Compiled kernels of the tension distribution: the mirror of :mod:`mcdpr_gym.model.statics`'
closed form (:func:`~mcdpr_gym.model.statics.closed_form_tensions`, ``ftp_centres``,
``closed_form_upright``, ``batched_tensions``), which stays the reference (the oracle of
``tests/model/test_statics_kernels.py``).

Each per-state kernel works on one state's small arrays (``u (8, 3)``, ``c0 (4, 3)`` [N·m],
``C (4, 3, 2)`` [m], tensions ``(8,)`` [N]) and writes its results into arrays it is given, so
that other compiled code (the env step, PyBullet's cable forces) can call it without Python in
between; the ``*_batch`` drivers loop over a leading axis of ``N`` states. ``f`` is the wrench
the cables hold, ``f = −m_e g`` [N] (``-RobotConfig.ee_weight``), ``(3,)``.

Which for what: :func:`closed_form_upright_eq7` — tensions in equilibrium within bounds that keep
every base ``min_margin`` [N·m] from tipping, when the closed form finds them (a feed-forward);
:func:`feasible_tensions_pocs` — such tensions (1e-9 inside) by alternating projections where the
closed form misses, or no answer; :func:`tensions_eq7` — the envs' tensions and the exact eq. 7
verdict (:func:`mcdpr_gym.model.statics.batched_tensions`).

Compiled lazily (on first call) and cached on disk, with the decorator and cache folder of
:mod:`mcdpr_gym.model.kernels`. Pass C-contiguous, writable float64 arrays: other layouts
compile (and cache) a second specialisation.
"""

from __future__ import annotations

import numpy as np

from mcdpr_gym.config import RobotConfig
from mcdpr_gym.model.kernels import (
    MAX_VERTS,
    _jit,
    capacity_margin_eq7,
    ftp_polygon_eq14,
    gram_eigvals,
)

PIVOT_TINY = 1e-300  # a 3×3 pivot below this counts as zero (the matrix is then singular)
CLOSED_FORM_ROUNDS = 6  # m − n + 1 clamping rounds for 8 cables and 3 forces
BOUND_TOL = 1e-9  # [N] a tension this far outside its bounds still counts as inside
DET_TINY = 1e-12  # |det(W_a W_aᵀ)| [-] below this: the active cables span no 3-D space
RESIDUAL_TOL = 1e-6  # equilibrium residual ‖W t − f‖ allowed, relative to max(1, max|f|)
RANK_TOL = 1e-9  # λ_min(JᵀJ) [-] at or below this: J is rank-deficient (as capacity_margin_eq7)
POCS_ITERS = 30  # alternating projections tried before the exact capacity test
POCS_SHRINK = 0.05  # [N] and [N·m]: the polygons the projections aim at are shrunk by this
STRICT = 1e-9  # [N], [N·m]: a certificate keeps every bound and tipping moment this far inside


@_jit
def solve_3x3(a00, a01, a02, a10, a11, a12, a20, a21, a22, b0, b1, b2):
    """Solve ``A x = b`` for a 3×3 ``A`` (row by row) by Gaussian elimination with partial
    pivoting (LAPACK's ``getrf``/``getrs`` order), on scalars; returns ``(det A, x0, x1, x2)``,
    ``(0, b0, b1, b2)`` when a pivot vanishes."""
    det = 1.0
    # column 0: the row with the largest |a_r0| first
    if abs(a10) > abs(a00) and abs(a10) >= abs(a20):
        a00, a01, a02, b0, a10, a11, a12, b1 = a10, a11, a12, b1, a00, a01, a02, b0
        det = -det
    elif abs(a20) > abs(a00) and abs(a20) > abs(a10):
        a00, a01, a02, b0, a20, a21, a22, b2 = a20, a21, a22, b2, a00, a01, a02, b0
        det = -det
    if abs(a00) < PIVOT_TINY:
        return 0.0, b0, b1, b2
    g1, g2 = a10 / a00, a20 / a00
    a11, a12, b1 = a11 - g1 * a01, a12 - g1 * a02, b1 - g1 * b0
    a21, a22, b2 = a21 - g2 * a01, a22 - g2 * a02, b2 - g2 * b0
    if abs(a21) > abs(a11):  # column 1
        a11, a12, b1, a21, a22, b2 = a21, a22, b2, a11, a12, b1
        det = -det
    if abs(a11) < PIVOT_TINY:
        return 0.0, b0, b1, b2
    g = a21 / a11
    a22, b2 = a22 - g * a12, b2 - g * b1
    if abs(a22) < PIVOT_TINY:
        return 0.0, b0, b1, b2
    x2 = b2 / a22
    x1 = (b1 - a12 * x2) / a11
    x0 = (b0 - a01 * x1 - a02 * x2) / a00
    return det * a00 * a11 * a22, x0, x1, x2


@_jit
def _pseudo_inverse_round(u, f, t_m, fixed, active, t):
    """One round of Pott's method: ``t_a = t_m + W_aᵀ (W_a W_aᵀ)⁻¹ (f − W t_ref)`` on the active
    cables, the fixed ones at their clamp; returns whether ``W_a W_aᵀ`` was invertible (when not,
    the identity stands in for it, as in the reference)."""
    a00 = a01 = a02 = a11 = a12 = a22 = 0.0
    r0, r1, r2 = f[0], f[1], f[2]
    for c in range(8):
        ux, uy, uz = u[c, 0], u[c, 1], u[c, 2]
        ref = t_m[c] if active[c] else fixed[c]
        r0, r1, r2 = r0 - ux * ref, r1 - uy * ref, r2 - uz * ref
        if active[c]:
            a00, a01, a02 = a00 + ux * ux, a01 + ux * uy, a02 + ux * uz
            a11, a12, a22 = a11 + uy * uy, a12 + uy * uz, a22 + uz * uz
    det, y0, y1, y2 = solve_3x3(a00, a01, a02, a01, a11, a12, a02, a12, a22, r0, r1, r2)
    solvable = abs(det) > DET_TINY
    if not solvable:
        y0, y1, y2 = r0, r1, r2
    for c in range(8):
        t[c] = t_m[c] + (u[c, 0] * y0 + u[c, 1] * y1 + u[c, 2] * y2) if active[c] else fixed[c]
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
def ftp_polygons_eq14(c0, C, t_min, t_max, V, k):
    """The four feasible tension polygons ``F_j`` (eq. 14) into ``V (4, MAX_VERTS, 2)`` [N] with
    their vertex counts ``k (4,)`` (:func:`mcdpr_gym.model.kernels.ftp_polygon_eq14`)."""
    for j in range(4):
        k[j] = ftp_polygon_eq14(c0[j], C[j], t_min, t_max, V[j])


@_jit
def centres_of_polygons(V, k, t_min, t_max, centre):
    """Vertex centroid [N] of each polygon ``V[j, :k[j]]``, written as tensions ``centre (8,)``;
    an empty polygon gives the mid tension."""
    for j in range(4):
        if k[j] == 0:
            centre[2 * j] = centre[2 * j + 1] = 0.5 * (t_min + t_max)
            continue
        s0, s1 = 0.0, 0.0
        for v in range(k[j]):
            s0 += V[j, v, 0]
            s1 += V[j, v, 1]
        centre[2 * j], centre[2 * j + 1] = s0 / k[j], s1 / k[j]


@_jit
def ftp_centres_eq14(c0, C, t_min, t_max, centre):
    """Vertex centroid [N] of each base's feasible tension polygon ``F_j`` (eq. 14's polygons),
    written as tensions ``centre (8,)``; a base with an empty polygon gets the mid tension
    (:func:`mcdpr_gym.model.statics.ftp_centres`)."""
    V, k = np.empty((4, MAX_VERTS, 2)), np.empty(4, dtype=np.int64)
    ftp_polygons_eq14(c0, C, t_min, t_max, V, k)
    centres_of_polygons(V, k, t_min, t_max, centre)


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
    V, k = np.empty((4, MAX_VERTS, 2)), np.empty(4, dtype=np.int64)
    ftp_polygons_eq14(c0, C, t_min, t_max, V, k)
    return closed_form_upright_of_polygons(u, c0, C, f, t_min, t_max, min_margin, V, k, t)


@_jit
def closed_form_upright_of_polygons(u, c0, C, f, t_min, t_max, min_margin, V, k, t):
    """:func:`closed_form_upright_eq7` with the polygons ``V, k`` of :func:`ftp_polygons_eq14`
    already built."""
    centre = np.empty(8)
    centres_of_polygons(V, k, t_min, t_max, centre)
    ok = closed_form_tensions_pott(u, f, centre, t_min, t_max, t)
    return ok and upright_eq12_13(c0, C, t, min_margin)


@_jit
def inverse_3x3(A, out):
    """``out = A⁻¹`` for a 3×3 ``A`` by its adjugate; returns ``det A`` (``out`` unset when it is
    0)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    if det == 0.0:
        return det
    inv = 1.0 / det
    out[0, 0], out[1, 0], out[2, 0] = c00 * inv, c01 * inv, c02 * inv
    out[0, 1] = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) * inv
    out[1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) * inv
    out[2, 1] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) * inv
    out[0, 2] = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) * inv
    out[1, 2] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) * inv
    out[2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) * inv
    return det


@_jit
def project_polygon(x, y, V, k):
    """The point of the convex polygon ``V[:k]`` (counter-clockwise) closest to ``(x, y)``
    (itself when inside)."""
    inside = True
    for i in range(k):
        nxt = i + 1 if i + 1 < k else 0
        ex, ey = V[nxt, 0] - V[i, 0], V[nxt, 1] - V[i, 1]
        if ex * (y - V[i, 1]) - ey * (x - V[i, 0]) < 0.0:
            inside = False
            break
    if inside:
        return x, y
    bx, by, best = x, y, np.inf
    for i in range(k):
        nxt = i + 1 if i + 1 < k else 0
        ex, ey = V[nxt, 0] - V[i, 0], V[nxt, 1] - V[i, 1]
        ll = ex * ex + ey * ey
        s = ((x - V[i, 0]) * ex + (y - V[i, 1]) * ey) / ll if ll > 0.0 else 0.0
        s = min(max(s, 0.0), 1.0)
        px, py = V[i, 0] + s * ex, V[i, 1] + s * ey
        d = (px - x) * (px - x) + (py - y) * (py - y)
        if d < best:
            bx, by, best = px, py, d
    return bx, by


@_jit
def strictly_feasible_eq7(c0, C, t_min, t_max, t):
    """Tensions ``t (8,)`` [N] keep every bound and every tipping moment (eq. 12–13) at least
    :data:`STRICT` inside."""
    for c in range(8):
        if not (t_min + STRICT < t[c] < t_max - STRICT):
            return False
    return upright_eq12_13(c0, C, t, STRICT)


@_jit
def shrunk_polygons_eq14(c0, C, t_min, t_max, shrink, V, k):
    """The feasible tension polygons (eq. 14) with every bound and tipping moment tightened by
    ``shrink`` [N, N·m], into ``V (4, MAX_VERTS, 2)`` and ``k (4,)``; False when one is empty."""
    c0s = np.empty(3)
    for j in range(4):
        for n in range(3):
            c0s[n] = c0[j, n] + shrink
        k[j] = ftp_polygon_eq14(c0s, C[j], t_min + shrink, t_max - shrink, V[j])
        if k[j] == 0:
            return False
    return True


@_jit
def gram_inverse(u, Ainv):
    """``(W Wᵀ)⁻¹ = (JᵀJ)⁻¹`` into ``Ainv (3, 3)``; returns ``det(JᵀJ)``."""
    A = np.zeros((3, 3))
    for c in range(8):
        for i in range(3):
            for m in range(3):
                A[i, m] += u[c, i] * u[c, m]
    return inverse_3x3(A, Ainv)


@_jit
def project_equilibrium(u, Ainv, f, t):
    """``t += Wᵀ (W Wᵀ)⁻¹ (f − W t)``: the closest tensions ``t (8,)`` [N] that hold ``f``."""
    r0, r1, r2 = f[0], f[1], f[2]
    for c in range(8):
        r0, r1, r2 = r0 - u[c, 0] * t[c], r1 - u[c, 1] * t[c], r2 - u[c, 2] * t[c]
    y0 = Ainv[0, 0] * r0 + Ainv[0, 1] * r1 + Ainv[0, 2] * r2
    y1 = Ainv[1, 0] * r0 + Ainv[1, 1] * r1 + Ainv[1, 2] * r2
    y2 = Ainv[2, 0] * r0 + Ainv[2, 1] * r1 + Ainv[2, 2] * r2
    for c in range(8):
        t[c] += u[c, 0] * y0 + u[c, 1] * y1 + u[c, 2] * y2


@_jit
def feasible_tensions_pocs(u, c0, C, f, t_min, t_max, t):
    """A certificate of eq. 7 by alternating projections (POCS) between the equilibrium
    ``{t : W t = f}`` and the product of the feasible tension polygons shrunk by
    :data:`POCS_SHRINK`, from their centres, at most :data:`POCS_ITERS` rounds. True when an
    equilibrium point (written into ``t (8,)`` [N]) keeps every bound and tipping moment
    :data:`STRICT` inside: then eq. 7 holds. False says nothing (use
    :func:`~mcdpr_gym.model.kernels.capacity_margin_eq7`). A rank-deficient ``J`` (λ_min ≤
    :data:`RANK_TOL`) is never certified, as the exact test calls it infeasible."""
    if not gram_eigvals(u)[0] > RANK_TOL:
        return False
    V, k = np.empty((4, MAX_VERTS, 2)), np.empty(4, dtype=np.int64)
    Ainv = np.empty((3, 3))
    if not shrunk_polygons_eq14(c0, C, t_min, t_max, POCS_SHRINK, V, k) or \
            gram_inverse(u, Ainv) == 0.0:
        return False
    return pocs_rounds_eq7(u, Ainv, c0, C, f, t_min, t_max, V, k, t)


@_jit
def pocs_rounds_eq7(u, Ainv, c0, C, f, t_min, t_max, V, k, t):
    """The rounds of :func:`feasible_tensions_pocs` once the shrunk polygons ``V, k`` and
    ``Ainv = (W Wᵀ)⁻¹`` are built: from the polygons' centres, at most :data:`POCS_ITERS`
    projections onto the equilibrium and back onto the polygons; True as soon as the tensions
    ``t (8,)`` [N] keep every bound and tipping moment :data:`STRICT` inside."""
    centres_of_polygons(V, k, t_min, t_max, t)
    for _ in range(POCS_ITERS):
        project_equilibrium(u, Ainv, f, t)
        if strictly_feasible_eq7(c0, C, t_min, t_max, t):
            return True
        for j in range(4):  # onto the shrunk polygons
            t[2 * j], t[2 * j + 1] = project_polygon(t[2 * j], t[2 * j + 1], V[j], k[j])
    return False


@_jit
def tensions_eq7(u, c0, C, f, t_min, t_max, t):
    """Tensions ``t (8,)`` [N] (closed form around the polygon centres, clipped to the bounds)
    and the exact eq. 7 verdict: True iff equilibrium tensions exist with no base tipping — the
    closed form's own test, or where it fails the capacity margin of
    :func:`mcdpr_gym.model.kernels.capacity_margin_eq7` (one state of
    :func:`mcdpr_gym.model.statics.batched_tensions`). Where only the capacity test passes, the
    tensions are not in equilibrium.

    Between the two, :func:`feasible_tensions_pocs` certifies most states the closed form misses
    at a tenth of the capacity test's cost; it only says yes where eq. 7 holds with every
    moment :data:`STRICT` inside, so the verdict is the reference's but within ~1e-9 of the
    boundary."""
    V, k = np.empty((4, MAX_VERTS, 2)), np.empty(4, dtype=np.int64)
    ftp_polygons_eq14(c0, C, t_min, t_max, V, k)
    return tensions_of_polygons_eq7(u, c0, C, f, t_min, t_max, V, k, t)


@_jit
def tensions_of_polygons_eq7(u, c0, C, f, t_min, t_max, V, k, t):
    """:func:`tensions_eq7` with the polygons ``V, k`` of :func:`ftp_polygons_eq14` already
    built (the env step shares them with γ_s)."""
    ok = closed_form_upright_of_polygons(u, c0, C, f, t_min, t_max, 0.0, V, k, t)
    if not ok:
        ok = feasible_tensions_pocs(u, c0, C, f, t_min, t_max, np.empty(8)) or \
            capacity_margin_eq7(u, c0, C, t_min, t_max, f) > 0.0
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
def feasible_tensions_pocs_batch(u, c0, C, f, t_min, t_max):
    """:func:`feasible_tensions_pocs` for ``N`` states: tensions ``(N, 8)`` [N], certified
    ``(N,)``."""
    n = u.shape[0]
    t, ok = np.empty((n, 8)), np.empty(n, dtype=np.bool_)
    for r in range(n):
        ok[r] = feasible_tensions_pocs(u[r], c0[r], C[r], f, t_min, t_max, t[r])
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
