"""End-effector search (paper Algorithm 4) and the dynamic-programming variant.

For a base configuration, the end-effector may sit in any cell of a grid over the region between
the bases (their bounding box, from just above the ground to the upper exit height) that
satisfies eq. 5–7; Algorithm 4 takes the cell of maximal γ = γ_k + γ_s. We search coarse to fine:
a grid of ``2·grid_step``, then a local refinement at ``grid_step`` around the best feasible
cell (``scripts/check_ee_search.py`` compares it with the full fine grid).

:func:`dp_path` chooses the whole path at once: among the best feasible cells of every waypoint,
the sequence that maximises Σγ with every end-effector step at most ``max_step``, so that the
end-effector does not jump between far-apart maxima.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mcdpr_gym.model import kernels
from mcdpr_gym.model.indices import performance
from planners.validity import Checker

LAZY_BATCH = 12  # cells per waypoint checked for eq. 5–7 in the first lazy round, in γ order
MAX_BATCH = 192  # the batch doubles every round up to this many cells per waypoint
WAYPOINT_CHUNK = 16  # waypoints per call of the compiled search (the deadline is looked at between)


@dataclass(frozen=True)
class Cells:
    """Feasible end-effector cells of one waypoint, best γ first."""

    P: np.ndarray  # (K, 3) [m]
    gamma: np.ndarray  # (K,)


EMPTY = Cells(np.zeros((0, 3)), np.zeros(0))


def grid(bases: np.ndarray, step: float, z_lo: float, z_hi: float) -> np.ndarray:
    """Cell centres ``(N, 3)`` [m] over the bases' bounding box, ``step`` [m] apart."""
    lo, hi = bases[:, :2].min(axis=0), bases[:, :2].max(axis=0)
    axes = [np.arange(lo[k] + step / 2, hi[k], step) for k in range(2)]
    axes.append(np.arange(z_lo, z_hi + 1e-9, step))
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack(mesh, axis=-1).reshape(-1, 3)


def _gammas(checker: Checker, bases: np.ndarray, cells: list[np.ndarray],
            slack: tuple[float, float, float]) -> list[np.ndarray]:
    """γ of every candidate of every waypoint, ``-inf`` for the cells that fail the columns'
    clearance or eq. 6 at the waypoint (with ``slack``): never feasible, they need neither γ
    nor a check (:func:`mcdpr_gym.model.kernels.candidate_gamma_batch`; the NumPy reference:
    :meth:`planners.validity.Checker.fails_cheap_tests`)."""
    if not checker.use_kernels:
        sizes = [len(P) for P in cells]
        if sum(sizes) == 0:
            return [np.zeros(0) for _ in cells]
        B, P = np.repeat(bases, sizes, axis=0), np.concatenate(cells)
        g = performance(B, P, checker.preset.robot)[2]
        g[checker.fails_cheap_tests(B, P, slack)] = -np.inf
        return np.split(g, np.cumsum(sizes)[:-1])
    heights, anchors, contacts, com, weight, _, t_min, t_max, half = checker._robot_args
    lim, robot = checker.preset.constraints, checker.preset.robot
    s = kernels.arg(slack)
    return [kernels.candidate_gamma_batch(
        kernels.arg(bases[q][None]), kernels.arg(P), heights, anchors, contacts, com, weight,
        t_min, t_max, half, float(lim.L_c), float(lim.l_min), float(lim.l_max), s,
        float(robot.column_radius), float(robot.exit_heights[1])) for q, P in enumerate(cells)]


