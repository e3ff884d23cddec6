"""Tipping of the bases (paper eq. 12–13) and the feasible tension polygon, γ_s (eq. 14).

For base j and support edge n (from contact ``C_n`` to ``C_n+1``, counter-clockwise seen from
above, unit direction ``u_Cn``), the moment about the edge is affine in the base's two tensions::

    m_Cn(t) = u_Cnᵀ((g_j − c_n) × w_gj) + Σ_i u_Cnᵀ((c_n − a_ij) × u_ij) t_ij
            = c0[j, n] + C[j, n, 0] t_0j + C[j, n, 1] t_1j

The paper writes ``P`` (the end-effector) where we write the exit point ``a_ij``: both lie on the
cable's line of action, so the cross product is the same (and equals the form with the anchor
``B_ij``).
The force of a cable on its base is ``−t_ij u_ij`` applied at ``a_ij``. The base is stable iff
``m_Cn < 0`` for n = 1, 2, 3: with the centre of mass inside the support triangle, gravity alone
gives negative moments.
"""

from __future__ import annotations

import numpy as np

from mcdpr_gym.config import RobotConfig
from mcdpr_gym.model.geometry import base_to_world


def contact_points(bases: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """World wheel-contact points ``c_nj`` at ground level [m], shape ``(..., 4, 3, 3)``."""
    xy = base_to_world(bases, robot.contacts)
    return np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], axis=-1)


