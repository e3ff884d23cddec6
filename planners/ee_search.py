"""End-effector search (paper Algorithm 4) and the dynamic-programming variant.

For a base configuration, the end-effector may sit in any cell of a grid over the region between
the bases (their bounding box, from just above the ground to the upper exit height) that
satisfies eq. 5–7; Algorithm 4 takes the cell of maximal γ = γ_k + γ_s. We search coarse to fine:
a grid of ``2·grid_step``, then two local refinements at ``grid_step`` and ``grid_step/2`` around
the best feasible cell (``scripts/check_ee_search.py`` compares it with the full fine grid).

:func:`dp_path` chooses the whole path at once: among the best feasible cells of every waypoint,
the sequence that maximises Σγ with every end-effector step at most ``max_step``, so that the
end-effector does not jump between far-apart maxima.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcdpr_gym.model.indices import performance
from planners.validity import Checker

LAZY_BATCH = 48  # cells checked for eq. 5–7 at a time, in γ order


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


def best_feasible(checker: Checker, bases: np.ndarray, P: np.ndarray, k: int = 1) -> Cells:
    """The ``k`` feasible cells (eq. 5–7) of highest γ among ``P (N, 3)``, checked lazily."""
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
        ok = idx[checker.ee_margins(bases, P[idx]) > 0.0]
        found.extend(ok.tolist())
        if len(found) >= k:
            break
    found = found[:k]
    return Cells(P[found], g[found])


def z_range(checker: Checker) -> tuple[float, float]:
    """Heights [m] the end-effector centre may take: clear of the ground to the upper exits."""
    robot = checker.preset.robot
    return 0.5 * robot.ee_size + 0.05, robot.exit_heights[1]


def search(checker: Checker, bases: np.ndarray, step: float, k: int = 1) -> Cells:
    """Algorithm 4, coarse to fine: best feasible cells for base poses ``(4, 3)``."""
    z_lo, z_hi = z_range(checker)
    coarse = best_feasible(checker, bases, grid(bases, 2 * step, z_lo, z_hi), k=k)
    if len(coarse.P) == 0:
        return coarse
    refined = [_refine(checker, bases, p, step) for p in coarse.P]
    P = np.array([r[0] for r in refined])
    g = np.array([r[1] for r in refined])
    order = np.argsort(-g, kind="stable")
    return Cells(P[order], g[order])


def _refine(checker: Checker, bases: np.ndarray, p: np.ndarray, step: float
            ) -> tuple[np.ndarray, float]:
    """Local 3×3×3 refinements at ``step`` and ``step/2`` around a feasible cell."""
    best_p = p
    best_g = float(performance(bases, p, checker.preset.robot)[2])
    offsets = np.stack(np.meshgrid(*[[-1.0, 0.0, 1.0]] * 3, indexing="ij"), -1).reshape(-1, 3)
    for h in (step, step / 2):
        cells = best_feasible(checker, bases, best_p + h * offsets, k=1)
        if len(cells.P) and cells.gamma[0] > best_g:
            best_p, best_g = cells.P[0], float(cells.gamma[0])
    return best_p, best_g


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
