"""Every constraint of the paper (eq. 2–7, and the arena) as a signed margin, batched.

A margin is positive when the constraint is satisfied, and its size says by how much, so callers
can both test and rank states. Units: metres, except eq. 4 (radians) and eq. 7 (newtons, see
:func:`mcdpr_gym.model.statics.wrench_feasibility`). Strict constraints (eq. 2–5, 7) need
``margin > 0``; the cable-length bounds (eq. 6) and the arena accept ``margin = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from mcdpr_gym.config import ConstraintConfig, RobotConfig
from mcdpr_gym.model.collision import box_cylinder_distance, segment_cylinder_distance
from mcdpr_gym.model.geometry import anchor_points
from mcdpr_gym.model.indices import CableState, cable_state
from mcdpr_gym.model.statics import wrench_margin

BASE_PAIRS = tuple(combinations(range(4), 2))  # order of the eq. 2 margins


@dataclass(frozen=True)
class ConstraintInfo:
    """What a margin means: the paper's equation, strictness and unit."""

    eq: str
    strict: bool
    unit: str
    text: str


CONSTRAINTS: dict[str, ConstraintInfo] = {
    "base_separation": ConstraintInfo("2", True, "m", "distance between two bases > L_m"),
    "base_obstacle": ConstraintInfo("3", True, "m", "base–obstacle distance > r_m + r_o"),
    "turning": ConstraintInfo("4", True, "rad", "turning angle between segments < β_max"),
    "cable_obstacle": ConstraintInfo("5", True, "m",
                                     "cable / end-effector clearance to obstacles > L_c"),
    "cable_length": ConstraintInfo("6", False, "m", "l_min ≤ cable length ≤ l_max"),
    "wrench": ConstraintInfo("7", True, "N", "equilibrium tensions exist, no base tips"),
    "arena": ConstraintInfo("—", False, "m", "bases inside the arena"),
}


def base_separation_margin(bases_xy: np.ndarray, L_m: float) -> np.ndarray:
    """Eq. 2: ``‖m_h − m_j‖ − L_m`` [m] for the six pairs :data:`BASE_PAIRS`, ``(..., 6)``."""
    i, j = np.array(BASE_PAIRS).T
    return np.linalg.norm(bases_xy[..., i, :2] - bases_xy[..., j, :2], axis=-1) - L_m


def base_obstacle_margin(bases_xy: np.ndarray, obstacles: np.ndarray, r_m: float) -> np.ndarray:
    """Eq. 3: ``‖m_j − o_q‖ − (r_m + r_o)`` [m], shape ``(..., 4, Q)``."""
    d = np.linalg.norm(bases_xy[..., :, None, :2] - obstacles[:, :2], axis=-1)
    return d - (r_m + obstacles[:, 2])


