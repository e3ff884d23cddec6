"""Shortcutting of the bases' RRT path: fewer, straighter segments before smoothing.

Not in the paper, which smooths the raw RRT path and admits that the spline may then break a
constraint. A zig-zag path makes each base turn on the spot at every waypoint, and tipping
depends on the heading, so the trajectory between two feasible waypoints can tip. Greedy
shortcutting (from each kept vertex, jump to the farthest vertex within ``LOOKAHEAD`` whose
straight connection, resampled at steps of at most ``η`` per base, passes eq. 2–4, the arena
and has an end-effector witness at every new vertex) removes most of those turns and shortens
the path (eq. 15). Arrived bases stay where they are.
"""

from __future__ import annotations

import numpy as np

from mcdpr_gym.model import kernels
from planners import rrt_kernels
from planners.rrt import BaseRRT, vertex_headings

LOOKAHEAD = 24  # vertices ahead tried per jump


def resample(M0: np.ndarray, M1: np.ndarray, eta: float) -> np.ndarray:
    """States ``(n, 4, 2)`` from ``M0`` (excluded) to ``M1`` (included), every base moving at most
    ``eta`` [m] per step, all bases linearly in step."""
    n = max(1, int(np.ceil(np.max(np.linalg.norm(M1 - M0, axis=-1)) / eta - 1e-9)))
    s = np.arange(1, n + 1)[:, None, None] / n
    return M0 + s * (M1 - M0)


def jump_args(rrt: BaseRRT) -> tuple:
    """What every compiled jump of ``rrt``'s shortcut shares: ``η`` [m], the move checks' and
    the witness's arguments (:func:`planners.rrt_kernels.jump_shortcut`)."""
    return (float(rrt.preset.planner.eta), *rrt.move_args(), *rrt.witness_args())


def _try_jump(rrt: BaseRRT, M0: np.ndarray, d_prev: np.ndarray, th_prev: np.ndarray,
              ee_prev: np.ndarray, M1: np.ndarray, final: bool, shared: tuple | None = None):
    """The resampled states, directions, headings and witnesses of ``M0 → M1``, or None;
    compiled (:func:`planners.rrt_kernels.jump_shortcut`, with ``shared``: :func:`jump_args`,
    made here when None) unless ``MCDPR_KERNELS=numpy``."""
    chk = rrt.checker
    if chk.use_kernels:
        counts = np.zeros(2, dtype=np.int64)
        args = (kernels.arg(M0), kernels.arg(d_prev), kernels.arg(th_prev),
                kernels.arg(ee_prev), kernels.arg(M1), bool(final),
                *(jump_args(rrt) if shared is None else shared), counts)
        states, wit, direction, heading = rrt_kernels.jump_shortcut(*args)
        chk.collision_checks += int(counts[0])
        chk.ee_checks += int(counts[1])
        return (states, direction, heading, wit) if len(states) else None
    states = resample(M0, M1, rrt.preset.planner.eta)
    prev, d_last = M0, d_prev
    for M in states:  # cheap checks first
        if chk.move_violations(prev, M).any() or chk.turn_violations(d_last, prev, M).any():
            return None
        d = M - prev
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        d_last = np.where(n > 1e-12, d / np.where(n > 1e-12, n, 1.0), d_last)
        prev = M
    d = M1 - M0
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    direction = np.where(n > 1e-12, d / np.where(n > 1e-12, n, 1.0), d_prev)
    heading = vertex_headings(d, th_prev)
    witnesses = []
    guess = ee_prev
    for k, M in enumerate(states):
        last = final and k == len(states) - 1
        ee = rrt._witness(np.column_stack([M, heading]), guess, last)
        if ee is None:
            return None
        witnesses.append(ee)
        guess = ee
    return states, direction, heading, np.array(witnesses)


def shortcut_path(rrt: BaseRRT, pos: np.ndarray, ee: np.ndarray, theta0: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Shortcut a feasible path ``pos (Q, 4, 2)`` with witnesses ``ee (Q, 3)``.

    Returns the new positions and witnesses; the original path when no shortcut applies (its own
    edges are always tried last, so the result is never worse than the input).
    """
    Q = len(pos)
    shared = jump_args(rrt) if rrt.checker.use_kernels else None
    out_pos, out_ee = [pos[0]], [ee[0]]
    d_prev, th_prev = np.zeros((4, 2)), np.asarray(theta0, dtype=float)
    i = 0
    while i < Q - 1:
        for j in range(min(Q - 1, i + LOOKAHEAD), i, -1):
            jump = _try_jump(rrt, out_pos[-1], d_prev, th_prev, out_ee[-1], pos[j], j == Q - 1,
                             shared)
            if jump is not None:
                states, d_prev, th_prev, wit = jump
                out_pos.extend(states)
                out_ee.extend(wit)
                i = j
                break
        else:
            return pos, ee  # a junction turned too sharply: keep the RRT's path
    return np.array(out_pos), np.array(out_ee)
