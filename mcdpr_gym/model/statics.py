"""Statics of the cable system: wrench feasibility with tipping (eq. 7) and tension distribution.

Equilibrium of the end-effector (translation only): ``W t = f`` with ``W = Jᵀ`` (columns
``u_ij``, 3×8) and ``f = −m_e g`` (the cables carry the weight). Tensions are bounded,
``t_min ≤ t_ij ≤ t_max``, and no base may tip: ``m_Cn(t) = c0 + C·t < 0`` for every base and edge
(see :mod:`mcdpr_gym.model.tipping`). The tipping constraints only involve each base's own two
tensions, so the feasible tensions form the product of the four feasible tension polygons.

Two tools:

* :func:`wrench_feasibility` — the coupled static-and-tipping LP (eq. 7 in docs/model.md,
  *Constraints*) solved with scipy's HiGHS. It returns a *signed margin* ``s*`` [N]: the largest
  ``s`` such that some equilibrium tensions satisfy ``t_min + s ≤ t ≤ t_max − s`` and
  ``m_Cn(t) ≤ −s · 1 m``. The state is feasible iff ``s* > 0``; a negative value says how far it
  is from feasible.
* :func:`closed_form_tensions` — Pott's improved closed-form tension distribution, batched; fast,
  but it knows nothing of tipping, so :func:`tension_distribution` checks tipping and falls back to
  the LP's maximum-margin tensions when the closed form fails.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.optimize import linprog

from mcdpr_gym.config import RobotConfig
from mcdpr_gym.model.tipping import ftp_area, ftp_polygon, tipping_moments

LEVER_REF = 1.0  # [m] converts tipping moments [N·m] into the margin's newtons
BASE_PAIRS_IDX = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
MARGIN_FLOOR = -1.0e4  # [N] lower bound of the LP margin variable (keeps the LP bounded)


@dataclass(frozen=True)
class LPResult:
    """Outcome of the feasibility LP for one state."""

    feasible: bool  # margin > 0
    margin: float  # s* [N]; -inf when no tensions at all give equilibrium (J rank-deficient)
    tensions: np.ndarray  # maximum-margin tensions (8,) [N]; NaN when margin is -inf


def _lp_block(u: np.ndarray, c0: np.ndarray, C: np.ndarray, robot: RobotConfig
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The feasibility LP of one state in the variables ``x = [t_0 … t_7, s]``: ``A_ub (28, 9)``,
    ``b_ub (28,)`` (tension bounds less ``s``, tipping moments below ``−s · LEVER_REF``) and
    ``A_eq (3, 9)`` (equilibrium ``W t = f``)."""
    W = np.asarray(u, dtype=float).T  # (3, 8)
    eye = np.eye(8)
    tip = np.zeros((12, 9))
    for j in range(4):
        tip[3 * j: 3 * j + 3, 2 * j: 2 * j + 2] = C[j]
    tip[:, 8] = LEVER_REF
    A_ub = np.vstack([np.hstack([-eye, np.ones((8, 1))]), np.hstack([eye, np.ones((8, 1))]), tip])
    b_ub = np.concatenate([np.full(8, -robot.t_min), np.full(8, robot.t_max),
                           -np.asarray(c0, dtype=float).reshape(12)])
    return A_ub, b_ub, np.hstack([W, np.zeros((3, 1))])


def _margin_bounds(robot: RobotConfig) -> list[tuple[float | None, float | None]]:
    """Variable bounds of one state's LP: free tensions, ``MARGIN_FLOOR ≤ s ≤ (t_max − t_min)/2``
    [N]."""
    return [(None, None)] * 8 + [(MARGIN_FLOOR, 0.5 * (robot.t_max - robot.t_min))]


def wrench_feasibility(u: np.ndarray, c0: np.ndarray, C: np.ndarray,
                       robot: RobotConfig) -> LPResult:
    """Solve the coupled static-and-tipping LP for one state.

    Args:
        u: unit cable vectors (8, 3); c0: (4, 3) [N·m]; C: (4, 3, 2) [m] (tipping coefficients).
    """
    A_ub, b_ub, A_eq = _lp_block(u, c0, C, robot)
    cost = np.zeros(9)
    cost[8] = -1.0  # maximise s
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=-robot.ee_weight,
                  bounds=_margin_bounds(robot), method="highs")
    if res.status != 0:
        return LPResult(False, -np.inf, np.full(8, np.nan))
    margin = float(res.x[8])
    return LPResult(margin > 0.0, margin, np.asarray(res.x[:8]))


