"""Exact distances between robot parts and cylindrical obstacles, batched over any leading axes.

Obstacles are solid vertical cylinders given as arrays ``cyl`` of shape ``(..., 4)`` holding
``[x, y, r, h]`` [m]: the disk of radius ``r ≥ 0`` centred at ``(x, y)``, extruded from ``z = 0``
to ``z = h ≥ 0``. Points are ``(..., 3)`` arrays [m]. Leading axes broadcast as in NumPy, so
cable segments of shape ``(N, 8, 1, 3)`` against cylinders ``(10, 4)`` give ``(N, 8, 10)``.

All distances are Euclidean [m] and 0 where the two sets intersect. They rest on one fact: a
cylinder is the product of a disk and an interval, so the squared distance of a point splits into
a horizontal and a vertical part,

    d(p)² = max(0, ρ − r)² + gap(z, [0, h])²,

with ``ρ`` the horizontal distance from ``p`` to the axis. Along a segment ``p(s) = p0 + s·(p1 −
p0)``, ``s ∈ [0, 1]``, both parts are convex in ``s``, which makes the segment distance a
one-dimensional convex minimisation (closed form in most cases, a certified safeguarded Newton
search otherwise).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "box_cylinder_distance",
    "point_cylinder_distance",
    "segment_cylinder_distance",
    "segment_cylinder_lower_bound",
]

_TINY_SQUARED = 1e-300
"""Squared horizontal extents [m²] below this count as zero: lengths under 1e-150 m."""

_NEWTON_ITERS = 12
"""Safeguarded Newton steps before the search falls back to plain bisection."""


# ---------------------------------------------------------------------------------------------
# Input handling and shared primitives
# ---------------------------------------------------------------------------------------------


def _as_points(p: np.ndarray, name: str) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3), got {p.shape}")
    return p


def _split_cylinders(cyl: np.ndarray) -> tuple[np.ndarray, ...]:
    """Columns ``x, y, r, h`` [m] of a ``(..., 4)`` cylinder array, each of shape ``(...)``."""
    cyl = np.asarray(cyl, dtype=float)
    if cyl.ndim == 0 or cyl.shape[-1] != 4:
        raise ValueError(f"cyl must have shape (..., 4) = [x, y, r, h], got {cyl.shape}")
    return cyl[..., 0], cyl[..., 1], cyl[..., 2], cyl[..., 3]


def _hypot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``sqrt(x² + y²)``; several times faster than ``np.hypot``, and safe at metre scales."""
    return np.sqrt(x * x + y * y)


