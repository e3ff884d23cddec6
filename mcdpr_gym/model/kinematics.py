"""Kinematic Jacobian and the kinematic index γ_k (paper eq. 8–11), batched."""

from __future__ import annotations

import numpy as np


def jacobian(u: np.ndarray) -> np.ndarray:
    """The paper's Jacobian ``J`` (eq. 8–9): rows ``u_ijᵀ``, shape ``(..., 8, 3)``.

    With ``l_ij = a_ij − P − b_ij``, the cable-length rates are ``d‖l_ij‖/dt = −u_ijᵀ Ṗ``:
    the paper's ``J Ṗ = l̇`` holds with cable speeds counted as reeling in. The sign does not
    change κ or γ_k. The wrench matrix of the statics is ``W = Jᵀ`` (``Σ t_ij u_ij = W t``).
    """
    return u


def sym3_eigvals(A: np.ndarray) -> np.ndarray:
    """Eigenvalues, ascending, of symmetric 3×3 matrices ``(..., 3, 3)`` in closed form.

    Smith's trigonometric method (Comm. ACM 1961); about 10× faster than ``eigvalsh`` on
    large batches, accurate to ~1e-12 relative for the well-scaled ``JᵀJ`` used here.
    """
    a00, a11, a22 = A[..., 0, 0], A[..., 1, 1], A[..., 2, 2]
    a01, a02, a12 = A[..., 0, 1], A[..., 0, 2], A[..., 1, 2]
    q = (a00 + a11 + a22) / 3.0
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
           + a02 * (a01 * a12 - b11 * a02))
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(p > 0.0, det / (2.0 * p**3), 0.0)
    phi = np.arccos(np.clip(r, -1.0, 1.0)) / 3.0
    e_max = q + 2.0 * p * np.cos(phi)
    e_min = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    e_mid = 3.0 * q - e_max - e_min
    return np.stack([e_min, e_mid, e_max], axis=-1)


def gram(J: np.ndarray) -> np.ndarray:
    """``JᵀJ`` for ``J (..., m, 3)``, shape ``(..., 3, 3)``."""
    return np.matmul(np.swapaxes(J, -1, -2), J)


def gamma_k(J: np.ndarray) -> np.ndarray:
    """Kinematic index ``γ_k = 1/κ = sqrt(λ_min / λ_max)`` of ``JᵀJ`` (eq. 10–11), in [0, 1].

    ``J`` is ``(..., 8, 3)``; the result is ``(...)``. A rank-deficient Jacobian gives 0.
    """
    lam = sym3_eigvals(gram(J))
    lam_min = np.clip(lam[..., 0], 0.0, None)
    lam_max = lam[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(lam_max > 0.0, np.sqrt(lam_min / lam_max), 0.0)
    return np.clip(g, 0.0, 1.0)