def best_feasible_many(checker: Checker, bases: np.ndarray, cells: list[np.ndarray], k: int = 1,
                       around: np.ndarray | None = None, deadline: float = np.inf,
                       slack: tuple[float, float, float] | None = None) -> list[Cells] | None:
    """For every waypoint ``q``, the ``k`` feasible cells (eq. 5–7) of highest γ among
    ``cells[q] (N_q, 3)``, γ taken at ``bases[q] (4, 3)``; with ``around (Q, S, 4, 3)`` a cell must
    also be feasible for every pose ``around[q]``.

    Lazy: on the kernels, each waypoint's cells are checked one by one in γ order until ``k``
    are feasible (:func:`_best_feasible_compiled`). The NumPy reference is batched over
    waypoints: every round checks, for each waypoint still short of ``k`` cells, its next
    untried cells in γ order (twice as many as in the previous round), all in a few calls.
    Both give the answer, and count in ``checker.ee_checks`` the checks, of checking the cells
    with γ > 0 one by one in γ order (cells with γ ≤ 0 — a degenerate Jacobian, an empty
    tension polygon, or failing the cheap tests of :func:`_gammas` — are never feasible, and
    neither checked nor counted). None when
    ``deadline`` (a ``time.perf_counter()`` value) passes first; the count then holds what the
    finished rounds (or calls) checked. ``slack``: the margins a cell must keep (default: the
    checker's). ``k``: an integer ≥ 1 (``ValueError`` otherwise).
    """
    if not (isinstance(k, (int, np.integer)) and k >= 1):
        raise ValueError(f"k = {k!r}: expected an integer >= 1 (cells kept per waypoint)")
    Q = len(cells)
    slack = checker.slack if slack is None else slack
    if time.perf_counter() > deadline:  # before γ of every cell, the search's first big cost
        return None
    gam = _gammas(checker, bases, cells, slack)
    flat = np.concatenate(cells) if Q else np.zeros((0, 3))
    first = np.concatenate([[0], np.cumsum([len(P) for P in cells])[:-1]]).astype(int)
    order = [np.argsort(-g, kind="stable") for g in gam]
    order = [o[g[o] > 0.0] for o, g in zip(order, gam, strict=True)]
    if checker.use_kernels:
        return _best_feasible_compiled(checker, bases, cells, gam, order, k, around, deadline,
                                       slack)
    found: list[list[int]] = [[] for _ in range(Q)]
    next_ = np.zeros(Q, dtype=int)
    batch = LAZY_BATCH
    counted = checker.ee_checks  # what checking one by one costs, not the batches' extra rows
    while True:
        active = [q for q in range(Q) if len(found[q]) < k and next_[q] < len(order[q])]
        if not active:
            break
        if time.perf_counter() > deadline:
            checker.ee_checks = counted
            return None
        rows_q, rows_i = [], []
        for q in active:
            idx = order[q][next_[q]: next_[q] + batch]
            next_[q] += len(idx)
            rows_q.append(np.full(len(idx), q))
            rows_i.append(idx)
        rq, ri = np.concatenate(rows_q), np.concatenate(rows_i)
        ok, cost = _feasible_rows(checker, bases[rq], None if around is None else around[rq],
                                  flat[first[rq] + ri], slack)
        for q, i, good, c in zip(rq, ri, ok, cost, strict=True):
            if len(found[q]) < k:
                counted += int(c)
                if good:
                    found[q].append(int(i))
        batch = min(2 * batch, MAX_BATCH)
    checker.ee_checks = counted
    return [Cells(cells[q][found[q]], gam[q][found[q]]) if found[q] else EMPTY
            for q in range(Q)]


def _best_feasible_compiled(checker: Checker, bases: np.ndarray, cells: list[np.ndarray],
                            gam: list[np.ndarray], order: list[np.ndarray], k: int,
                            around: np.ndarray | None, deadline: float,
                            slack: tuple[float, float, float]) -> list[Cells] | None:
    """:func:`best_feasible_many` on the kernels: every waypoint's cells checked one by one in
    the γ order ``order[q]`` (:func:`mcdpr_gym.model.kernels.best_feasible_alg4`), so that no
    check is spent past the ``k``-th feasible cell; ``WAYPOINT_CHUNK`` waypoints per call, with
    ``deadline`` looked at between calls."""
    heights, anchors, contacts, com, weight, f, t_min, t_max, half = checker._robot_args
    lim, robot = checker.preset.constraints, checker.preset.robot
    s = kernels.arg(slack)
    out: list[Cells] = []
    for lo in range(0, len(cells), WAYPOINT_CHUNK):
        if time.perf_counter() > deadline:
            return None
        qs = range(lo, min(lo + WAYPOINT_CHUNK, len(cells)))
        P = np.concatenate([cells[q][order[q]] for q in qs]).reshape(-1, 3)
        start = np.concatenate([[0], np.cumsum([len(order[q]) for q in qs])]).astype(np.int64)
        near = (np.zeros((len(qs), 0, 4, 3)) if around is None
                else around[lo: lo + len(qs)])
        found, checks = kernels.best_feasible_alg4(
            kernels.arg(bases[lo: lo + len(qs)]), kernels.arg(near), kernels.arg(P), start, k,
            heights, anchors, contacts, com, weight, f, t_min, t_max, half, checker._obs,
            float(lim.L_c), float(lim.l_min), float(lim.l_max), s, float(checker.tip_margin),
            float(robot.column_radius), float(robot.exit_heights[1]))
        checker.ee_checks += int(checks)
        for q, hits in zip(qs, found, strict=True):
            idx = order[q][hits[hits >= 0]]
            out.append(Cells(cells[q][idx], gam[q][idx]) if idx.size else EMPTY)
    return out


