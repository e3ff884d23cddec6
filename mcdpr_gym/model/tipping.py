"""Tipping of the bases (paper eq. 12–13) and the feasible tension polygon, γ_s (eq. 14).

For base j and support edge n (from contact ``C_n`` to ``C_n+1``, counter-clockwise seen from
above, unit direction ``u_Cn``), the moment about the edge is affine in the base's two tensions::

    m_Cn(t) = u_Cnᵀ((g_j − c_n) × w_gj) + Σ_i u_Cnᵀ((c_n − a_ij) × u_ij) t_ij
            = c0[j, n] + C[j, n, 0] t_0j + C[j, n, 1] t_1j

The paper writes ``P`` (the end-effector) where we write the exit point ``a_ij``: both lie on the
cable's line of action, so the cross product is the same (and equals the SPEC's ``B_ij`` form).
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
    shape = np.broadcast_shapes(a.shape, u.shape)[:-2] + (4, 2, 3)
    a_j = np.broadcast_to(a, shape[:-3] + (8, 3)).reshape(shape)[..., None, :, :]
    u_j = np.broadcast_to(u, shape[:-3] + (8, 3)).reshape(shape)[..., None, :, :]
    lever = c[..., :, None, :] - a_j  # (..., 4, 3, 2, 3)
    C = np.einsum("...nk,...nik->...ni", u_c, np.cross(lever, u_j))
    return np.broadcast_to(c0, C.shape[:-1]).copy(), C


def tipping_moments(c0: np.ndarray, C: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Moments ``m_Cn`` [N·m], shape ``(..., 4, 3)``, for tensions ``t`` [N] of shape ``(..., 8)``."""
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
    """Area [N²] of each feasible tension polygon, shape ``c0.shape[:-1]``."""
    V, k = ftp_polygon(c0, C, t_min, t_max)
    return _packed_area(V, k)


def gamma_s(c0: np.ndarray, C: np.ndarray, t_min: float, t_max: float) -> np.ndarray:
    """Stability index ``γ_s = min_j area(F_j) / Δt²`` (eq. 14), in [0, 1], shape ``(...)``.

    ``c0`` is ``(..., 4, 3)`` and ``C`` ``(..., 4, 3, 2)`` from :func:`tipping_coefficients`.
    """
    area = ftp_area(c0, C, t_min, t_max)
    return np.min(area, axis=-1) / (t_max - t_min) ** 2
