"""Validity of base states and moves (eq. 2–4, the arena) and end-effector witnesses (eq. 5–7).

The checker is the planners' one view of the constraints. It wraps :mod:`mcdpr_gym.model` with
exact swept tests for a move of the four bases along straight segments (all bases move at once,
linearly in time), and counts every check for the statistics (``collision_checks``).

The move, turn and end-effector checks run on the compiled kernels of
:mod:`mcdpr_gym.model.kernels` unless ``MCDPR_KERNELS=numpy`` (read when the checker is built),
which selects the NumPy reference below; both give the same flags. Importing this module loads
the kernels from numba's on-disk cache (about 0.3 s; compiled there once, on a cold cache).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mcdpr_gym.config import Preset
from mcdpr_gym.model import kernels
from mcdpr_gym.model.constraints import (
    BASE_PAIRS,
    arena_margin,
    cable_length_margin,
    cable_obstacle_margin,
    column_clearance_margin,
)
from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.model.statics import wrench_capacity_margin
from mcdpr_gym.scenario import Scenario

_PAIR_I, _PAIR_J = np.array(BASE_PAIRS).T

if kernels.enabled():  # load the compiled checks now, not inside the first plan's time limit
    kernels.warm_up()


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance [m] from points ``p`` to segments ``a → b`` (all ``(..., 2)``, broadcasting)."""
    ab = b - a
    ap = p - a
    denom = ab[..., 0] ** 2 + ab[..., 1] ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(denom > 0.0, (ap[..., 0] * ab[..., 0] + ap[..., 1] * ab[..., 1]) / denom, 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.hypot(ap[..., 0] - s * ab[..., 0], ap[..., 1] - s * ab[..., 1])


_INCIDENCE = np.zeros((len(BASE_PAIRS), 4), dtype=bool)  # pair k contains base j
_INCIDENCE[np.arange(len(BASE_PAIRS)), _PAIR_I] = True
_INCIDENCE[np.arange(len(BASE_PAIRS)), _PAIR_J] = True


def _pair_flags(pair_bad: np.ndarray) -> np.ndarray:
    """Per-base flags ``(..., 4)`` from per-pair flags ``(..., 6)`` over ``BASE_PAIRS``: both
    bases of a bad pair."""
    return np.any(pair_bad[..., :, None] & _INCIDENCE, axis=-2)


_NO_LOAD = np.zeros((0, 4, 3))  # ee_margins without extra tipping moments (kernel argument)
ROBUST_SLACK = (0.03, 0.03, 3.0)  # eq. 5 [m], eq. 6 [m], eq. 7 [N] kept at planned waypoints


@dataclass
class Checker:
    """Constraint checks for one scenario and preset, with counters.

    ``slack`` is what the planner keeps in hand at the waypoints it chooses (eq. 5 [m], eq. 6
    [m], eq. 7 [N]), so that the smoothed trajectory between them stays feasible; the dense
    re-check itself uses no slack. ``tip_margin`` [N·m] tightens eq. 7 everywhere, dense
    re-check included: no base may come closer than that to tipping (the paper: 0).
    ``edge_room`` [m]: what the base checks (eq. 3 of states and moves) keep from the obstacles
    beyond ``r_m`` — room for the smoothed spline, which strays from the straight edges that
    were checked; the dense re-check tests eq. 3 itself.
    """

    scenario: Scenario
    preset: Preset
    slack: tuple[float, float, float] = ROBUST_SLACK
    tip_margin: float = 0.0  # eq. 7 with every tipping moment below −tip_margin [N·m]
    edge_room: float = 0.0  # [m] kept beyond eq. 3 by the base checks (not the dense re-check)
    collision_checks: int = 0
    ee_checks: int = 0
    use_kernels: bool = field(default_factory=kernels.enabled)  # False: the NumPy reference
    _obs: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._obs = kernels.arg(np.asarray(self.scenario.obstacles, dtype=float).reshape(-1, 4))
        r_m = self.preset.robot.base_radius
        if not (np.isfinite(self.edge_room) and self.edge_room >= 0.0):
            raise ValueError(f"edge_room = {self.edge_room!r}: expected a finite number >= 0")
        self._clear = r_m + self._obs[:, 2] + self.edge_room  # (Q,) base–obstacle limit [m]
        self.lower = self.scenario.arena[:2] + r_m  # base workspace W_m [m]
        self.upper = self.scenario.arena[2:] - r_m
        robot = self.preset.robot
        self._robot_args = (kernels.arg(robot.heights), kernels.arg(robot.anchors),
                            kernels.arg(robot.contacts), kernels.arg(robot.com_offset),
                            float(robot.base_weight), kernels.arg(-np.asarray(robot.ee_weight)),
                            float(robot.t_min), float(robot.t_max), np.full(3, 0.5 * robot.ee_size))
        self._obs_xy = kernels.arg(self._obs[:, :2])

    # -- bases (eq. 2, 3, arena) --------------------------------------------------------------
    def state_violations(self, M: np.ndarray) -> np.ndarray:
        """Per-base flags ``(4,)``: which bases break eq. 2, eq. 3 or the arena at ``M (4, 2)``."""
        self.collision_checks += 1
        bad = arena_margin(M, self.scenario.arena, self.preset.robot.base_radius) < 0.0
        d = np.linalg.norm(M[:, None, :] - self._obs[None, :, :2], axis=-1)
        bad |= np.any(d <= self._clear, axis=-1)
        sep = np.linalg.norm(M[_PAIR_I] - M[_PAIR_J], axis=-1) <= self.preset.constraints.L_m
        return bad | _pair_flags(sep)

    def move_violations(self, M0: np.ndarray, M1: np.ndarray) -> np.ndarray:
        """Per-base flags ``(..., 4)`` for the straight simultaneous move ``M0 (4, 2)`` →
        ``M1 (..., 4, 2)`` (exact swept tests; a leading axis checks many moves at once).

        Eq. 3: distance from each base's segment to each obstacle centre; eq. 2: the relative
        motion of two bases is a segment too, so its distance to the origin is their closest
        approach; the arena is convex, so the end point decides (the start is a vertex already
        checked). Counts as two collision checks (the end state and the sweep) per move.
        """
        self.collision_checks += 2 * int(np.prod(M1.shape[:-2]))
        if self.use_kernels:
            flat = kernels.arg(np.reshape(M1, (-1, 4, 2)))
            return kernels.move_violations_eq2_3(
                kernels.arg(M0), flat, self.lower, self.upper,
                self._obs_xy, self._clear, float(self.preset.constraints.L_m)
            ).reshape(M1.shape[:-1])
        bad = np.any((M1 < self.lower) | (M1 > self.upper), axis=-1)
        d = point_segment_distance(self._obs[:, :2], M0[:, None, :], M1[..., :, None, :])
        bad |= np.any(d <= self._clear, axis=-1)
        rel0 = M0[_PAIR_I] - M0[_PAIR_J]
        rel1 = M1[..., _PAIR_I, :] - M1[..., _PAIR_J, :]
        close = point_segment_distance(np.zeros(2), rel0, rel1) <= self.preset.constraints.L_m
        return bad | _pair_flags(close)

    def turn_violations(self, d_prev: np.ndarray, M0: np.ndarray, M1: np.ndarray) -> np.ndarray:
        """Eq. 4 per base: the turn from the last direction of travel ``d_prev (4, 2)`` (unit, or
        zero before the first motion) to the move ``M0 → M1`` is at least ``β_max``."""
        if self.use_kernels:
            flat = kernels.arg(np.reshape(M1, (-1, 4, 2)))
            return kernels.turn_violations_eq4(
                kernels.arg(d_prev), kernels.arg(M0),
                flat, float(np.cos(self.preset.constraints.beta_max))).reshape(M1.shape[:-1])
        d = M1 - M0
        n = np.linalg.norm(d, axis=-1)
        moving = (n > 1e-12) & (np.linalg.norm(d_prev, axis=-1) > 0.0)
        cos = np.sum(d * d_prev, axis=-1) / np.where(n > 1e-12, n, 1.0)
        return moving & (cos <= np.cos(self.preset.constraints.beta_max))

    # -- end-effector (eq. 5–7) ---------------------------------------------------------------
    def ee_margins(self, bases: np.ndarray, P: np.ndarray, wrench: bool = True,
                   slack: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   tip_load: np.ndarray | None = None) -> np.ndarray:
        """Smallest margin of eq. 5 and 6 [m] (and eq. 7 [N] when ``wrench``) per end-effector
        position ``P (N, 3)`` for base poses ``bases (4, 3)`` (or ``(N, 4, 3)``), each less its
        ``slack`` (eq. 5 [m], eq. 6 [m], eq. 7 [N]); > 0 = feasible with that much to spare.

        Eq. 5 uses the certified cutoff (exact whenever below ``L_c + slack``): enough to decide,
        and covers the bases' own columns too (the cube keeps ``L_c`` from them,
        :func:`mcdpr_gym.model.constraints.column_clearance_margin`).
        Eq. 7 is only evaluated where eq. 5 and 6 hold (``-inf`` elsewhere). ``tip_load``
        ``(N, 4, 3)`` [N·m]: extra moments about every base's support edges (the inertial load of
        accelerating bases, :func:`mcdpr_gym.model.tipping.inertial_tipping_moments`), added to
        the gravity moments of eq. 12 before eq. 7 is tested.
        """
        P = np.atleast_2d(P)
        self.ee_checks += len(P)
        lim, robot = self.preset.constraints, self.preset.robot
        col = column_clearance_margin(bases, P, robot, lim.L_c).min(axis=-1) - slack[0]
        if self.use_kernels:
            B = kernels.arg(np.reshape(bases, (-1, 4, 3)))
            heights, anchors, contacts, com, weight, f, t_min, t_max, half = self._robot_args
            out = np.minimum(col, kernels.ee_margins_batch(
                B, kernels.arg(P), heights, anchors, contacts, com, weight,
                f, t_min, t_max, half, self._obs, float(lim.L_c), float(lim.l_min),
                float(lim.l_max), np.asarray(slack, dtype=float), float(self.tip_margin),
                _NO_LOAD if tip_load is None else
                kernels.arg(np.broadcast_to(tip_load, (len(P), 4, 3))),
                bool(wrench)))
            if wrench:  # eq. 7 is not evaluated where the geometry fails, as on the NumPy path
                out[col <= 0.0] = -np.inf
            return out
        cs = cable_state(bases, P, robot)
        m5 = cable_obstacle_margin(cs, P, robot, self._obs, lim.L_c, cutoff=slack[0])
        m5 = m5.min(axis=(-1, -2)) if m5.size else np.full(len(P), np.inf)
        m6 = cable_length_margin(cs.length, lim.l_min, lim.l_max).min(axis=-1)
        geo = np.minimum(np.minimum(m5 - slack[0], m6 - slack[1] + 1e-12), col)  # eq. 6: 0 ok
        if not wrench:
            return geo
        out = np.full(len(P), -np.inf)
        ok = np.flatnonzero(geo > 0.0)
        if ok.size:
            c0 = cs.c0[ok] + self.tip_margin
            if tip_load is not None:
                c0 = c0 + np.asarray(tip_load, dtype=float)[ok]
            cap = wrench_capacity_margin(cs.u[ok], c0, cs.C[ok], robot)
            out[ok] = np.minimum(geo[ok], cap - slack[2])
        return out

    def fails_cheap_tests(self, bases: np.ndarray, P: np.ndarray,
                          slack: tuple[float, float, float]) -> np.ndarray:
        """Flags ``(N,)``: ``P (N, 3)`` at base poses ``bases (N, 4, 3)`` fails the columns'
        clearance (eq. 5) or eq. 6 less ``slack``, the first two tests of :meth:`ee_feasible`, so
        it is never feasible. NumPy; not counted as checks (the end-effector search's reference
        path, mirroring :func:`mcdpr_gym.model.kernels.candidate_gamma_batch`)."""
        lim, robot = self.preset.constraints, self.preset.robot
        col = column_clearance_margin(bases, P, robot, lim.L_c).min(axis=-1) - slack[0]
        m6 = cable_length_margin(cable_state(bases, P, robot).length, lim.l_min,
                                 lim.l_max).min(axis=-1) - slack[1] + 1e-12
        return ~((col > 0.0) & (m6 > 0.0))

    def ee_geometry_holds(self, bases: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Flags ``(N,)``: ``ee_margins(bases, P, wrench=False) > 0``, the columns, eq. 5 and eq. 6
        without slack, the end-effector's constraints that do not depend on the tensions
        (:func:`mcdpr_gym.model.kernels.ee_geometry_batch`). Counts ``ee_checks`` as
        :meth:`ee_margins` does."""
        P = np.atleast_2d(P)
        if np.shape(bases)[:-2] not in ((), (len(P),)):
            raise ValueError(f"bases: expected shape (4, 3) or ({len(P)}, 4, 3), got "
                             f"{np.shape(bases)}")
        if not self.use_kernels:
            return self.ee_margins(bases, P, wrench=False) > 0.0
        self.ee_checks += len(P)
        lim, robot = self.preset.constraints, self.preset.robot
        heights, anchors, *_, half = self._robot_args
        return kernels.ee_geometry_batch(
            kernels.arg(np.reshape(bases, (-1, 4, 3))), kernels.arg(P), heights, anchors, half,
            self._obs, float(lim.L_c), float(lim.l_min), float(lim.l_max), np.zeros(3),
            float(robot.column_radius), float(robot.exit_heights[1]))

    def ee_feasible(self, bases: np.ndarray, P: np.ndarray,
                    slack: tuple[float, float, float] = (0.0, 0.0, 0.0),
                    tip_load: np.ndarray | None = None) -> np.ndarray:
        """Flags ``(N,)``: ``ee_margins(bases, P, slack=slack, tip_load=tip_load) > 0``, the same
        verdicts, decided with the kernels' early exits
        (:func:`mcdpr_gym.model.kernels.ee_feasible_batch`), for the searches that need only a
        yes or no. Counts ``ee_checks`` as :meth:`ee_margins` does."""
        if not self.use_kernels:
            return self.ee_margins(bases, P, slack=slack, tip_load=tip_load) > 0.0
        P = np.atleast_2d(P)
        self.ee_checks += len(P)
        lim, robot = self.preset.constraints, self.preset.robot
        heights, anchors, contacts, com, weight, f, t_min, t_max, half = self._robot_args
        return kernels.ee_feasible_batch(
            kernels.arg(np.reshape(bases, (-1, 4, 3))),
            kernels.arg(P), heights, anchors, contacts, com, weight, f,
            t_min, t_max, half, self._obs, float(lim.L_c), float(lim.l_min), float(lim.l_max),
            np.asarray(slack, dtype=float), float(self.tip_margin),
            _NO_LOAD if tip_load is None else
            kernels.arg(np.broadcast_to(tip_load, (len(P), 4, 3))),
            float(robot.column_radius), float(robot.exit_heights[1]))
