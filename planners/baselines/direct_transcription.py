"""Direct Transcription after Rasheed, Long, Roos, Caro (IROS 2019), as we read it (CasADi + IPOPT).

The trajectory is discretised at the waypoints ``k = 0 … N`` (one ``ΔT`` apart) and optimised as
one nonlinear program:

* **variables**: the base positions ``m_j[k]`` [m], the end-effector ``P[k]`` [m] and the eight
  tensions ``t[k]`` [N] of every waypoint;
* **objective**: ``Σ_k Σ_j ‖m_j[k+1] − m_j[k]‖² + ‖P[k+1] − P[k]‖²`` (path effort) plus
  ``W_TENSION · Σ ‖(t[k] − t_mid) / Δt‖²`` (tensions kept away from their limits, a smooth
  stand-in for the wrench capacity; γ itself is not smooth enough and is only reported);
* **constraints**: start and goal fixed; each base moves at most ``η`` per step and the
  end-effector at most ``EE_STEP``; eq. 2 and eq. 3 as squared distances; the arena as bounds;
  eq. 4 as ``cos β_max·‖d_k‖‖d_{k+1}‖ ≤ d_k·d_{k+1}`` (smoothed); eq. 6 on squared cable lengths;
  eq. 7 with the tensions as variables: ``Σ t_ij u_ij + m_e g = 0``, ``t_min ≤ t ≤ t_max`` and every
  tipping moment (eq. 13, linear in ``t``) ``≤ −TIP_MARGIN``; eq. 5 at ``CABLE_SAMPLES`` points of
  every cable and at the end-effector's centre, against every obstacle: clear horizontally, or
  above it — which of the two is chosen from the initial guess (the disjunction is not smooth).
  Headings (direction of travel) enter the tipping moments; they are fixed from the current
  guess and refreshed in up to ``OUTER`` re-solves.
* **initial guess** (``guess``): by default the path of the adaptive goal-biased RRT (its
  vertices and end-effector witnesses; tensions at mid-range), found with half the time limit —
  so the time reported includes that search. ``guess="straight"``: bases and end-effector on
  straight lines from start to goal (crossing the obstacles), the number of steps set by the
  longest base move at ``0.5·η`` per step; on paper scenario 8 IPOPT reaches a feasible
  solution from it too (168 iterations, ~19 s; slow test).

IPOPT's solution is a set of waypoints; like every planner's path it is then checked exactly
(swept moves, eq. 4, an end-effector witness per state at the true headings) and goes through
the shared end-effector search, smoothing and dense re-check. Everything not stated in the
paper we reproduce (objective weights, margins, sampling of eq. 5, the guess) is our choice.
Needs ``casadi`` (the ``baselines`` extra).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mcdpr_gym.model.geometry import rotation_2d
from planners.baselines import StandInSampler
from planners.rrt import BaseRRT, RRTResult, Tree
from planners.samplers import AdaptiveSampler
from planners.shortcut import resample
from planners.smoothing import move_headings

W_TENSION = 0.05  # weight of the tension-centring term [m² per unit of ((t − t_mid)/Δt)²]
EE_STEP = 0.3  # end-effector step bound between waypoints [m]
TIP_MARGIN = 0.5  # tipping moments kept below −TIP_MARGIN [N·m]
DIST_MARGIN = 0.03  # extra clearance on eq. 2, 3 and 5 [m]
CABLE_SAMPLES = (0.25, 0.5, 0.75, 1.0)  # points along each cable, from the exit point (0) [-]
OUTER = 3  # re-solves with refreshed headings
N_VARS = 19  # variables per waypoint: 8 base coordinates, 3 end-effector, 8 tensions
GUESS_STEP = 0.5  # initial guess: longest base move per step [× η] (room for detours)


def casadi_module():
    """``casadi``, or ``ValueError`` naming the extra."""
    try:
        import casadi
    except ImportError:
        raise ValueError("planner direct-transcription needs 'casadi': "
                         "pip install -e \".[baselines]\"") from None
    return casadi


@dataclass
class DTSampler(StandInSampler):
    """Stands in for the sampler in the plan's stats: the NLP does not sample."""

    name: str = "direct-transcription"


