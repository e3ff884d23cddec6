"""Cable geometry (paper eq. 1), batched over any leading axes.

Shapes: ``bases`` is ``(..., 4, 2)`` (x, y) or ``(..., 4, 3)`` (x, y, θ) [m, rad]; the end-effector
position ``P`` is ``(..., 3)`` [m]; cable arrays are ``(..., 8, 3)`` in the cable order
``2·j + i`` (cable i of base j, 0 = lower, 1 = upper). Leading axes broadcast as in NumPy, so one
base configuration ``(4, 3)`` against a grid of positions ``(N, 3)`` gives ``(N, 8, 3)``.
"""

from __future__ import annotations

import numpy as np


def exit_points(bases: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """Cable exit points ``a_ij`` [m], shape ``(..., 8, 3)``.

    The exit points lie on each base's column axis, so the heading does not move them.
    ``heights`` [m] is the per-cable height array of shape (8,) (``RobotConfig.heights``).
    """
    bases = np.asarray(bases, dtype=float)
    xy = np.repeat(bases[..., :2], 2, axis=-2)  # (..., 8, 2)
    z = np.broadcast_to(heights, xy.shape[:-1])
    return np.concatenate([xy, z[..., None]], axis=-1)


def anchor_points(P: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """World anchor points ``B_ij = P + b_ij`` [m], shape ``(..., 8, 3)``."""
    return np.asarray(P, dtype=float)[..., None, :] + anchors


def cable_vectors(a: np.ndarray, P: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """Cable vectors ``l_ij = a_ij − P − b_ij`` [m] (eq. 1), from ``B_ij`` to ``A_ij``."""
    return a - anchor_points(P, anchors)


def lengths_and_units(l: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cable lengths ``‖l_ij‖`` [m], shape ``(..., 8)``, and unit vectors ``u_ij``, ``(..., 8, 3)``.

    A zero-length cable (anchor exactly at its exit point) gets a zero unit vector.
    """
    length = np.sqrt(np.einsum("...k,...k->...", l, l))
    if np.all(length > 0.0):
        return length, l / length[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(length[..., None] > 0.0, l / length[..., None], 0.0)
    return length, u


def rotation_2d(theta: np.ndarray) -> np.ndarray:
    """Planar rotation matrices for headings ``theta`` [rad], shape ``(..., 2, 2)``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def base_to_world(bases: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map base-frame planar points ``(K, 2)`` [m] to the world for every base pose.

    ``bases`` is ``(..., 4, 3)``; the result is ``(..., 4, K, 2)``.
    """
    bases = np.asarray(bases, dtype=float)
    R = rotation_2d(bases[..., 2])  # (..., 4, 2, 2)
    return bases[..., None, :2] + np.einsum("...ab,kb->...ka", R, points)
