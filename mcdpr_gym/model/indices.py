"""The global performance index γ = γ_k + γ_s (eq. 16) and one-call evaluation of a state."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcdpr_gym.config import RobotConfig
from mcdpr_gym.model.geometry import cable_vectors, exit_points, lengths_and_units
from mcdpr_gym.model.kinematics import gamma_k, jacobian
from mcdpr_gym.model.tipping import gamma_s, tipping_coefficients

CHUNK = 8192  # cells per pass of a large end-effector grid


@dataclass(frozen=True)
class CableState:
    """What the constraints and indices need about a batch of states (leading axes ``...``)."""

    a: np.ndarray  # exit points (..., 8, 3) [m]
    l: np.ndarray  # cable vectors (..., 8, 3) [m]
    length: np.ndarray  # cable lengths (..., 8) [m]
    u: np.ndarray  # unit cable vectors (..., 8, 3)
    c0: np.ndarray  # gravity tipping moments (..., 4, 3) [N·m]
    C: np.ndarray  # tipping moment per newton (..., 4, 3, 2) [m]


def cable_state(bases: np.ndarray, P: np.ndarray, robot: RobotConfig) -> CableState:
    """Cable geometry and tipping coefficients for base poses ``(..., 4, 3)`` and ``P (..., 3)``."""
    a = exit_points(bases, robot.heights)
    l = cable_vectors(a, P, robot.anchors)
    length, u = lengths_and_units(l)
    c0, C = tipping_coefficients(bases, a, u, robot)
    return CableState(a=a, l=l, length=length, u=u, c0=c0, C=C)


def _poses(name: str, value: object, tail: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float array of shape ``(..., *tail)`` with finite entries; ``ValueError``
    naming ``name`` otherwise (a NaN would give a finite, meaningless γ)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected numbers of shape (..., "
                         f"{', '.join(map(str, tail))}), got {type(value).__name__}") from None
    if arr.ndim < len(tail) or arr.shape[arr.ndim - len(tail):] != tail:
        raise ValueError(f"{name}: expected shape (..., {', '.join(map(str, tail))}), "
                         f"got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: expected finite numbers (NaN or inf found)")
    return arr


def performance(bases: np.ndarray, P: np.ndarray, robot: RobotConfig
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(γ_k, γ_s, γ)`` for base poses ``(..., 4, 3)`` and end-effector positions ``(..., 3)``.

    ``ValueError`` naming ``bases`` or ``P`` for another shape or a non-finite entry.
    Broadcasts: one configuration ``(4, 3)`` against a grid ``(N, 3)`` gives arrays of shape (N,).
    Large grids are evaluated in chunks of :data:`CHUNK` cells, which keeps the temporaries in
    cache (about twice as fast as one pass over 10⁵ cells).
    """
    bases, P = _poses("bases", bases, (4, 3)), _poses("P", P, (3,))
    if bases.ndim == 2 and P.ndim == 2 and len(P) > CHUNK:
        parts = [_performance(bases, P[k: k + CHUNK], robot) for k in range(0, len(P), CHUNK)]
        return tuple(np.concatenate(p) for p in zip(*parts, strict=True))  # type: ignore
    return _performance(bases, P, robot)


def _performance(bases: np.ndarray, P: np.ndarray, robot: RobotConfig
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`performance` of checked float arrays, in one pass."""
    cs = cable_state(bases, P, robot)
    gk = gamma_k(jacobian(cs.u))
    gs = gamma_s(cs.c0, cs.C, robot.t_min, robot.t_max)
    return gk, gs, gk + gs