def _interval_gap(lo: np.ndarray, hi: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Distance [m] between the intervals ``[lo, hi]`` and ``[0, h]`` (0 where they overlap)."""
    return np.maximum(np.maximum(lo - h, -hi), 0.0)


# ---------------------------------------------------------------------------------------------
# Points and boxes
# ---------------------------------------------------------------------------------------------


def point_cylinder_distance(p: np.ndarray, cyl: np.ndarray) -> np.ndarray:
    """Distance [m] from points to solid vertical cylinders, 0 inside.

    Parameters
    ----------
    p : array_like, shape (..., 3)
        Points [m].
    cyl : array_like, shape (..., 4)
        Cylinders ``[x, y, r, h]`` [m].

    Returns
    -------
    ndarray, shape (...)
        ``sqrt(max(0, ρ − r)² + max(0, z − h, −z)²)`` with ``ρ`` the horizontal distance from
        the point to the cylinder axis; leading axes of ``p`` and ``cyl`` broadcast.
    """
    p = _as_points(p, "p")
    cx, cy, r, h = _split_cylinders(cyl)
    rho = _hypot(p[..., 0] - cx, p[..., 1] - cy)
    return _hypot(np.maximum(rho - r, 0.0), _interval_gap(p[..., 2], p[..., 2], h))


def box_cylinder_distance(center: np.ndarray, half: np.ndarray | float, cyl: np.ndarray
                          ) -> np.ndarray:
    """Exact distance [m] between axis-aligned boxes and solid vertical cylinders, 0 on overlap.

    Both sets are products of a horizontal set and a vertical interval, so
    ``d² = d_h² + d_z²`` with ``d_h = max(0, dist(axis point, rectangle) − r)`` and ``d_z`` the
    gap between ``[cz − hz, cz + hz]`` and ``[0, h]``.

    Parameters
    ----------
    center : array_like, shape (..., 3)
        Box centres [m].
    half : array_like, broadcastable to (..., 3)
        Non-negative half-extents ``(hx, hy, hz)`` [m]; a scalar gives cubes.
    cyl : array_like, shape (..., 4)
        Cylinders ``[x, y, r, h]`` [m].

    Returns
    -------
    ndarray, shape (...)
        Distances, leading axes of ``center``, ``half`` and ``cyl`` broadcast together.
    """
    center = _as_points(center, "center")
    half_arr = np.asarray(half, dtype=float)
    half_arr = np.broadcast_to(half_arr, np.broadcast_shapes(half_arr.shape, (3,)))
    cx, cy, r, h = _split_cylinders(cyl)
    ex = np.maximum(np.abs(center[..., 0] - cx) - half_arr[..., 0], 0.0)
    ey = np.maximum(np.abs(center[..., 1] - cy) - half_arr[..., 1], 0.0)
    d_h = np.maximum(_hypot(ex, ey) - r, 0.0)
    d_z = _interval_gap(center[..., 2] - half_arr[..., 2], center[..., 2] + half_arr[..., 2], h)
    return _hypot(d_h, d_z)


# ---------------------------------------------------------------------------------------------
# Segments
# ---------------------------------------------------------------------------------------------


class _SegmentTerms(NamedTuple):
    """Segment–cylinder pair in axis-relative coordinates, all arrays of one shape.

    The segment is ``q(s) = (qx + s·vx, qy + s·vy)`` horizontally relative to the axis and
    ``z(s) = z0 + s·vz``; ``r, h`` are the cylinder's radius and height [m].
    """

    qx: np.ndarray
    qy: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    z0: np.ndarray
    vz: np.ndarray
    r: np.ndarray
    h: np.ndarray

    def take(self, mask: np.ndarray) -> _SegmentTerms:
        """The pairs selected by a boolean or integer index, as contiguous 1-D arrays."""
        return _SegmentTerms(*(a[mask] for a in self))


def _segment_terms(p0: np.ndarray, p1: np.ndarray, cyl: np.ndarray) -> _SegmentTerms:
    p0 = _as_points(p0, "p0")
    p1 = _as_points(p1, "p1")
    cx, cy, r, h = _split_cylinders(cyl)
    v = p1 - p0
    terms = (p0[..., 0] - cx, p0[..., 1] - cy, v[..., 0], v[..., 1], p0[..., 2], v[..., 2], r, h)
    return _SegmentTerms(*np.broadcast_arrays(*terms))


def _closest_horizontal(t: _SegmentTerms) -> tuple[np.ndarray, np.ndarray]:
    """Unclamped parameter of the point of the horizontal line closest to the axis, and ``|v_xy|²``.

    The parameter is 0 for segments without horizontal extent.
    """
    vv = t.vx * t.vx + t.vy * t.vy
    qv = t.qx * t.vx + t.qy * t.vy
    s_perp = np.divide(-qv, vv, out=np.zeros_like(vv), where=vv > _TINY_SQUARED)
    return s_perp, vv


def _lower_bound(t: _SegmentTerms) -> np.ndarray:
    s_perp, _ = _closest_horizontal(t)
    s_c = np.clip(s_perp, 0.0, 1.0)
    rho_min = _hypot(t.qx + s_c * t.vx, t.qy + s_c * t.vy)
    z1 = t.z0 + t.vz
    d_z = _interval_gap(np.minimum(t.z0, z1), np.maximum(t.z0, z1), t.h)
    return _hypot(np.maximum(rho_min - t.r, 0.0), d_z)


def segment_cylinder_lower_bound(p0: np.ndarray, p1: np.ndarray, cyl: np.ndarray) -> np.ndarray:
    """Cheap certified lower bound [m] on the segment–cylinder distance.

    ``sqrt(max(0, ρ_min − r)² + max(0, z_lo − h, −z_hi)²)``, where ``ρ_min`` is the exact 2-D
    distance from the segment's horizontal projection to the axis point and ``z_lo``, ``z_hi``
    are the least and greatest ``z`` on the segment. It bounds the distance from below because
    the minimum of a sum is at least the sum of the minima; it is exact whenever one point of
    the segment minimises both terms (e.g. horizontal or vertical segments).

    Parameters
    ----------
    p0, p1 : array_like, shape (..., 3)
        Segment end points [m].
    cyl : array_like, shape (..., 4)
        Cylinders ``[x, y, r, h]`` [m].

    Returns
    -------
    ndarray, shape (...)
        Lower bounds, leading axes of ``p0``, ``p1`` and ``cyl`` broadcast together.
    """
    return _lower_bound(_segment_terms(p0, p1, cyl))


def _minimiser_brackets(t: _SegmentTerms) -> tuple[np.ndarray, np.ndarray]:
    """Interval ``[lo, hi]`` of ``s`` that contains a minimiser of the distance along the segment.

    The horizontal term is minimised on ``[ha, hb]`` (the chord inside the disk, or the point
    closest to the axis) and the vertical term on ``[va, vb]`` (the part with ``0 ≤ z ≤ h``, or
    the end point closest to that slab), both clipped to ``[0, 1]``. As both terms are convex, a
    minimiser of their sum lies between these sets: ``lo = min(hb, vb)``, ``hi = max(ha, va)``.
    Where ``hi ≤ lo`` the sets overlap, one point minimises both terms and the distance equals
    the lower bound.
    """
    s_perp, vv = _closest_horizontal(t)
    rho_perp = _hypot(t.qx + s_perp * t.vx, t.qy + s_perp * t.vy)
    chord2 = np.maximum((t.r - rho_perp) * (t.r + rho_perp), 0.0)
    flat = vv <= _TINY_SQUARED
    half = np.sqrt(np.divide(chord2, vv, out=np.zeros_like(vv), where=~flat))
    ha = np.where(flat, 0.0, np.clip(s_perp - half, 0.0, 1.0))
    hb = np.where(flat, 1.0, np.clip(s_perp + half, 0.0, 1.0))

    level = t.vz != 0.0
    with np.errstate(over="ignore"):  # ±inf for tiny |vz| is clipped below
        s_bottom = np.divide(-t.z0, t.vz, out=np.zeros_like(t.vz), where=level)
        s_top = np.divide(t.h - t.z0, t.vz, out=np.ones_like(t.vz), where=level)
    va = np.clip(np.minimum(s_bottom, s_top), 0.0, 1.0)
    vb = np.clip(np.maximum(s_bottom, s_top), 0.0, 1.0)
    return np.minimum(hb, vb), np.maximum(ha, va)


def _objective(t: _SegmentTerms, s: np.ndarray) -> tuple[np.ndarray, ...]:
    """Squared distance ``F(s)`` along the segment with its first and second derivatives in ``s``.

    ``F`` is convex and continuously differentiable (for ``r > 0``); ``F''`` is the one-sided
    value on the piece containing ``s``.
    """
    qx = t.qx + s * t.vx
    qy = t.qy + s * t.vy
    rho = _hypot(qx, qy)
    e_h = np.maximum(rho - t.r, 0.0)  # horizontal excess, ≥ 0
    z = t.z0 + s * t.vz
    e_z = z - np.clip(z, 0.0, t.h)  # signed vertical excess
    qv = qx * t.vx + qy * t.vy  # ρ·dρ/ds
    vv = t.vx * t.vx + t.vy * t.vy
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_rho = np.where(e_h > 0.0, 1.0 / rho, 0.0)
    drho = qv * inv_rho
    f = e_h * e_h + e_z * e_z
    df = 2.0 * (e_h * drho + e_z * t.vz)
    d2f = 2.0 * ((drho * drho * t.r + vv * e_h) * inv_rho + (e_z != 0.0) * (t.vz * t.vz))
    return f, df, d2f


def _minimise_in_brackets(
    t: _SegmentTerms, lo: np.ndarray, hi: np.ndarray, tol: float
) -> np.ndarray:
    """Minimum distance [m] along the segments, searched in brackets ``[lo, hi]``.

    ``F = d²`` is convex and C¹, so its derivative decides on which side of ``s`` a minimiser
    lies. Both bracket ends are evaluated first: ``F'(hi) ≤ 0`` (or ``F'(lo) ≥ 0``) means the
    end itself is a minimiser, which is the usual case when it is an end of the segment.
    Otherwise ``F'`` changes sign inside and a safeguarded Newton iteration on ``F'`` finds its
    root, started from the regula-falsi point (bisection on the sign of ``F'`` when a Newton point
    leaves the bracket, and after ``_NEWTON_ITERS`` steps). After each step the bracket ends at
    the evaluated point ``s``; by convexity ``d(s) − d* ≤ |d'(s)|·(hi − lo)``, and a pair is
    finished once this certified error is at most ``tol``. Since ``|d'| ≤`` segment length ``L``,
    plain bisection certifies within ``log2(L·(hi − lo)/tol)`` steps, which bounds the number of
    iterations. Finished pairs leave the working set.
    """
    n = lo.shape[0]
    out = np.empty(n)
    f_ends, df_ends, _ = _objective(
        _SegmentTerms(*(np.concatenate([a, a]) for a in t)), np.concatenate([lo, hi])
    )
    df_lo, df_hi = df_ends[:n], df_ends[n:]
    at_hi = df_hi <= 0.0
    at_lo = (df_lo >= 0.0) & ~at_hi
    out[at_hi] = np.sqrt(f_ends[n:][at_hi])
    out[at_lo] = np.sqrt(f_ends[:n][at_lo])
    inner = ~(at_lo | at_hi)
    if not inner.any():
        return out
    idx = np.flatnonzero(inner)
    t = t.take(inner)
    lo, hi, df_lo, df_hi = lo[inner], hi[inner], df_lo[inner], df_hi[inner]

    length = np.sqrt(t.vx * t.vx + t.vy * t.vy + t.vz * t.vz)
    spread = float(np.max(length * (hi - lo)))
    n_bisect = int(np.ceil(np.log2(spread / tol))) + 1 if spread > tol else 1
    max_iter = _NEWTON_ITERS + n_bisect
    s = lo + (hi - lo) * (df_lo / (df_lo - df_hi))  # df_lo < 0 < df_hi
    for it in range(max_iter):
        f, df, d2f = _objective(t, s)
        lo = np.where(df >= 0.0, lo, s)
        hi = np.where(df <= 0.0, hi, s)
        lo = np.where(df == 0.0, s, lo)
        hi = np.where(df == 0.0, s, hi)
        d = np.sqrt(f)
        with np.errstate(divide="ignore", invalid="ignore"):
            err = np.where(d > 0.0, np.abs(df) / (2.0 * d), 0.0) * (hi - lo)
        done = err <= tol
        if it == max_iter - 1:
            done[:] = True
        out[idx[done]] = d[done]
        if done.all():
            break
        keep = ~done
        idx, s, lo, hi, df, d2f = idx[keep], s[keep], lo[keep], hi[keep], df[keep], d2f[keep]
        t = t.take(keep)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = s - df / d2f
        use = (newton > lo) & (newton < hi) if it < _NEWTON_ITERS - 1 else False
        s = np.where(use, newton, 0.5 * (lo + hi))
    return out


def segment_cylinder_distance(
    p0: np.ndarray,
    p1: np.ndarray,
    cyl: np.ndarray,
    tol: float = 1e-10,
    cutoff: float = np.inf,
) -> np.ndarray:
    """Minimum distance [m] between 3-D segments ``p0 → p1`` and solid vertical cylinders.

    The distance from a point to a convex set is convex, so along the segment
    ``p(s) = p0 + s·(p1 − p0)``, ``s ∈ [0, 1]``, it is a convex function ``d(s)``. Its
    horizontal and vertical parts are minimised in closed form; where one ``s`` minimises both
    (in particular where the segment meets the cylinder, giving exactly 0, and for horizontal,
    vertical and zero-length segments) the result is closed form. Otherwise a minimiser lies
    between the two sets and a safeguarded Newton search certified by convexity finds it.

    Parameters
    ----------
    p0, p1 : array_like, shape (..., 3)
        Segment end points [m]; ``p0 == p1`` gives the point distance.
    cyl : array_like, shape (..., 4)
        Cylinders ``[x, y, r, h]`` [m].
    tol : float
        Absolute accuracy [m]: the result is the distance of a point of the segment, hence never
        below the true minimum ``d*``, and at most ``d* + tol``.
    cutoff : float
        Pairs whose :func:`segment_cylinder_lower_bound` exceeds ``cutoff`` [m] return that lower
        bound without the search. The result is therefore exact (to ``tol``) whenever it is
        ``≤ cutoff``, and otherwise a value in ``(cutoff, d*]``; ``inf`` makes it exact
        everywhere.

    Returns
    -------
    ndarray, shape (...)
        Distances, leading axes of ``p0``, ``p1`` and ``cyl`` broadcast together.
    """
    if not tol > 0.0:
        raise ValueError(f"tol must be positive, got {tol}")
    terms = _segment_terms(p0, p1, cyl)
    out = np.array(_lower_bound(terms), dtype=float)  # writable, also for a single pair
    near = out <= cutoff if np.isfinite(cutoff) else np.ones(out.shape, dtype=bool)
    if not near.any():
        return out if out.ndim else out[()]
    sub = terms.take(near)
    lo, hi = _minimiser_brackets(sub)
    gap = hi > lo
    if gap.any():
        exact = out[near]
        exact[gap] = _minimise_in_brackets(sub.take(gap), lo[gap], hi[gap], tol)
        out[near] = exact
    return out if out.ndim else out[()]