def _feasible_rows(checker: Checker, bases: np.ndarray, around: np.ndarray | None,
                   P: np.ndarray, slack: tuple[float, float, float]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Flags ``(n,)``: cell ``P[r]`` keeps the margins ``slack`` at ``bases[r] (4, 3)`` and at every
    pose ``around[r] (S, 4, 3)``; and the checks ``(n,)`` that deciding it pose by pose costs
    (the waypoint's own pose, then the others up to the first that fails), as
    :func:`mcdpr_gym.model.kernels.best_feasible_alg4` counts them. Only the cells that pass
    the waypoint's pose are checked at the others (most candidates fail at the first)."""
    ok = checker.ee_feasible(bases, P, slack=slack)
    cost = np.ones(len(P), dtype=int)
    live = np.flatnonzero(ok)
    if around is None or live.size == 0:
        return ok, cost
    S = around.shape[1]
    B = around[live].reshape(-1, 4, 3)
    m = checker.ee_feasible(B, np.repeat(P[live], S, axis=0), slack=slack).reshape(-1, S)
    ok[live] = np.all(m, axis=1)
    cost[live] += np.where(ok[live], S, np.argmin(m, axis=1) + 1)
    return ok, cost


def best_feasible(checker: Checker, bases: np.ndarray, P: np.ndarray, k: int = 1,
                  around: np.ndarray | None = None) -> Cells:
    """The ``k`` feasible cells of highest γ among ``P (N, 3)`` for one waypoint ``bases (4, 3)``
    (and its ``around (S, 4, 3)`` poses)."""
    out = best_feasible_many(checker, bases[None], [np.atleast_2d(P)], k=k,
                             around=None if around is None else around[None])
    assert out is not None
    return out[0]


def z_range(checker: Checker) -> tuple[float, float]:
    """Heights [m] the end-effector centre may take: clear of the ground to the upper exits."""
    robot = checker.preset.robot
    return 0.5 * robot.ee_size + 0.05, robot.exit_heights[1]


_OFFSETS = np.stack(np.meshgrid(*[[-1.0, 0.0, 1.0]] * 3, indexing="ij"), -1).reshape(-1, 3)


def search_many(checker: Checker, bases: np.ndarray, step: float, k: int = 1,
                extra: np.ndarray | None = None, around: np.ndarray | None = None,
                deadline: float = np.inf, slack: tuple[float, float, float] | None = None
                ) -> list[Cells] | None:
    """Algorithm 4, coarse to fine, for many waypoints ``bases (Q, 4, 3)`` at once.

    A grid of ``2·step`` over each waypoint's formation, then a 3×3×3 refinement at ``step``
    around its best feasible cell. ``extra (Q, 3)`` (the RRT's witnesses, feasible at its own
    headings) join the coarse candidates and, when ``k > 1``, are kept in the list when feasible
    here. ``around``: as in :func:`best_feasible_many`. None when ``deadline`` passes.
    ``slack``: the margins kept (default: the checker's).
    """
    z_lo, z_hi = z_range(checker)
    Q = len(bases)
    cells = [grid(bases[q], 2 * step, z_lo, z_hi) for q in range(Q)]
    if extra is not None:
        cells = [np.vstack([c, extra[q][None]]) for q, c in enumerate(cells)]
    coarse = best_feasible_many(checker, bases, cells, k=k, around=around, deadline=deadline,
                                slack=slack)
    if coarse is None:
        return None
    local = [_in_z(c.P[0] + step * _OFFSETS, z_lo, z_hi) if len(c.P) else np.zeros((0, 3))
             for c in coarse]
    fine = best_feasible_many(checker, bases, local, k=1, around=around, deadline=deadline,
                              slack=slack)
    if fine is None:
        return None
    keep = [EMPTY] * Q
    if extra is not None and k > 1:
        kept = best_feasible_many(checker, bases, [e[None] for e in extra], k=1, around=around,
                                  deadline=deadline, slack=slack)
        if kept is None:
            return None
        keep = kept
    out = []
    for c, f, w in zip(coarse, fine, keep, strict=True):
        P, g = c.P, c.gamma
        if len(f.P) and f.gamma[0] > g[0]:
            P, g = np.vstack([f.P, P[1:]]), np.concatenate([f.gamma, g[1:]])
        P, g = np.vstack([P, w.P]), np.concatenate([g, w.gamma])
        order = np.argsort(-g, kind="stable")
        out.append(Cells(P[order], g[order]))
    return out


def _in_z(P: np.ndarray, z_lo: float, z_hi: float) -> np.ndarray:
    """The cells of ``P (N, 3)`` whose height lies in ``[z_lo, z_hi]`` [m]."""
    return P[(P[:, 2] >= z_lo - 1e-9) & (P[:, 2] <= z_hi + 1e-9)]


def search(checker: Checker, bases: np.ndarray, step: float, k: int = 1,
           extra: np.ndarray | None = None, around: np.ndarray | None = None) -> Cells:
    """:func:`search_many` for one waypoint ``bases (4, 3)``."""
    out = search_many(checker, bases[None], step, k=k,
                      extra=None if extra is None else np.atleast_2d(extra),
                      around=None if around is None else around[None])
    assert out is not None
    return out[0]


NEAR_REACH = 3  # the wider window of near_point, in grid steps each way [-]


def near_point(checker: Checker, bases: np.ndarray, p: np.ndarray, step: float,
               around: np.ndarray | None = None) -> np.ndarray:
    """The end-effector for a knot inserted by the repair: the feasible cell of highest γ within
    ``step`` [m] of ``p`` (a 5×5×5 local grid). With ``around (S, 4, 3)`` the cell must be
    feasible at those poses too, and where none is: the feasible cell nearest to ``p`` within
    ``NEAR_REACH`` steps (a grid ``step`` apart), else the best at ``bases`` alone within
    ``step``. ``p`` itself when none is."""
    z = z_range(checker)
    offsets = np.stack(np.meshgrid(*[np.linspace(-step, step, 5)] * 3, indexing="ij"),
                       -1).reshape(-1, 3)
    P = _in_z(p + offsets, *z)
    cells = best_feasible(checker, bases, P, k=1, around=around)
    if not len(cells.P) and around is not None:
        reach = step * np.arange(-NEAR_REACH, NEAR_REACH + 1)
        wide = _in_z(p + np.stack(np.meshgrid(reach, reach, reach, indexing="ij"),
                                  -1).reshape(-1, 3), *z)
        cells = best_feasible(checker, bases, wide, k=len(wide), around=around)
        if len(cells.P):
            return cells.P[int(np.argmin(np.linalg.norm(cells.P - p, axis=1)))]
        cells = best_feasible(checker, bases, P, k=1)
    return cells.P[0] if len(cells.P) else p


EE_STEP_WEIGHT = 5.0  # cost of the end-effector's squared step in the DP [1/m²] (docs/planner.md)


def dp_path(cands: list[Cells], start: np.ndarray, goal: np.ndarray | None, max_step: float,
            step_weight: float = EE_STEP_WEIGHT) -> np.ndarray | None:
    """Indices of the chosen cell per waypoint maximising ``Σγ − step_weight Σ‖ΔP‖²`` under
    ``‖ΔP‖ ≤ max_step`` [m] (``step_weight`` [1/m²]: the squared steps keep the end-effector
    from zig-zagging between γ maxima; a straight, evenly paced path has the smallest sum).

    Waypoint 0 is fixed at ``start`` and, when ``goal`` is given, the last at ``goal``; their
    candidate lists must then hold just that point. Returns None when no sequence meets the bound.
    """
    del start, goal  # the caller puts them in the candidate lists
    if not (np.isfinite(step_weight) and step_weight >= 0.0):
        raise ValueError(f"step_weight = {step_weight!r}: expected a finite number >= 0")
    score = cands[0].gamma.astype(float).copy()
    back: list[np.ndarray] = []
    for q in range(1, len(cands)):
        d = np.linalg.norm(cands[q].P[:, None, :] - cands[q - 1].P[None, :, :], axis=-1)
        total = np.where(d <= max_step, score[None, :] - step_weight * d**2, -np.inf)
        prev = np.argmax(total, axis=1)
        score = total[np.arange(len(prev)), prev] + cands[q].gamma
        back.append(prev)
        if not np.isfinite(score).any():
            return None
    idx = [int(np.argmax(score))]
    for prev in reversed(back):
        idx.append(int(prev[idx[-1]]))
    return np.array(idx[::-1])