def travel_directions(path_xy: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """Unit directions of travel of each base along a path ``(K, 4, 2)`` → ``(K−1, 4, 2)``.

    A base at rest on a segment keeps the direction of its last motion (zero before it first
    moves), as its heading does (docs/model.md, *Headings*).
    """
    d = np.diff(np.asarray(path_xy, dtype=float)[..., :2], axis=0)
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    unit = np.where(n > eps, d / np.where(n > eps, n, 1.0), 0.0)
    for k in range(1, unit.shape[0]):
        still = n[k, :, 0] <= eps
        unit[k, still] = unit[k - 1, still]
    return unit


def turning_margin(path_xy: np.ndarray, beta_max: float) -> np.ndarray:
    """Eq. 4: ``β_max − angle(d_k, d_k+1)`` [rad] per base, shape ``(K−2, 4)``.

    Segments where a base does not move are skipped (it keeps its heading), so a base that stops
    and later moves on is checked against its last direction of travel.
    """
    unit = travel_directions(path_xy)
    moving = np.linalg.norm(np.diff(np.asarray(path_xy)[..., :2], axis=0), axis=-1) > 1e-9
    cos = np.sum(unit[:-1] * unit[1:], axis=-1)
    angle = np.arccos(np.clip(cos, -1.0, 1.0))
    started = np.linalg.norm(unit[:-1], axis=-1) > 0.0
    return np.where(moving[1:] & started, beta_max - angle, beta_max)


def cable_obstacle_margin(cs: CableState, P: np.ndarray, robot: RobotConfig,
                          obstacles: np.ndarray, L_c: float, cutoff: float = np.inf
                          ) -> np.ndarray:
    """Eq. 5: clearance − ``L_c`` [m] of the 8 cables (rows 0–7) and the cube (row 8) to every
    obstacle, shape ``(..., 9, Q)``.

    Distances are exact (segment–cylinder and box–cylinder); with a finite ``cutoff`` [m], pairs
    certainly farther than ``L_c + cutoff`` report a lower bound instead, which is enough to rank
    and to decide feasibility.
    """
    B = anchor_points(P, robot.anchors)  # (..., 8, 3)
    a = np.broadcast_to(cs.a, np.broadcast_shapes(cs.a.shape, B.shape))
    d_cab = segment_cylinder_distance(B[..., :, None, :], a[..., :, None, :], obstacles,
                                      cutoff=L_c + cutoff)
    d_box = box_cylinder_distance(np.asarray(P, dtype=float)[..., None, :],
                                  0.5 * robot.ee_size, obstacles)
    d_box = np.broadcast_to(d_box, d_cab.shape[:-2] + d_box.shape[-1:])
    return np.concatenate([d_cab, d_box[..., None, :]], axis=-2) - L_c


def cable_length_margin(length: np.ndarray, l_min: float, l_max: float) -> np.ndarray:
    """Eq. 6: ``min(‖l‖ − l_min, l_max − ‖l‖)`` [m] per cable, shape ``(..., 8)``."""
    return np.minimum(length - l_min, l_max - length)


def arena_margin(bases_xy: np.ndarray, arena: np.ndarray, r_m: float) -> np.ndarray:
    """Distance [m] from each base's disc to the arena boundary (inside ≥ 0), ``(..., 4)``, for
    base positions ``(..., 4, ≥2)`` and the arena ``(xmin, ymin, xmax, ymax)``, ``(4,)`` shared
    or ``(..., 4)`` per state."""
    x, y = bases_xy[..., 0], bases_xy[..., 1]
    a = np.asarray(arena, dtype=float)[..., None, :]
    return np.minimum.reduce([x - a[..., 0], a[..., 2] - x, y - a[..., 1], a[..., 3] - y]) - r_m


def _check_state_shapes(bases: np.ndarray, P: np.ndarray, obstacles: np.ndarray,
                        arena: np.ndarray) -> None:
    """``ValueError`` naming the argument of :func:`state_margins` whose shape is not its own."""
    if bases.ndim < 2 or bases.shape[-2:] != (4, 3):
        raise ValueError(f"bases: expected shape (..., 4, 3) [m, rad], got {bases.shape}")
    if P.ndim < 1 or P.shape[-1] != 3:
        raise ValueError(f"P: expected shape (..., 3) [m], got {P.shape}")
    if obstacles.size % 4 or obstacles.ndim > 2 or (obstacles.ndim == 2 and obstacles.size
                                                    and obstacles.shape[1] != 4):
        raise ValueError(f"obstacles: expected shape (Q, 4) rows [x, y, r, h] [m], got "
                         f"{obstacles.shape}")
    if arena.shape != (4,):
        raise ValueError(f"arena: expected shape (4,) [xmin, ymin, xmax, ymax] [m], got "
                         f"{arena.shape}")


def state_margins(bases: np.ndarray, P: np.ndarray, robot: RobotConfig,
                  limits: ConstraintConfig, obstacles: np.ndarray, arena: np.ndarray,
                  with_wrench: bool = True) -> dict[str, np.ndarray]:
    """All per-state margins (every constraint but eq. 4, which needs a path) of a batch.

    Args:
        bases: base poses ``(..., 4, 3)`` [m, rad]; P: end-effector positions ``(..., 3)`` [m].
        obstacles: ``(Q, 4)`` rows ``[x, y, r, h]`` [m]; arena: ``[xmin, ymin, xmax, ymax]`` [m].
        with_wrench: also solve the eq. 7 LP (one per state, ~1 ms each).
    Returns:
        ``{name: margins}`` with the names of :data:`CONSTRAINTS`.
    """
    bases, P = np.asarray(bases, dtype=float), np.asarray(P, dtype=float)
    obstacles, arena = np.asarray(obstacles, dtype=float), np.asarray(arena, dtype=float)
    _check_state_shapes(bases, P, obstacles, arena)
    obstacles = obstacles.reshape(-1, 4)
    cs = cable_state(bases, P, robot)
    out = {
        "base_separation": base_separation_margin(bases, limits.L_m),
        "base_obstacle": base_obstacle_margin(bases, obstacles, robot.base_radius),
        "arena": arena_margin(bases, arena, robot.base_radius),
        "cable_obstacle": cable_obstacle_margin(cs, P, robot, obstacles, limits.L_c),
        "cable_length": cable_length_margin(cs.length, limits.l_min, limits.l_max),
    }
    if with_wrench:
        out["wrench"] = wrench_margin(cs.u, cs.c0, cs.C, robot)
    return out


def violated(margins: dict[str, np.ndarray], lead_ndim: int = 0) -> dict[str, np.ndarray]:
    """Which constraints a margin dict breaks: ``{name: bool array of the leading shape}``.

    ``lead_ndim`` is the number of batch axes (0 for one state).
    """
    out = {}
    for name, m in margins.items():
        m = np.asarray(m)
        axes = tuple(range(lead_ndim, m.ndim))
        worst = np.min(m, axis=axes) if axes else m
        out[name] = worst <= 0.0 if CONSTRAINTS[name].strict else worst < 0.0
    return out


def column_clearance_margin(bases: np.ndarray, P: np.ndarray, robot: RobotConfig, L_c: float
                            ) -> np.ndarray:
    """Eq. 5 for the robot's own columns: the distance [m] from the end-effector cube at
    ``P (..., 3)`` to every base's lifting column (a vertical cylinder of ``column_radius`` at the
    base's position, from the ground to the upper exit height ``h_2``), less ``L_c``; shape
    ``(..., 4)``, > 0 = clear. The paper's point end-effector never meets a column; our cube,
    which may hang between a base's two exit points, does (docs/model.md, "Model choices").
    ``bases (..., 4, 3)`` broadcasts against ``P``."""
    bases = np.asarray(bases, dtype=float)
    P = np.asarray(P, dtype=float)
    xy = bases[..., :2]
    cyl = np.concatenate([xy, np.full(xy.shape[:-1] + (1,), robot.column_radius),
                          np.full(xy.shape[:-1] + (1,), float(robot.exit_heights[1]))], axis=-1)
    return box_cylinder_distance(P[..., None, :], 0.5 * robot.ee_size, cyl) - L_c