def centres_of_mass(bases: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """World centres of mass ``g_j`` of the bases [m], shape ``(..., 4, 3)``."""
    com = np.asarray(robot.com_offset, dtype=float)
    xy = base_to_world(bases, com[None, :2])[..., 0, :]
    z = np.full(xy.shape[:-1] + (1,), com[2])
    return np.concatenate([xy, z], axis=-1)


def tipping_coefficients(bases: np.ndarray, a: np.ndarray, u: np.ndarray,
                         robot: RobotConfig) -> tuple[np.ndarray, np.ndarray]:
    """Affine tipping moments ``m = c0 + C·t`` about every support edge of every base.

    Args:
        bases: base poses ``(..., 4, 3)`` (x, y, θ) [m, rad].
        a: exit points ``(..., 8, 3)`` [m]; u: unit cable vectors ``(..., 8, 3)``.
    Returns:
        ``c0`` [N·m], shape ``(..., 4, 3)``: the gravity moment per base and edge;
        ``C`` [N·m/N = m], shape ``(..., 4, 3, 2)``: the moment per newton of the base's
        lower and upper cable.
    """
    c = contact_points(bases, robot)  # (..., 4, 3, 3)
    edge = np.roll(c, -1, axis=-2) - c
    u_c = edge / np.linalg.norm(edge, axis=-1, keepdims=True)  # (..., 4, 3, 3)
    g = centres_of_mass(bases, robot)[..., None, :]  # (..., 4, 1, 3)
    r = g - c  # (..., 4, 3, 3); the weight is (0, 0, −W): u_cᵀ(r × w) = −W (u_x r_y − u_y r_x)
    c0 = -robot.base_weight * (u_c[..., 0] * r[..., 1] - u_c[..., 1] * r[..., 0])
    # u_cᵀ((c − a) × u) = uᵀ(u_c × (c − a)): K depends on the base poses only, so a grid of
    # end-effector positions against one configuration costs one small product per cell.
    a_j = np.reshape(a, a.shape[:-2] + (4, 1, 2, 3))
    K = np.cross(u_c[..., :, None, :], c[..., :, None, :] - a_j)  # (..., 4, 3, 2, 3)
    C = _contract(K, u)  # (..., 4, 3, 2)
    return np.broadcast_to(c0, C.shape[:-1]).copy(), C


def inertial_tipping_moments(bases: np.ndarray, acc: np.ndarray, robot: RobotConfig
                             ) -> np.ndarray:
    """Moments [N·m] about every support edge of the inertial load of accelerating bases.

    The ZMP form of eq. 12–13 for a base with acceleration ``acc (..., 4, 2)`` [m/s²] (world
    frame, horizontal): in the base's frame a d'Alembert force ``−m_b a`` acts at its centre of
    mass ``g_j`` (height ``h_g``), so ``m_Cn`` gains ``u_Cnᵀ((g_j − c_n) × (−m_b a))``
    ``= m_b h_g (u_x a_y − u_y a_x)``. The wheels' traction acts at ground level, on the edges'
    plane, and adds nothing. Add the result to ``c0`` of :func:`tipping_coefficients`; shape
    ``(..., 4, 3)`` like ``c0``. A base accelerating forward loads its rear edge.
    """
    c = contact_points(bases, robot)  # (..., 4, 3, 3)
    edge = np.roll(c, -1, axis=-2) - c
    u_c = edge / np.linalg.norm(edge, axis=-1, keepdims=True)
    acc = np.asarray(acc, dtype=float)[..., None, :]  # (..., 4, 1, 2)
    h_g = float(robot.com_offset[2])
    return robot.base_mass * h_g * (u_c[..., 0] * acc[..., 1] - u_c[..., 1] * acc[..., 0])


def _contract(K: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``C[..., j, n, i] = K[..., j, n, i, :] · u[..., 2j + i, :]``.

    When ``K`` has no batch axes (one base configuration against many end-effector positions),
    this is one matrix product ``(N, 24) @ (24, 24)``.
    """
    if K.ndim == 4:
        big = np.zeros((4, 2, 3, 4, 3, 2))  # (j, i, xyz) -> (j, n, i)
        for j in range(4):
            for i in range(2):
                big[j, i, :, j, :, i] = K[j, :, i, :].T
        flat = np.reshape(u, (-1, 24)) @ big.reshape(24, 24)
        return flat.reshape(u.shape[:-2] + (4, 3, 2))
    u_j = np.reshape(u, u.shape[:-2] + (4, 1, 2, 3))
    return np.sum(K * u_j, axis=-1)


def tipping_moments(c0: np.ndarray, C: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Moments ``m_Cn`` [N·m], shape ``(..., 4, 3)``, for tensions ``t (..., 8)`` [N]."""
    t_j = t.reshape(t.shape[:-1] + (4, 1, 2))
    return c0 + np.sum(C * t_j, axis=-1)


def _clip_halfplane(V: np.ndarray, k: np.ndarray, n: np.ndarray, d: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Clip packed convex polygons by ``n·v + d ≤ 0`` (Sutherland–Hodgman, batched).

    ``V`` is ``(..., K, 2)`` with the first ``k`` rows valid; returns ``(..., K+1, 2)`` and counts.
    """
    K = V.shape[-2]
    idx = np.arange(K)
    valid = idx < k[..., None]
    nxt = np.where(idx + 1 < k[..., None], idx + 1, 0)
    Vn = np.take_along_axis(V, nxt[..., None], axis=-2)
    s = np.einsum("...kd,...d->...k", V, n) + d[..., None]
    sn = np.take_along_axis(s, nxt, axis=-1)
    inside, inside_n = s <= 0.0, sn <= 0.0
    cross = valid & (inside != inside_n)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(cross, s / (s - sn), 0.0)
    X = V + frac[..., None] * (Vn - V)
    cand = np.stack([V, X], axis=-2).reshape(V.shape[:-2] + (2 * K, 2))
    keep = np.stack([valid & inside, cross], axis=-1).reshape(V.shape[:-2] + (2 * K,))
    order = np.argsort(~keep, axis=-1, kind="stable")[..., : K + 1]
    return np.take_along_axis(cand, order[..., None], axis=-2), keep.sum(axis=-1)


def _packed_area(V: np.ndarray, k: np.ndarray) -> np.ndarray:
    idx = np.arange(V.shape[-2])
    nxt = np.where(idx + 1 < k[..., None], idx + 1, 0)
    Vn = np.take_along_axis(V, nxt[..., None], axis=-2)
    cr = V[..., 0] * Vn[..., 1] - V[..., 1] * Vn[..., 0]
    return 0.5 * np.abs(np.sum(np.where(idx < k[..., None], cr, 0.0), axis=-1))


def ftp_polygon(c0: np.ndarray, C: np.ndarray, t_min: float, t_max: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Feasible tension polygons ``F_j``: vertices ``(..., 7, 2)`` [N] and vertex counts ``(...)``.

    ``c0`` is ``(..., 3)`` and ``C`` ``(..., 3, 2)`` for one base (pass ``(..., 4, 3)`` for all
    four). The square ``[t_min, t_max]²`` of (lower, upper) tension is cut by the three half-planes
    ``m_Cn(t) ≤ 0``, exactly, by polygon clipping. Vertices are counter-clockwise.
    """
    square = np.array([[t_min, t_min], [t_max, t_min], [t_max, t_max], [t_min, t_max]])
    V = np.broadcast_to(square, c0.shape[:-1] + (4, 2)).copy()
    k = np.full(c0.shape[:-1], 4)
    for n in range(c0.shape[-1]):
        V, k = _clip_halfplane(V, k, C[..., n, :], c0[..., n])
    return V, k


def ftp_area(c0: np.ndarray, C: np.ndarray, t_min: float, t_max: float) -> np.ndarray:
    """Exact area [N²] of each feasible tension polygon, shape ``c0.shape[:-1]``.

    Same polygon as :func:`ftp_polygon`, but computed without building it (see
    :func:`_green_area`). This is the hot path of the end-effector grid search, so polygons are
    first sorted by how many cuts cross the square: none gives the whole square (or nothing,
    when every corner is beyond a cut), exactly one — the usual case — has a short closed form
    (:func:`_one_cut_area`), and only the rest take the general route.
    """
    lo, hi = float(t_min), float(t_max)
    lead = c0.shape[:-1]
    n_cuts = c0.shape[-1]
    nx = [np.ravel(C[..., m, 0]) for m in range(n_cuts)]
    ny = [np.ravel(C[..., m, 1]) for m in range(n_cuts)]
    d = [np.ravel(c0[..., m]) for m in range(n_cuts)]
    n_cross = np.zeros(d[0].shape, dtype=np.int8)
    empty = np.zeros(d[0].shape, dtype=bool)
    first = np.full(d[0].shape, -1, dtype=np.int8)
    for m in range(n_cuts):
        g = _corner_values(nx[m], ny[m], d[m], lo, hi)
        n_pos = sum((gk > 0.0).astype(np.int8) for gk in g)
        crossing = (n_pos > 0) & (n_pos < 4)
        n_cross += crossing
        empty |= n_pos == 4
        first = np.where(crossing & (first < 0), m, first)
    area = np.full(d[0].shape, (hi - lo) ** 2)
    area[empty] = 0.0
    one = np.flatnonzero((n_cross == 1) & ~empty)
    if one.size:
        which = first[one]
        nx1, ny1, d1 = (np.choose(which, [arr[one] for arr in arrs]) for arrs in (nx, ny, d))
        area[one] = _one_cut_area(nx1, ny1, d1, lo, hi)
    many = np.flatnonzero((n_cross > 1) & ~empty)
    if many.size:
        area[many] = _green_area(np.column_stack([a[many] for a in nx]),
                                 np.column_stack([a[many] for a in ny]),
                                 np.column_stack([a[many] for a in d]), lo, hi)
    return area.reshape(lead)


def _corner_values(nx: np.ndarray, ny: np.ndarray, d: np.ndarray, lo: float, hi: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Values of ``nx t1 + ny t2 + d`` at the square's corners, counter-clockwise from (lo, lo)."""
    g_ll = (nx + ny) * lo + d
    g_hl = g_ll + nx * (hi - lo)
    g_lh = g_ll + ny * (hi - lo)
    return g_ll, g_hl, g_hl + ny * (hi - lo), g_lh


def _one_cut_area(nx: np.ndarray, ny: np.ndarray, d: np.ndarray, lo: float, hi: float
                  ) -> np.ndarray:
    """Area of ``[lo, hi]² ∩ {nx t1 + ny t2 + d ≤ 0}`` for a cut that crosses the square.

    Green's theorem: the feasible parts of the four sides, plus the cut's chord from the point
    where the boundary leaves the feasible side to the point where it comes back.
    """
    g = _corner_values(nx, ny, d, lo, hi)
    corners = ((lo, lo), (hi, lo), (hi, hi), (lo, hi))
    side_coef = (-lo, hi, hi, -lo)
    area = np.zeros(d.shape)
    ex = np.zeros(d.shape)
    ey = np.zeros(d.shape)
    bx = np.zeros(d.shape)
    by = np.zeros(d.shape)
    for k in range(4):
        g0, g1 = g[k], g[(k + 1) % 4]
        in0, in1 = g0 <= 0.0, g1 <= 0.0
        with np.errstate(invalid="ignore", divide="ignore"):
            x = g0 / (g0 - g1)
        frac = np.where(in0, np.where(in1, 1.0, x), np.where(in1, 1.0 - x, 0.0))
        area += (0.5 * side_coef[k] * (hi - lo)) * frac
        (x0, y0), (x1, y1) = corners[k], corners[(k + 1) % 4]
        px, py = x0 + x * (x1 - x0), y0 + x * (y1 - y0)
        leave, enter = in0 & ~in1, ~in0 & in1
        ex, ey = np.where(leave, px, ex), np.where(leave, py, ey)
        bx, by = np.where(enter, px, bx), np.where(enter, py, by)
    return np.maximum(area + 0.5 * (ex * by - ey * bx), 0.0)


def _green_area(nx_mc: np.ndarray, ny_mc: np.ndarray, d_mc: np.ndarray, lo: float, hi: float
                ) -> np.ndarray:
    """Area of the square ``[lo, hi]²`` cut by ``nx t1 + ny t2 + d ≤ 0`` (arrays ``(M, cuts)``).

    By Green's theorem the area is ``½ Σ cross(p, q)`` over the polygon's edges ``p → q``
    (counter-clockwise), and every edge is the feasible interval of one of the lines (the four
    sides of the square and the cuts) under the other constraints: a few vectorised max/min per
    line, no sorting.
    """
    n_cuts = nx_mc.shape[-1]
    nx = [np.ascontiguousarray(nx_mc[:, m]) for m in range(n_cuts)]
    ny = [np.ascontiguousarray(ny_mc[:, m]) for m in range(n_cuts)]
    d = [np.ascontiguousarray(d_mc[:, m]) for m in range(n_cuts)]
    corners = ((lo, lo), (hi, lo), (hi, hi), (lo, hi))  # counter-clockwise
    val = [[nx[m] * cx + ny[m] * cy + d[m] for cx, cy in corners] for m in range(n_cuts)]
    side_coef = (-lo, hi, hi, -lo)  # cross(p, q) / (Δt · length fraction) on each side
    area = np.zeros(d[0].shape)
    for k in range(4):
        s0, s1 = _side_interval([(val[m][k], val[m][(k + 1) % 4]) for m in range(n_cuts)])
        area += (0.5 * side_coef[k] * (hi - lo)) * np.maximum(s1 - s0, 0.0)
    for k in range(n_cuts):
        others = [(nx[m], ny[m], d[m]) for m in range(n_cuts) if m != k]
        area += _cut_edge_term(nx[k], ny[k], d[k], others, lo, hi)
    return np.maximum(area, 0.0)


def _side_interval(values: list[tuple[np.ndarray, np.ndarray]]
                   ) -> tuple[np.ndarray | float, np.ndarray | float]:
    """Feasible part ``[s0, s1]`` of ``[0, 1]`` along a side where each cut's value goes
    linearly from ``g0`` (side start) to ``g1`` (side end)."""
    s0: np.ndarray | float = 0.0
    s1: np.ndarray | float = 1.0
    for g0, g1 in values:
        in0, in1 = g0 <= 0.0, g1 <= 0.0
        with np.errstate(invalid="ignore", divide="ignore"):
            x = g0 / (g0 - g1)
        s0 = np.maximum(s0, np.where(in0, 0.0, np.where(in1, x, 2.0)))
        s1 = np.minimum(s1, np.where(in1, 1.0, np.where(in0, x, -1.0)))
    return s0, s1


def _cut_edge_term(a: np.ndarray, b: np.ndarray, dk: np.ndarray,
                   others: list[tuple[np.ndarray, np.ndarray, np.ndarray]], lo: float, hi: float
                   ) -> np.ndarray:
    """``½ cross(p, q)`` of the polygon edge lying on the cut ``a t1 + b t2 + dk = 0``."""
    n2 = a * a + b * b
    live = n2 > 0.0
    n2 = np.where(live, n2, 1.0)
    px, py = -dk * a / n2, -dk * b / n2  # foot of the line
    dx, dy = -b, a  # direction with the feasible side on the left
    with np.errstate(invalid="ignore", divide="ignore"):
        # the square, lo ≤ p(s) ≤ hi in both coordinates
        tx0, tx1 = (lo - px) / dx, (hi - px) / dx
        ty0, ty1 = (lo - py) / dy, (hi - py) / dy
        s_lo = np.maximum(np.where(dx != 0.0, np.minimum(tx0, tx1), -np.inf),
                          np.where(dy != 0.0, np.minimum(ty0, ty1), -np.inf))
        s_hi = np.minimum(np.where(dx != 0.0, np.maximum(tx0, tx1), np.inf),
                          np.where(dy != 0.0, np.maximum(ty0, ty1), np.inf))
        ok = live & ((dx != 0.0) | ((px >= lo) & (px <= hi)))
        ok &= (dy != 0.0) | ((py >= lo) & (py <= hi))
        for mx, my, md in others:  # the other cuts, n·p(s) + d ≤ 0
            slope = mx * dx + my * dy
            rhs = -(mx * px + my * py + md)
            ratio = rhs / slope
            s_hi = np.where(slope > 0.0, np.minimum(s_hi, ratio), s_hi)
            s_lo = np.where(slope < 0.0, np.maximum(s_lo, ratio), s_lo)
            ok &= (slope != 0.0) | (rhs >= 0.0)
        ok &= s_hi > s_lo
        term = 0.5 * ((px + s_lo * dx) * (py + s_hi * dy) - (py + s_lo * dy) * (px + s_hi * dx))
    return np.where(ok, term, 0.0)


def gamma_s(c0: np.ndarray, C: np.ndarray, t_min: float, t_max: float) -> np.ndarray:
    """Stability index ``γ_s = min_j area(F_j) / Δt²`` (eq. 14), in [0, 1], shape ``(...)``.

    ``c0`` is ``(..., 4, 3)`` and ``C`` ``(..., 4, 3, 2)`` from :func:`tipping_coefficients`.
    """
    area = ftp_area(c0, C, t_min, t_max)
    return np.min(area, axis=-1) / (t_max - t_min) ** 2
