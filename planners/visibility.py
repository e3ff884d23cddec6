"""A non-learned proposal distribution for the bases: sampling along each base's shortest path
on the free-space visibility graph of the obstacle disks.

Every obstacle, grown by the base clearance of eq. 3 (``r_m + r_o``), gets a ring of
:data:`RING` nodes just outside it; two nodes are joined when the segment between them keeps
clear of every grown disk, and each base's start and goal join the graph the same way. Dijkstra
(scipy) gives each base its shortest path. A proposal picks one fraction ``f ~ U(0, 1)`` of the
way for all four bases (so that the formation stays together), takes each base's point at that
fraction of its path's length, and adds Gaussian noise of :data:`NOISE`; proposals that break
eq. 2, eq. 3 or the arena are rejected by the compiled checker (:func:`reject_invalid`). Used as
the pool of a :class:`planners.samplers.MixtureSampler`: the strong heuristic the learned
sampler is compared with (docs/learning.md).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import dijkstra

from mcdpr_gym.model import kernels
from planners import rrt_kernels

RING = 12  # nodes around each grown obstacle [-]
RING_GAP = 0.08  # the ring lies this far outside the grown disk [m]
NOISE = 0.15  # standard deviation of a proposal around its path point [m]


def invalid_flags(checker, M: np.ndarray) -> np.ndarray:
    """Flags ``(N,)``: the configuration ``M[i] (4, 2)`` [m] breaks eq. 2, eq. 3 or the arena
    (compiled check; each configuration counts as one collision check)."""
    M = np.ascontiguousarray(M, dtype=float)
    checker.collision_checks += len(M)
    return rrt_kernels.invalid_states(M, checker.lower, checker.upper, checker._obs_xy,
                                      checker._clear, float(checker.preset.constraints.L_m))


def reject_invalid(checker, M: np.ndarray) -> np.ndarray:
    """The configurations of ``M (N, 4, 2)`` [m] that satisfy eq. 2, eq. 3 and the arena
    (:func:`invalid_flags`)."""
    return np.asarray(M, dtype=float)[~invalid_flags(checker, M)]


def segments_clear_reference(a: np.ndarray, b: np.ndarray, centres: np.ndarray,
                             clear: np.ndarray) -> np.ndarray:
    """Flags ``(A, B)``: the segment ``a[i] → b[k]`` keeps more than ``clear[q]`` from every
    centre ``q`` [m]. The NumPy reference of :func:`planners.rrt_kernels.segments_clear`."""
    ab = b[None, :, None, :] - a[:, None, None, :]  # (A, B, 1, 2)
    ap = centres[None, None, :, :] - a[:, None, None, :]  # (A, 1, Q, 2)
    denom = np.sum(ab * ab, axis=-1)
    s = np.clip(np.sum(ap * ab, axis=-1) / np.where(denom > 0, denom, 1.0), 0.0, 1.0)
    d = np.linalg.norm(ap - s[..., None] * ab, axis=-1)  # (A, B, Q)
    return np.all(d > clear, axis=-1)


def _segments_clear(pts: np.ndarray, centres: np.ndarray, clear: np.ndarray) -> np.ndarray:
    """:func:`segments_clear_reference` of ``pts`` with itself, compiled unless
    ``MCDPR_KERNELS=numpy``."""
    if kernels.enabled():
        return rrt_kernels.segments_clear(np.ascontiguousarray(pts, dtype=float),
                                          np.ascontiguousarray(centres, dtype=float),
                                          np.ascontiguousarray(clear, dtype=float))
    return segments_clear_reference(pts, pts, centres, clear)


def ring_nodes(centres: np.ndarray, clear: np.ndarray, lower: np.ndarray, upper: np.ndarray
               ) -> np.ndarray:
    """Graph nodes ``(K, 2)`` [m]: rings around the grown obstacles, inside the workspace and
    outside every grown disk."""
    ang = np.linspace(0.0, 2.0 * np.pi, RING, endpoint=False)
    unit = np.column_stack([np.cos(ang), np.sin(ang)])
    pts = (centres[:, None, :] + (clear[:, None, None] + RING_GAP) * unit[None]).reshape(-1, 2)
    inside = np.all((pts >= lower) & (pts <= upper), axis=-1)
    free = np.all(np.linalg.norm(pts[:, None] - centres[None], axis=-1) > clear, axis=-1)
    return pts[inside & free]


def shortest_path(start: np.ndarray, goal: np.ndarray, nodes: np.ndarray, centres: np.ndarray,
                  clear: np.ndarray, ok: np.ndarray | None = None) -> np.ndarray:
    """The shortest polyline ``(K, 2)`` [m] from ``start`` to ``goal`` on the visibility graph
    (the straight segment when the graph does not connect them). ``ok``: the graph's edge
    flags over ``[start, goal, *nodes]`` when already known (:func:`_segments_clear`)."""
    pts = np.vstack([start[None], goal[None], nodes])
    ok = _segments_clear(pts, centres, clear) if ok is None else ok
    w = np.where(ok, np.linalg.norm(pts[:, None] - pts[None], axis=-1), 0.0)
    np.fill_diagonal(w, 0.0)
    dist, pred = dijkstra(w, directed=False, indices=0, return_predecessors=True)
    if not np.isfinite(dist[1]):
        return np.vstack([start, goal])
    out, k = [1], 1
    while k != 0:
        k = int(pred[k])
        out.append(k)
    return pts[out[::-1]]


def point_at(path: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Points ``(N, 2)`` [m] at fractions ``f (N,)`` of the polyline's length."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=-1)
    cum = np.r_[0.0, np.cumsum(seg)]
    s = np.clip(f, 0.0, 1.0) * cum[-1]
    return np.column_stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])])


def base_paths(checker) -> list[np.ndarray]:
    """Each base's shortest visibility-graph path from its start to its goal [m]: one graph of
    the ring nodes, whose edges are tested once, joined by each base's own start and goal."""
    scn = checker.scenario
    centres, clear = checker._obs_xy, checker._clear
    nodes = ring_nodes(centres, clear, checker.lower, checker.upper)
    starts = np.asarray(scn.bases_start, dtype=float)[:, :2]
    goals = np.asarray(scn.bases_goal, dtype=float)
    ok = _segments_clear(np.vstack([starts, goals, nodes]), centres, clear)
    paths = []
    for j in range(4):
        keep = np.r_[j, 4 + j, 8: len(ok)]
        paths.append(shortest_path(starts[j], goals[j], nodes, centres, clear,
                                   ok[np.ix_(keep, keep)]))
    return paths


ROUTE_POINTS = 40  # points of a visibility route [-]


def visibility_route(checker, points: int = ROUTE_POINTS) -> np.ndarray:
    """One route ``(points, 4, 2)`` [m] for a route walk (:meth:`planners.rrt.BaseRRT.walk`):
    every base at the same fraction of its visibility path, at ``points`` fractions evenly
    spaced from 0 (the start) to 1 (the goal); no noise."""
    paths = base_paths(checker)
    f = np.linspace(0.0, 1.0, points)
    return np.stack([point_at(p, f) for p in paths], axis=1)


def visibility_pool(checker, n: int, seed: int) -> np.ndarray:
    """``n`` proposals along the bases' visibility paths, the valid ones ``(P, 4, 2)`` [m]
    (drawn with a generator of ``seed``, not the planner's)."""
    rng = np.random.default_rng(seed)
    paths = base_paths(checker)
    f = rng.uniform(size=n)
    M = np.stack([point_at(p, f) for p in paths], axis=1) + rng.normal(scale=NOISE,
                                                                       size=(n, 4, 2))
    return reject_invalid(checker, np.clip(M, checker.lower, checker.upper))
