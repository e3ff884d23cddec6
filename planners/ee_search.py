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

from dataclasses import dataclass

import numpy as np

from mcdpr_gym.model.indices import performance
from planners.validity import Checker

LAZY_BATCH = 12  # cells checked for eq. 5–7 at a time, in γ order


@dataclass(frozen=True)
class Cells:
    """Feasible end-effector cells of one waypoint, best γ first."""

    P: np.ndarray  # (K, 3) [m]
    gamma: np.ndarray  # (K,)


def grid(bases: np.ndarray, step: float, z_lo: float, z_hi: float) -> np.ndarray:
    """Cell centres ``(N, 3)`` [m] over the bases' bounding box, ``step`` [m] apart."""
    lo, hi = bases[:, :2].min(axis=0), bases[:, :2].max(axis=0)
    axes = [np.arange(lo[k] + step / 2, hi[k], step) for k in range(2)]
    axes.append(np.arange(z_lo, z_hi + 1e-9, step))
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack(mesh, axis=-1).reshape(-1, 3)


def best_feasible(checker: Checker, bases: np.ndarray, P: np.ndarray, k: int = 1,
                  around: np.ndarray | None = None) -> Cells:
    """The ``k`` feasible cells (eq. 5–7) of highest γ among ``P (N, 3)``, checked lazily.

    γ is taken at ``bases (4, 3)``; with ``around (S, 4, 3)``, a cell must be feasible for every
    one of those base poses too.
    """
    if len(P) == 0:
        return Cells(np.zeros((0, 3)), np.zeros(0))
    _, _, g = performance(bases, P, checker.preset.robot)
    order = np.argsort(-g, kind="stable")
    found: list[int] = []
    for s in range(0, len(order), LAZY_BATCH):
        idx = order[s: s + LAZY_BATCH]
        idx = idx[g[idx] > 0.0]
        if idx.size == 0:
            break
        ok = idx[_margins_all_poses(checker, bases, around, P[idx]) > 0.0]
        found.extend(ok.tolist())
        if len(found) >= k:
            break
    found = found[:k]
    return Cells(P[found], g[found])


def _margins_all_poses(checker: Checker, bases: np.ndarray, around: np.ndarray | None,
                       P: np.ndarray) -> np.ndarray:
    """Worst robust margin of cells ``P (n, 3)`` over ``bases`` and the ``around`` poses, in one
    batched call (stacking the poses keeps the per-call overhead down)."""
    poses = bases[None] if around is None else np.concatenate([bases[None], around], axis=0)
    S, n = len(poses), len(P)
    B = np.repeat(poses, n, axis=0)  # (S·n, 4, 3)
    m = checker.ee_margins(B, np.tile(P, (S, 1)), slack=checker.slack)
    return m.reshape(S, n).min(axis=0)


def z_range(checker: Checker) -> tuple[float, float]:
    """Heights [m] the end-effector centre may take: clear of the ground to the upper exits."""
    robot = checker.preset.robot
    return 0.5 * robot.ee_size + 0.05, robot.exit_heights[1]


def search(checker: Checker, bases: np.ndarray, step: float, k: int = 1,
           extra: np.ndarray | None = None, around: np.ndarray | None = None) -> Cells:
    """Algorithm 4, coarse to fine: best feasible cells for base poses ``(4, 3)``.

    ``extra (E, 3)`` are candidates added to the coarse grid (the RRT's witness, known feasible).
    """
    z_lo, z_hi = z_range(checker)
    cells = grid(bases, 2 * step, z_lo, z_hi)
    if extra is not None:
        cells = np.vstack([cells, np.atleast_2d(extra)])
    coarse = best_feasible(checker, bases, cells, k=k, around=around)
    if len(coarse.P) == 0:
        return coarse
    refined = [_refine(checker, bases, p, step, around) for p in coarse.P[:1]]
    refined += [(p, g) for p, g in zip(coarse.P[1:], coarse.gamma[1:], strict=True)]
    P = np.array([r[0] for r in refined])
    g = np.array([r[1] for r in refined])
    if extra is not None and k > 1:  # keep the extra candidates in the list if feasible
        keep = best_feasible(checker, bases, np.atleast_2d(extra), k=len(np.atleast_2d(extra)),
                             around=around)
        P, g = np.vstack([P, keep.P]), np.concatenate([g, keep.gamma])
    order = np.argsort(-g, kind="stable")
    return Cells(P[order], g[order])


def _refine(checker: Checker, bases: np.ndarray, p: np.ndarray, step: float,
            around: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Local 3×3×3 refinement at ``step`` around a feasible cell found at ``2·step``."""
    best_p = p
    best_g = float(performance(bases, p, checker.preset.robot)[2])
    offsets = np.stack(np.meshgrid(*[[-1.0, 0.0, 1.0]] * 3, indexing="ij"), -1).reshape(-1, 3)
    for h in (step,):
        cells = best_feasible(checker, bases, best_p + h * offsets, k=1, around=around)
        if len(cells.P) and cells.gamma[0] > best_g:
            best_p, best_g = cells.P[0], float(cells.gamma[0])
    return best_p, best_g


def near_point(checker: Checker, bases: np.ndarray, p: np.ndarray, step: float) -> np.ndarray:
    """The feasible cell of highest γ within ``step`` [m] of ``p`` (a 5×5×5 local grid), or ``p``
    itself when none is: the end-effector for a knot inserted by the repair."""
    offsets = np.stack(np.meshgrid(*[np.linspace(-step, step, 5)] * 3, indexing="ij"),
                       -1).reshape(-1, 3)
    cells = best_feasible(checker, bases, p + offsets, k=1)
    return cells.P[0] if len(cells.P) else p


def dp_path(cands: list[Cells], start: np.ndarray, goal: np.ndarray | None, max_step: float
            ) -> np.ndarray | None:
    """Indices of the chosen cell per waypoint maximising Σγ under ``‖ΔP‖ ≤ max_step``.

    Waypoint 0 is fixed at ``start`` and, when ``goal`` is given, the last at ``goal``; their
    candidate lists must then hold just that point. Returns None when no sequence meets the bound.
    """
    del start, goal  # the caller puts them in the candidate lists
    score = cands[0].gamma.astype(float).copy()
    back: list[np.ndarray] = []
    for q in range(1, len(cands)):
        d = np.linalg.norm(cands[q].P[:, None, :] - cands[q - 1].P[None, :, :], axis=-1)
        total = np.where(d <= max_step, score[None, :], -np.inf)
        prev = np.argmax(total, axis=1)
        score = total[np.arange(len(prev)), prev] + cands[q].gamma
        back.append(prev)
        if not np.isfinite(score).any():
            return None
    idx = [int(np.argmax(score))]
    for prev in reversed(back):
        idx.append(int(prev[idx[-1]]))
    return np.array(idx[::-1])