def wrench_feasibility_many(u: np.ndarray, c0: np.ndarray, C: np.ndarray,
                            robot: RobotConfig) -> list[LPResult]:
    """:func:`wrench_feasibility` for ``S`` states ``u (S, 8, 3)``, ``c0 (S, 4, 3)``,
    ``C (S, 4, 3, 2)`` in one HiGHS call: the states' LPs share no variable, so maximising the sum
    of their margins maximises each (one sparse block-diagonal LP instead of ``S`` calls, whose
    cost is mostly scipy's per-call set-up). Where that LP has no solution (a state without any
    equilibrium, whose own LP is infeasible), every state is solved alone. Margins agree with
    the one-state LP to HiGHS's tolerances; where a state's optimum is not unique, its tensions
    may be another optimal vertex."""
    S = len(u)
    if S <= 1:
        return [wrench_feasibility(u[k], c0[k], C[k], robot) for k in range(S)]
    blocks = [_lp_block(u[k], c0[k], C[k], robot) for k in range(S)]
    cost = np.tile(np.r_[np.zeros(8), -1.0], S)
    res = linprog(cost, A_ub=sparse.block_diag([b[0] for b in blocks], format="csr"),
                  b_ub=np.concatenate([b[1] for b in blocks]),
                  A_eq=sparse.block_diag([b[2] for b in blocks], format="csr"),
                  b_eq=np.tile(-robot.ee_weight, S), bounds=_margin_bounds(robot) * S,
                  method="highs")
    if res.status != 0:
        return [wrench_feasibility(u[k], c0[k], C[k], robot) for k in range(S)]
    x = np.asarray(res.x).reshape(S, 9)
    return [LPResult(bool(x[k, 8] > 0.0), float(x[k, 8]), x[k, :8].copy()) for k in range(S)]


def upright_tensions(u: np.ndarray, c0: np.ndarray, C: np.ndarray, robot: RobotConfig,
                     t_ref: np.ndarray, target: float) -> tuple[np.ndarray, float]:
    """Tensions (8,) [N] in equilibrium and within ``[t_min, t_max]`` that keep every tipping
    moment at most ``−m`` with ``m = min(target, m*)`` [N·m] (``m*``: the largest such margin,
    eq. 7), and among those the closest to ``t_ref`` (8,) [N] in the L1 norm; and ``m``.

    Two LPs (HiGHS): the margin first, then the tensions, which keeps them continuous along a
    motion when ``t_ref`` is (a controller's feed-forward that does not jump between vertices).
    ``m = -inf`` and ``t_ref`` clipped when no tensions hold the end-effector at all.
    """
    W = np.asarray(u, dtype=float).T  # (3, 8)
    f = -robot.ee_weight
    tip = np.zeros((12, 8))
    for j in range(4):
        tip[3 * j: 3 * j + 3, 2 * j: 2 * j + 2] = C[j]
    c0 = np.asarray(c0, dtype=float).reshape(12)
    bounds_t = [(robot.t_min, robot.t_max)] * 8
    # 1. x = [t, m]: maximise m ≤ target with C t + m ≤ −c0
    res = linprog(np.r_[np.zeros(8), -1.0], A_ub=np.hstack([tip, np.ones((12, 1))]), b_ub=-c0,
                  A_eq=np.hstack([W, np.zeros((3, 1))]), b_eq=f,
                  bounds=bounds_t + [(MARGIN_FLOOR, target)], method="highs")
    if res.status != 0:
        return np.clip(t_ref, robot.t_min, robot.t_max), -np.inf
    m = float(res.x[8]) - 1e-9 * max(1.0, abs(float(res.x[8])))
    # 2. x = [t, e]: minimise Σ e with |t − t_ref| ≤ e and C t ≤ −c0 − m
    eye = np.eye(8)
    A = np.vstack([np.hstack([tip, np.zeros((12, 8))]), np.hstack([eye, -eye]),
                   np.hstack([-eye, -eye])])
    b = np.r_[-c0 - m, t_ref, -t_ref]
    res2 = linprog(np.r_[np.zeros(8), np.ones(8)], A_ub=A, b_ub=b,
                   A_eq=np.hstack([W, np.zeros((3, 8))]), b_eq=f,
                   bounds=bounds_t + [(0.0, None)] * 8, method="highs")
    t = res2.x[:8] if res2.status == 0 else res.x[:8]
    return np.clip(np.asarray(t, dtype=float), robot.t_min, robot.t_max), m