@dataclass
class DirectTranscriptionPlanner(BaseRRT):
    """Bases and end-effector optimised together as one NLP (IPOPT)."""

    guess: str = "rrt"  # initial guess: "rrt" (the adaptive RRT's path) or "straight"

    def solve(self, rng: np.random.Generator, time_limit: float) -> RRTResult:
        """Solve the NLP from the initial guess; ``rng`` seeds the RRT of the "rrt" guess."""
        t0 = time.perf_counter()
        casadi_module()  # fail before any search when casadi is missing
        guess = self._rrt_guess(rng, time_limit) if self.guess == "rrt" else self._guess()
        if isinstance(guess, str):
            return RRTResult(False, guess, Tree(), [], 0, time.perf_counter() - t0)
        M, P, T = guess
        why, iters = "IPOPT found no solution (local infeasibility or its limits)", 0
        for _ in range(OUTER):
            remaining = time_limit - (time.perf_counter() - t0)
            if remaining <= 0:
                why = "time limit reached before IPOPT converged"
                break
            heading = _headings(M, np.asarray(self.checker.scenario.bases_start)[:, 2])
            sol = self._solve_nlp(M, P, T, heading, remaining)
            if sol is None:
                if time.perf_counter() - t0 >= time_limit:
                    why = "time limit reached before IPOPT converged"
                break
            M, P, T, n_it = sol
            iters += n_it
            tree, bad = self._chain(M, P)
            if bad is None:
                return RRTResult(True, "", tree, list(range(tree.n)), iters,
                                 time.perf_counter() - t0, nodes=len(M))
            why = f"the NLP solution breaks {bad}"
        return RRTResult(False, why, Tree(), [], iters, time.perf_counter() - t0, nodes=len(M))

    def _rrt_guess(self, rng: np.random.Generator, time_limit: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | str:
        """The adaptive RRT's path (its vertices, their witnesses, mid-range tensions) as the
        initial guess, or why there is none."""
        rrt = BaseRRT(self.checker, self.preset, AdaptiveSampler()).solve(rng, 0.5 * time_limit)
        if not rrt.success:
            return f"no initial guess: {rrt.message}"
        path = np.array(rrt.path)
        M, P = rrt.tree.pos[path], rrt.tree.ee[path]
        robot = self.preset.robot
        return M, P, np.full((len(M), 8), 0.5 * (robot.t_min + robot.t_max))

    # -- the problem ----------------------------------------------------------------------
    def _guess(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Straight-line guess: bases ``(N+1, 4, 2)``, end-effector ``(N+1, 3)``, tensions."""
        scn, robot = self.checker.scenario, self.preset.robot
        start = np.asarray(scn.bases_start, dtype=float)[:, :2]
        goal = np.asarray(scn.bases_goal, dtype=float)
        eta = self.preset.planner.eta
        n = max(2, int(np.ceil(np.linalg.norm(goal - start, axis=-1).max() / (GUESS_STEP * eta))))
        s = np.linspace(0.0, 1.0, n + 1)
        M = start + s[:, None, None] * (goal - start)
        p0 = np.asarray(scn.ee_start, dtype=float)
        p1 = np.asarray(scn.ee_goal if scn.ee_goal is not None else p0, dtype=float)
        if scn.ee_goal is None:
            p1 = np.append(goal.mean(axis=0), p0[2])
        P = p0 + s[:, None] * (p1 - p0)
        T = np.full((n + 1, 8), 0.5 * (robot.t_min + robot.t_max))
        return M, P, T

    def _solve_nlp(self, M0, P0, T0, heading, budget):
        """One IPOPT solve around the guess; ``(M, P, T, iterations)`` or None. ``budget`` [s]
        covers building the NLP too (IPOPT gets what is left of it)."""
        t_build = time.perf_counter()
        ca = casadi_module()
        K = len(M0)
        x = ca.SX.sym("x", K * N_VARS)
        m = [[x[k * N_VARS + 2 * j: k * N_VARS + 2 * j + 2] for j in range(4)] for k in range(K)]
        P = [x[k * N_VARS + 8: k * N_VARS + 11] for k in range(K)]
        t = [x[k * N_VARS + 11: k * N_VARS + 19] for k in range(K)]
        g = _Constraints()
        self._boundary(g, m, P)
        cost = 0
        for k in range(K):
            if time.perf_counter() - t_build > budget:  # building alone can take seconds
                return None
            end = k in (0, K - 1)  # start and goal are given: no extra margins there
            cost += self._state_constraints(ca, g, m[k], P[k], t[k], heading[k], M0[k], P0[k],
                                            0.0 if end else 1.0)
            if k + 1 < K:
                cost += self._step_constraints(ca, g, m[k], m[k + 1], P[k], P[k + 1])
            if 0 < k < K - 1:
                self._turn_constraint(ca, g, m[k - 1], m[k], m[k + 1])
        x0 = np.concatenate([M0.reshape(K, 8), P0, T0], axis=1).ravel()
        left = budget - (time.perf_counter() - t_build)
        if left <= 0.0:
            return None
        solver = ca.nlpsol("dt", "ipopt", {"x": x, "f": cost, "g": ca.vertcat(*g.expr)},
                           {"print_time": False, "ipopt": {
                               "print_level": 0, "max_iter": 3000, "sb": "yes",
                               # creating the solver takes time too: keep a fifth for it
                               "max_wall_time": float(max(0.8 * left, 1e-3))}})
        res = solver(x0=x0, lbg=np.array(g.lo), ubg=np.array(g.hi))
        stats = solver.stats()
        if not stats.get("success", False):
            return None
        X = np.asarray(res["x"]).reshape(K, N_VARS)
        return X[:, :8].reshape(K, 4, 2), X[:, 8:11], X[:, 11:], int(stats.get("iter_count", 0))

    def _boundary(self, g, m, P) -> None:
        scn = self.checker.scenario
        start = np.asarray(scn.bases_start, dtype=float)[:, :2]
        goal = np.asarray(scn.bases_goal, dtype=float)
        for j in range(4):
            g.eq(m[0][j], start[j])
            g.eq(m[-1][j], goal[j])
        g.eq(P[0], np.asarray(scn.ee_start, dtype=float))
        if scn.ee_goal is not None:
            g.eq(P[-1], np.asarray(scn.ee_goal, dtype=float))

    def _step_constraints(self, ca, g, m0, m1, p0, p1):
        """Step bounds between waypoints; returns the step's effort term."""
        eta = self.preset.planner.eta
        effort = ca.sumsqr(p1 - p0)
        for j in range(4):
            d2 = ca.sumsqr(m1[j] - m0[j])
            g.leq(d2, eta**2)
            effort += d2
        g.leq(ca.sumsqr(p1 - p0), EE_STEP**2)
        return effort

    def _turn_constraint(self, ca, g, m0, m1, m2) -> None:
        """Eq. 4 per base, smoothed: ``cos β·‖a‖‖b‖ ≤ a·b`` with ``‖·‖ = sqrt(·² + ε)``."""
        cos_b = float(np.cos(self.preset.constraints.beta_max))
        for j in range(4):
            a, b = m1[j] - m0[j], m2[j] - m1[j]
            na, nb = ca.sqrt(ca.sumsqr(a) + 1e-8), ca.sqrt(ca.sumsqr(b) + 1e-8)
            g.geq(ca.dot(a, b) - cos_b * na * nb, -1e-6)

    def _state_constraints(self, ca, g, m, P, t, heading, m_guess, P_guess, margin=1.0):
        """Eq. 2, 3, 5, 6, 7 and the arena at one waypoint, with ``margin`` × the margins;
        returns its tension term."""
        chk, robot, lim = self.checker, self.preset.robot, self.preset.constraints
        obs = np.asarray(chk.scenario.obstacles, dtype=float)
        for h in range(4):
            g.bounded(chk.lower, m[h], chk.upper)
            for j in range(h + 1, 4):
                g.geq(ca.sumsqr(m[h] - m[j]), (lim.L_m + margin * DIST_MARGIN)**2)
            for o in obs:
                r = robot.base_radius + o[2] + margin * DIST_MARGIN
                g.geq(ca.sumsqr(m[h] - o[:2]), r**2)
        A, B = self._cable_points(ca, m, P)
        if margin > 0.0:  # at the fixed start and goal these are constants, given feasible
            self._cable_obstacles(ca, g, A, B, P, obs, m_guess, P_guess, margin)
        u = []
        for i in range(8):
            l2 = ca.sumsqr(A[i] - B[i])
            g.bounded(lim.l_min**2, l2, lim.l_max**2)
            u.append((A[i] - B[i]) / ca.sqrt(l2))
        g.eq(sum(t[i] * u[i] for i in range(8)), -robot.ee_weight)
        g.bounded(robot.t_min, t, robot.t_max)
        self._tipping(ca, g, m, t, u, A, heading, margin * TIP_MARGIN)
        dt = robot.t_max - robot.t_min
        return W_TENSION * ca.sumsqr((t - 0.5 * (robot.t_min + robot.t_max)) / dt)

    def _cable_points(self, ca, m, P):
        """Exit points ``A_ij`` and anchors ``B_ij`` as CasADi 3-vectors, cable order 2j+i."""
        robot = self.preset.robot
        heights, b = robot.heights, robot.anchors
        A = [ca.vertcat(m[i // 2], heights[i]) for i in range(8)]
        B = [P + b[i] for i in range(8)]
        return A, B

    def _cable_obstacles(self, ca, g, A, B, P, obs, m_guess, P_guess, margin) -> None:
        """Eq. 5 at sampled cable points and the end-effector centre (active side from the
        guess: clear horizontally, or above the obstacle's top)."""
        robot = self.preset.robot
        L_c = self.preset.constraints.L_c + margin * DIST_MARGIN
        b, h = robot.anchors, robot.heights
        half = 0.5 * robot.ee_size
        for o in obs:
            for i in range(8):
                a_g = np.append(m_guess[i // 2], h[i])
                b_g = P_guess + b[i]
                for s in CABLE_SAMPLES:
                    self._clear_of(ca, g, A[i] + s * (B[i] - A[i]), a_g + s * (b_g - a_g), o,
                                   L_c)
            self._clear_of(ca, g, P, P_guess, o, L_c, r_pad=half * np.sqrt(2.0), z_pad=half)

    @staticmethod
    def _clear_of(ca, g, p, p_guess, o, clearance, r_pad=0.0, z_pad=0.0) -> None:
        """Point ``p`` (a box of half-diagonal ``r_pad`` and half-height ``z_pad`` [m] around
        it) clear of obstacle ``o = (x, y, r, h)`` by ``clearance`` [m]: above it when it is
        above in the guess, else horizontally."""
        horizontal = np.linalg.norm(p_guess[:2] - o[:2]) - o[2] - r_pad
        if horizontal > clearance + 1.0:
            return  # far in the guess: left to the exact check afterwards
        if p_guess[2] - z_pad >= o[3] + clearance:
            g.geq(p[2] - z_pad, o[3] + clearance)
        else:
            g.geq(ca.sumsqr(p[:2] - o[:2]), (o[2] + r_pad + clearance)**2)

    def _tipping(self, ca, g, m, t, u, A, heading, tip_margin) -> None:
        """Eq. 13 for every base and support edge, headings fixed: ``c0 + C·t ≤ −tip_margin``."""
        robot = self.preset.robot
        R = rotation_2d(np.asarray(heading, dtype=float))  # (4, 2, 2)
        com = np.asarray(robot.com_offset, dtype=float)
        for j in range(4):
            cw = robot.contacts @ R[j].T  # (3, 2) contacts relative to the base [m]
            c = [ca.vertcat(m[j] + cw[n], 0.0) for n in range(3)]
            gj = ca.vertcat(m[j] + R[j] @ com[:2], com[2])
            for n in range(3):
                edge = R[j] @ (robot.contacts[(n + 1) % 3] - robot.contacts[n])
                u_c = np.append(edge / np.linalg.norm(edge), 0.0)
                r = gj - c[n]
                moment = -robot.base_weight * (u_c[0] * r[1] - u_c[1] * r[0])
                for i in range(2):
                    k = 2 * j + i
                    moment += ca.dot(u[k], ca.cross(ca.DM(u_c), c[n] - A[k])) * t[k]
                g.leq(moment, -tip_margin)

    # -- exact validation -----------------------------------------------------------------
    def _chain(self, M: np.ndarray, P: np.ndarray) -> tuple[Tree, str | None]:
        """The solution as a chain of vertices ≤ η apart, checked exactly, with witnesses."""
        scn = self.checker.scenario
        goal = np.asarray(scn.bases_goal, dtype=float)
        start = np.asarray(scn.bases_start, dtype=float)
        M = M.copy()
        M[0], M[-1] = start[:, :2], goal  # exact ends (IPOPT meets equalities to ~1e-9)
        tree = Tree()
        tree.add(start[:, :2], np.zeros((4, 2)), start[:, 2], -1, 0.0,
                 np.zeros(4, dtype=bool), scn.ee_start)
        for k in range(1, len(M)):
            steps = resample(M[k - 1], M[k], self.preset.planner.eta)
            for s, M1 in enumerate(steps):
                final = k == len(M) - 1 and s == len(steps) - 1
                failed = self.append_checked(tree, M1, P[k], final)
                if failed == "move":
                    return tree, f"eq. 2–4 or the arena on the move to waypoint {k}"
                if failed:
                    return tree, f"eq. 5–7 (no end-effector position) at waypoint {k}"
        return tree, None


class _Constraints:
    """Constraint expressions with their bounds, collected for ``casadi.nlpsol``."""

    def __init__(self) -> None:
        self.expr: list = []
        self.lo: list[float] = []
        self.hi: list[float] = []

    def bounded(self, lo, e, hi) -> None:
        """``lo ≤ e ≤ hi`` element-wise (scalars or arrays broadcast to ``e``)."""
        n = e.numel()
        self.expr.append(e)
        self.lo.extend(np.broadcast_to(np.asarray(lo, dtype=float), (n,)).tolist())
        self.hi.extend(np.broadcast_to(np.asarray(hi, dtype=float), (n,)).tolist())

    def eq(self, e, value) -> None:
        self.bounded(value, e, value)

    def geq(self, e, lo) -> None:
        self.bounded(lo, e, np.inf)

    def leq(self, e, hi) -> None:
        self.bounded(-np.inf, e, hi)


def _headings(M: np.ndarray, theta0: np.ndarray) -> np.ndarray:
    """Headings ``(K, 4)`` [rad] at waypoints ``M (K, 4, 2)`` as the exact check sees them: the
    direction of the move into waypoint k (``θ0`` at the start), held while a base is still."""
    out = np.empty(M.shape[:2])
    last = np.asarray(theta0, dtype=float).copy()
    out[0] = last
    for k in range(1, len(M)):
        last = out[k] = move_headings(M[k] - M[k - 1], last, eps=1e-9)
    return out