def wrench_margin(u: np.ndarray, c0: np.ndarray, C: np.ndarray, robot: RobotConfig
                  ) -> np.ndarray:
    """LP margins ``s*`` [N] for a batch: ``u (..., 8, 3)`` → ``(...)``
    (:func:`wrench_feasibility_many`)."""
    lead = u.shape[:-2]
    u2 = u.reshape((-1, 8, 3))
    c02 = np.broadcast_to(c0, lead + (4, 3)).reshape((-1, 4, 3))
    C2 = np.broadcast_to(C, lead + (4, 3, 2)).reshape((-1, 4, 3, 2))
    out = np.array([r.margin for r in wrench_feasibility_many(u2, c02, C2, robot)])
    return out.reshape(lead)


def closed_form_tensions(u: np.ndarray, robot: RobotConfig, t_ref: np.ndarray | None = None
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Pott's improved closed-form tension distribution, batched over ``u (..., 8, 3)``.

    Starting from a reference ``t_m`` (default: the mid tension; ``t_ref (..., 8)`` [N]
    otherwise), ``t = t_m + W⁺(f − W t_m)``; while a tension leaves
    ``[t_min, t_max]``, the worst one is clamped to its bound and the rest recomputed
    (Pott, "An improved force distribution algorithm for over-constrained cable-driven
    parallel robots", 2013). Tipping is not considered.

    Returns:
        tensions ``(..., 8)`` [N] and ``ok (...)``: True where every tension is within bounds and
        equilibrium holds.
    """
    W = np.swapaxes(np.asarray(u, dtype=float), -1, -2)  # (..., 3, 8)
    lead = W.shape[:-2]
    f = np.broadcast_to(-robot.ee_weight, lead + (3,))
    t_m = np.broadcast_to(0.5 * (robot.t_min + robot.t_max) if t_ref is None else t_ref,
                          lead + (8,))
    active = np.ones(lead + (8,), dtype=bool)
    fixed = np.zeros(lead + (8,))
    t = t_m.copy()
    ok = np.zeros(lead, dtype=bool)
    for _ in range(6):  # at most m − n + 1 rounds
        Wa = W * active[..., None, :]
        rhs = f - np.einsum("...ij,...j->...i", W, np.where(active, t_m, fixed))
        A = np.einsum("...ij,...kj->...ik", Wa, Wa)
        solvable = np.abs(np.linalg.det(A)) > 1e-12
        A = np.where(solvable[..., None, None], A, np.eye(3))
        y = np.linalg.solve(A, rhs[..., None])[..., 0]
        t_new = np.where(active, t_m + np.einsum("...ij,...i->...j", Wa, y), fixed)
        t = np.where(ok[..., None], t, t_new)
        low = robot.t_min - t
        high = t - robot.t_max
        viol = np.where(active, np.maximum(low, high), -np.inf)
        worst = np.argmax(viol, axis=-1)
        worst_v = np.take_along_axis(viol, worst[..., None], -1)[..., 0]
        done = solvable & (worst_v <= 1e-9)
        ok = ok | done
        pending = ~ok & solvable
        if not pending.any():
            break
        sel = np.zeros_like(active)
        np.put_along_axis(sel, worst[..., None], True, -1)
        sel &= pending[..., None]
        clamp = np.clip(t, robot.t_min, robot.t_max)
        fixed = np.where(sel, clamp, fixed)
        active = active & ~sel
    residual = np.linalg.norm(np.einsum("...ij,...j->...i", W, t) - f, axis=-1)
    ok = ok & (residual < 1e-6 * max(1.0, float(np.max(np.abs(f)))))
    return t, ok


def ftp_centres(c0: np.ndarray, C: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """Vertex centroid of each base's feasible tension polygon, as tensions ``(..., 8)`` [N].

    Used as the closed form's reference so that its answer stays clear of tipping; bases whose
    polygon is empty get the mid tension.
    """
    V, k = ftp_polygon(c0, C, robot.t_min, robot.t_max)  # (..., 4, 7, 2)
    mask = (np.arange(V.shape[-2]) < k[..., None])[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        centre = np.sum(V * mask, axis=-2) / k[..., None]
    centre = np.where(k[..., None] > 0, centre, 0.5 * (robot.t_min + robot.t_max))
    return centre.reshape(centre.shape[:-2] + (8,))


@dataclass(frozen=True)
class TensionResult:
    """Tensions for a batch of states, and how they were obtained."""

    tensions: np.ndarray  # (..., 8) [N]
    feasible: np.ndarray  # (...) bool: equilibrium, bounds and no tipping
    method: np.ndarray  # (...) str: "closed-form", "lp" or "infeasible"


def closed_form_upright(u: np.ndarray, c0: np.ndarray, C: np.ndarray, robot: RobotConfig,
                        min_margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form tensions around the centres of the feasible tension polygons, batched, and
    whether they are in equilibrium, within bounds and keep every tipping moment below
    ``−min_margin`` [N·m] (``(..., 8)``, ``(...)``)."""
    t, ok = closed_form_tensions(u, robot, ftp_centres(c0, C, robot))
    return t, ok & np.all(tipping_moments(c0, C, t) < -min_margin, axis=(-1, -2))


def batched_tensions(u: np.ndarray, c0: np.ndarray, C: np.ndarray, robot: RobotConfig
                     ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`closed_form_upright`'s tensions clipped to the bounds and the exact eq. 7 verdict
    (the capacity test of :func:`wrench_capacity_margin` where the closed form fails): no LP,
    so it stays batched. The tensions of a state feasible only by the LP are not in equilibrium."""
    t, ok = closed_form_upright(u, c0, C, robot)
    ok = np.array(ok)
    if not np.all(ok):
        fail = ~ok
        ok[fail] = wrench_capacity_margin(u[fail], c0[fail], C[fail], robot) > 0.0
    return np.clip(t, robot.t_min, robot.t_max), ok


def tension_distribution(u: np.ndarray, c0: np.ndarray, C: np.ndarray,
                         robot: RobotConfig, min_margin: float = 0.0) -> TensionResult:
    """Actual cable tensions: closed form first, the LP where it fails or a base would tip
    (or comes within ``min_margin`` [N·m] of tipping: the LP maximises the margin).

    Infeasible states get the LP's least-violating tensions, clipped to the bounds
    (``feasible = False``, ``method = "infeasible"``), so a simulator always has a tension to apply.
    """
    lead = u.shape[:-2]
    u2 = np.asarray(u, dtype=float).reshape((-1, 8, 3))
    c02 = np.broadcast_to(c0, lead + (4, 3)).reshape((-1, 4, 3))
    C2 = np.broadcast_to(C, lead + (4, 3, 2)).reshape((-1, 4, 3, 2))
    t, ok = closed_form_upright(u2, c02, C2, robot, min_margin)
    method = np.where(ok, "closed-form", "lp").astype(object)
    feasible = ok.copy()
    fail = np.flatnonzero(~ok)
    for k, res in zip(fail, wrench_feasibility_many(u2[fail], c02[fail], C2[fail], robot),
                      strict=True):
        if np.all(np.isfinite(res.tensions)):
            t[k] = np.clip(res.tensions, robot.t_min, robot.t_max)
        feasible[k] = res.feasible
        method[k] = "lp" if res.feasible else "infeasible"
    return TensionResult(tensions=t.reshape(lead + (8,)), feasible=feasible.reshape(lead),
                         method=method.reshape(lead))


def wrench_capacity_margin(u: np.ndarray, c0: np.ndarray, C: np.ndarray, robot: RobotConfig,
                           chunk: int = 256) -> np.ndarray:
    """Batched, exact eq. 7 test: signed distance [N] of the weight to the available wrench set.

    The tensions that keep every base upright form the product of the four feasible tension
    polygons ``F_j``, so the wrenches the cables can hold form the Minkowski sum
    ``Z = Σ_j W_j F_j`` of four planar polygons in R³ (``W_j``: the base's two unit vectors).
    A facet of ``Z`` is either a whole summand (normal ``u_0j × u_1j``) or the sum of two edges of
    different summands (normal ``W_j e × W_k e'``), so ``f = −m_e g`` lies in ``Z`` iff
    ``cᵀ f < h_Z(c) = Σ_j max_{v ∈ F_j} (W_jᵀ c)ᵀ v`` for those few hundred normals ``c``.

    Returns ``min_c (h_Z(c) − cᵀ f)`` over unit normals of both signs, shape ``(...)``: the
    distance from ``f`` to the boundary of ``Z`` when positive (the wrench capacity margin, the
    criterion of Rasheed et al.'s Iterative Algorithm); negative or ``-inf`` when infeasible.
    Positive exactly where :func:`wrench_feasibility` finds ``s* > 0`` (the interior of the
    product polytope maps onto the interior of ``Z`` when ``W`` has rank 3), at a fraction of its
    cost: all states in a few vectorised products instead of one LP each.
    """
    lead = u.shape[:-2]
    u2 = np.reshape(np.asarray(u, dtype=float), (-1, 8, 3))
    c02 = np.reshape(np.broadcast_to(c0, lead + (4, 3)), (-1, 4, 3))
    C2 = np.reshape(np.broadcast_to(C, lead + (4, 3, 2)), (-1, 4, 3, 2))
    out = np.empty(u2.shape[0])
    for k in range(0, u2.shape[0], chunk):
        sl = slice(k, k + chunk)
        out[sl] = _capacity_chunk(u2[sl], c02[sl], C2[sl], robot)
    return out.reshape(lead)


def _capacity_chunk(u: np.ndarray, c0: np.ndarray, C: np.ndarray, robot: RobotConfig
                    ) -> np.ndarray:
    V, k = ftp_polygon(c0, C, robot.t_min, robot.t_max)  # (S, 4, 7, 2), (S, 4)
    K = max(int(k.max()), 1)
    V = V[..., :K, :]
    S = V.shape[0]
    idx = np.arange(K)
    # pad unused vertex slots with vertex 0: duplicates change no support value
    pad = idx >= k[..., None]
    V = np.where(pad[..., None], V[..., :1, :], V)
    nxt = np.where(idx + 1 < k[..., None], idx + 1, 0)
    E2 = np.take_along_axis(V, nxt[..., None], axis=-2) - V  # padded slots give zero edges
    Wj = np.swapaxes(u.reshape(S, 4, 2, 3), -1, -2)  # (S, 4, 3, 2)
    E3 = np.matmul(E2, np.swapaxes(Wj, -1, -2))  # (S, 4, K, 3)
    normals = [np.cross(u[:, 0::2], u[:, 1::2])]  # (S, 4, 3): the summands' planes
    for j, m in BASE_PAIRS_IDX:
        normals.append(np.cross(E3[:, j, :, None, :], E3[:, m, None, :, :]).reshape(S, K * K, 3))
    cand = np.concatenate(normals, axis=1)  # (S, Nc, 3)
    norm = np.linalg.norm(cand, axis=-1)
    good = norm > 1e-12
    # replace degenerate normals by the first good one of the same state (a harmless duplicate)
    first = np.argmax(good, axis=-1)
    fill = np.take_along_axis(cand, first[:, None, None], axis=1)
    cand = np.where(good[..., None], cand / np.where(good, norm, 1.0)[..., None], fill /
                    np.maximum(np.take_along_axis(norm, first[:, None], axis=1), 1e-300)[..., None])
    proj = np.matmul(np.swapaxes(Wj, -1, -2), np.swapaxes(cand, -1, -2)[:, None])  # (S, 4, 2, Nc)
    dots = np.matmul(V, proj)  # (S, 4, K, Nc): reducing over K, not the last axis, is fast
    h_plus = np.sum(np.max(dots, axis=-2), axis=1)  # (S, Nc)
    h_minus = -np.sum(np.min(dots, axis=-2), axis=1)
    cf = cand @ (-robot.ee_weight)
    margin = np.min(np.minimum(h_plus - cf, h_minus + cf), axis=-1)
    area_ok = np.all(ftp_area(c0, C, robot.t_min, robot.t_max) > 0.0, axis=-1)
    lam_min = np.linalg.eigvalsh(np.matmul(np.swapaxes(u, -1, -2), u))[:, 0]
    return np.where(area_ok & (lam_min > 1e-9) & good.any(axis=-1), margin, -np.inf)
