"""Goal-biased RRT for the four bases (paper Algorithms 1 and 3), sampler-agnostic.

The state is ``M = [m_1 … m_4] ∈ R⁸``. Each iteration: draw ``M_rand`` from the sampler, find
``M_nearest`` among the vertices in range, ``Steer`` every base that has not arrived by at most
``η`` towards its sample (arrived bases stay fixed; a base that comes within ``η/2`` of its goal
snaps onto it), check eq. 2–4 and the arena on the new vertex and the straight move to it, and
keep it only if some end-effector position satisfies eq. 5–7 for it (the *witness*); then choose
the cheapest valid parent within ``r_c`` (RRT*-style, cost eq. 15). Once a base arrives, Nearest
only considers descendants of that vertex (the paper's ``T.V[V_j …]``). The search stops when all
four bases have arrived. See docs/planner.md for the step-by-step reconstruction.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from mcdpr_gym.config import ATTEMPT_ITERATIONS, Preset
from mcdpr_gym.model import kernels
from planners import rrt_kernels
from planners.samplers import Sampler, SamplingContext
from planners.validity import Checker

SNAP = rrt_kernels.SNAP  # a base within SNAP·η of its goal moves onto it [-]
ROUTE_FAILS = 3  # a route walk gives up after this many failed steps in a row [-]
_NO_LOAD = np.zeros((0, 4, 3))  # no inertial tipping load at a vertex [N·m]

if kernels.enabled():  # load the compiled loop now, not inside the first plan's time limit
    rrt_kernels.warm_up()


def _witness_grid(bases: np.ndarray) -> np.ndarray:
    """36 end-effector candidates over the formation: a 3 × 3 horizontal grid × 4 heights [m]."""
    lo, hi = bases[:, :2].min(axis=0), bases[:, :2].max(axis=0)
    xs = np.linspace(lo[0], hi[0], 5)[1:-1]
    ys = np.linspace(lo[1], hi[1], 5)[1:-1]
    zs = np.array([0.7, 1.0, 0.5, 1.3])
    mesh = np.meshgrid(zs, xs, ys, indexing="ij")
    return np.stack([mesh[1], mesh[2], mesh[0]], axis=-1).reshape(-1, 3)


def vertex_headings(d: np.ndarray, prev: np.ndarray) -> np.ndarray:
    """:func:`planners.smoothing.move_headings` of the moves ``d (4, 2)`` [m] to a new vertex
    (``prev (4,)`` [rad] for a base that stays), base by base with libm's ``atan2``, as the
    compiled loop computes them: NumPy's vectorised ``arctan2`` differs from it in the last bit
    for about 7 % of the inputs."""
    return np.array([math.atan2(y, x) if math.sqrt(x * x + y * y) > 1e-12 else float(p)
                     for (x, y), p in zip(d.tolist(), prev, strict=True)])


def restarted(restarts: int, after: int) -> str:
    """What a result's message adds for the trees a search gave up (``restart_after``)."""
    if not restarts:
        return ""
    return (f" ({restarts} restart{'s' if restarts > 1 else ''}: a tree that added no vertex in "
            f"{after} iteration{'s' if after > 1 else ''} was given up; the vertices counted "
            "are the last tree's)")


def edge_cost(M0: np.ndarray, M1: np.ndarray) -> np.ndarray:
    """Eq. 15 for one edge: summed distance [m] the four bases travel, batched over leading axes."""
    return np.sum(np.linalg.norm(M1 - M0, axis=-1), axis=-1)


@dataclass
class Tree:
    """Vertices of the search tree in preallocated, growing arrays."""

    capacity: int = 1024
    n: int = 0
    pos: np.ndarray = field(init=False)  # (cap, 4, 2) [m]
    direction: np.ndarray = field(init=False)  # (cap, 4, 2) last unit direction of travel
    heading: np.ndarray = field(init=False)  # (cap, 4) [rad]
    parent: np.ndarray = field(init=False)  # (cap,) −1 for the root
    cost: np.ndarray = field(init=False)  # (cap,) eq. 15 from the root [m]
    arrived: np.ndarray = field(init=False)  # (cap, 4) bool
    goal_extended: np.ndarray = field(init=False)  # (cap, 4) bool
    tries: np.ndarray = field(init=False)  # (cap, 4)
    fails: np.ndarray = field(init=False)  # (cap, 4)
    ee: np.ndarray = field(init=False)  # (cap, 3) end-effector witness [m]

    def __post_init__(self) -> None:
        c = self.capacity
        self.pos = np.zeros((c, 4, 2))
        self.direction = np.zeros((c, 4, 2))
        self.heading = np.zeros((c, 4))
        self.parent = np.full(c, -1)
        self.cost = np.zeros(c)
        self.arrived = np.zeros((c, 4), dtype=bool)
        self.goal_extended = np.zeros((c, 4), dtype=bool)
        self.tries = np.zeros((c, 4), dtype=np.int64)
        self.fails = np.zeros((c, 4), dtype=np.int64)
        self.ee = np.zeros((c, 3))

    def _grow(self) -> None:
        for name in ("pos", "direction", "heading", "parent", "cost", "arrived",
                     "goal_extended", "tries", "fails", "ee"):
            arr = getattr(self, name)
            new = np.zeros((2 * len(arr),) + arr.shape[1:], dtype=arr.dtype)
            new[: len(arr)] = arr
            setattr(self, name, new)
        self.capacity *= 2

    def add(self, pos, direction, heading, parent, cost, arrived, ee) -> int:
        """Append a vertex; returns its index."""
        if self.n == self.capacity:
            self._grow()
        k = self.n
        self.pos[k], self.direction[k], self.heading[k] = pos, direction, heading
        self.parent[k], self.cost[k], self.arrived[k], self.ee[k] = parent, cost, arrived, ee
        self.n += 1
        return k

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The vertex arrays, in the order :func:`planners.rrt_kernels.grow` takes them."""
        return (self.pos, self.direction, self.heading, self.parent, self.cost, self.arrived,
                self.goal_extended, self.tries, self.fails, self.ee)

    def path(self, leaf: int) -> list[int]:
        """Vertex indices from the root to ``leaf``."""
        out = [leaf]
        while self.parent[out[-1]] >= 0:
            out.append(int(self.parent[out[-1]]))
        return out[::-1]


@dataclass
class RRTResult:
    """Outcome of the base search."""

    success: bool
    message: str
    tree: Tree
    path: list[int]  # vertex indices root → goal (empty on failure)
    iterations: int
    time_s: float
    nodes: int | None = None  # vertices the search built, when not ``tree.n`` (e.g. OMPL's graph)
    restarts: int = 0  # trees given up by ``PlannerConfig.restart_after`` (``tree`` is the last)


def checked_routes(routes: object) -> list[np.ndarray]:
    """``routes`` (None or a sequence of ``(N, 4, 2)`` formations [m], ``N ≥ 0``) as writable
    float arrays, the compiled walk's type; ``ValueError`` naming ``routes[k]`` for any other
    shape or a value that is not finite."""
    if routes is None:
        return []
    if isinstance(routes, (str, bytes)) or not hasattr(routes, "__iter__"):
        raise ValueError(f"routes: expected a sequence of (N, 4, 2) arrays, got "
                         f"{type(routes).__name__}")
    out = []
    for k, route in enumerate(routes):
        try:
            r = np.array(route, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"routes[{k}]: expected an (N, 4, 2) array of numbers ({exc})"
                             ) from None
        if r.ndim != 3 or r.shape[1:] != (4, 2):
            raise ValueError(f"routes[{k}]: expected shape (N, 4, 2), got {r.shape}")
        if not np.all(np.isfinite(r)):
            raise ValueError(f"routes[{k}]: the formations must be finite (NaN or inf found)")
        out.append(r)
    return out


@dataclass
class BaseRRT:
    """Algorithm 1 with a pluggable sampler; ``witness`` finds an end-effector for a vertex."""

    checker: Checker
    preset: Preset
    sampler: Sampler
    max_iterations: int = ATTEMPT_ITERATIONS
    # Proposed routes (N, 4, 2) [m], walked before the search (docs/planner.md, "Route walks");
    # read by this class's solve loops only: the baselines that override ``solve`` ignore it.
    routes: list[np.ndarray] | None = None

    def move_args(self) -> tuple:
        """The compiled move and turn checks' arguments (:func:`planners.rrt_kernels.
        edge_violations` after ``M0, d_prev, M1``): the workspace bounds, the obstacles' centres
        and clearances, ``L_m`` [m] and ``cos β_max``."""
        chk = self.checker
        return (chk.lower, chk.upper, chk._obs_xy, chk._clear,
                float(self.preset.constraints.L_m),
                float(np.cos(self.preset.constraints.beta_max)))

    def witness_args(self) -> tuple:
        """``(ee_goal, slack, ee_args)`` of the compiled witness
        (:func:`planners.rrt_kernels.witness_alg1`), for this checker's robot and scene."""
        chk, lim, robot = self.checker, self.preset.constraints, self.preset.robot
        heights, anchors, contacts, com, weight, f, t_min, t_max, half = chk._robot_args
        ee_args = (heights, anchors, f, t_min, t_max, half, chk._obs, float(lim.L_c),
                   float(lim.l_min), float(lim.l_max), float(chk.tip_margin), _NO_LOAD,
                   float(robot.column_radius), float(robot.exit_heights[1]), contacts, com,
                   weight)
        ee_goal = kernels.arg(np.zeros((0, 3)) if chk.scenario.ee_goal is None
                              else np.reshape(chk.scenario.ee_goal, (1, 3)))
        return ee_goal, np.asarray(chk.slack, dtype=float), ee_args

    def _witness(self, bases: np.ndarray, guess: np.ndarray, final: bool) -> np.ndarray | None:
        """An end-effector position satisfying eq. 5–7 for base poses ``(4, 3)``, or None.

        Tries the parent's witness moved with the formation first, then a few points above the
        formation's centre; for the final vertex, the scenario's ``ee_goal`` when it has one.
        """
        scn = self.checker.scenario
        if final and scn.ee_goal is not None:
            cands = np.asarray(scn.ee_goal, dtype=float)[None]
        else:
            c = bases[:, :2].mean(axis=0)
            zs = np.array([0.6, 0.8, 1.0, 0.45, 1.2])
            cands = np.vstack([guess[None], np.column_stack([np.tile(c, (len(zs), 1)), zs])])
        slack = self.checker.slack if not final else (0.0, 0.0, 0.0)
        ok = np.flatnonzero(self.checker.ee_feasible(bases, cands, slack=slack))  # one call
        if ok.size:
            return cands[ok[0]]
        if len(cands) == 1:
            return None
        wide = _witness_grid(bases)  # a coarse grid when the obvious places fail
        ok = np.flatnonzero(self.checker.ee_feasible(bases, wide, slack=slack))
        return wide[ok[0]] if ok.size else None

    def _steer(self, tree: Tree, near: int, M_rand: np.ndarray, goal: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Algorithm 3: new positions ``(4, 2)`` and arrival flags ``(4,)``."""
        eta = self.preset.planner.eta
        M0 = tree.pos[near]
        d = M_rand - M0
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        step = np.where(n > eta, d * (eta / np.where(n > 0, n, 1.0)), d)
        M1 = np.where(tree.arrived[near][:, None], M0, M0 + step)
        snap = np.linalg.norm(M1 - goal, axis=-1) <= SNAP * eta
        M1 = np.where(snap[:, None], goal, M1)
        return M1, tree.arrived[near] | snap

    def _poses(self, tree: Tree, parent: int, M1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Directions of travel and headings at a new vertex reached from ``parent``."""
        d = M1 - tree.pos[parent]
        n = np.linalg.norm(d, axis=-1)
        moving = n > 1e-12
        direction = np.where(moving[:, None], d / np.where(moving, n, 1.0)[:, None],
                             tree.direction[parent])
        return direction, vertex_headings(d, tree.heading[parent])

    @staticmethod
    def _partial_step(tree: Tree, near: int, M1: np.ndarray, arrived: np.ndarray,
                      bad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The step ``near → M1`` with the bases flagged in ``bad (4,)`` kept at ``near`` (and
        their arrival flags as there): ``PlannerConfig.partial_steps``."""
        return (np.where(bad[:, None], tree.pos[near], M1),
                np.where(bad, tree.arrived[near], arrived))

    def _edge_violations(self, tree: Tree, parent: int, M1: np.ndarray) -> np.ndarray:
        """Per-base violation flags of the move ``parent → M1`` (eq. 2–4, arena)."""
        M0 = tree.pos[parent]
        bad = self.checker.move_violations(M0, M1)
        return bad | self.checker.turn_violations(tree.direction[parent], M0, M1)

    def append_checked(self, tree: Tree, M1: np.ndarray, ee_guess: np.ndarray | None = None,
                       final: bool = False) -> str | None:
        """Append ``M1 (4, 2)`` as a child of the last vertex of a chain (a path found by
        another base planner) after the exact move and turn checks and with an end-effector
        witness (tried first at ``ee_guess``, default the parent's). None when appended, else
        which check failed: ``"move"`` (eq. 2–4, arena) or ``"end-effector"`` (eq. 5–7)."""
        parent = tree.n - 1
        if self._edge_violations(tree, parent, M1).any():
            return "move"
        direction, heading = self._poses(tree, parent, M1)
        guess = tree.ee[parent] if ee_guess is None else ee_guess
        ee = self._witness(np.column_stack([M1, heading]), guess, final)
        if ee is None:
            return "end-effector"
        goal = np.asarray(self.checker.scenario.bases_goal, dtype=float)
        cost = tree.cost[parent] + float(edge_cost(tree.pos[parent], M1))
        arrived = np.linalg.norm(M1 - goal, axis=-1) < 1e-12
        tree.add(M1, direction, heading, parent, cost, arrived, ee)
        return None

    def _choose_parent(self, tree: Tree, near: int, M1: np.ndarray, arrived: np.ndarray,
                       lo: int) -> int:
        """RRT*-style choice of the cheapest valid parent within ``r_c`` (lines 12–20).

        Candidates keep every base's step within ``η`` and may not un-arrive a base.
        """
        idx = np.arange(lo, tree.n)
        steps = np.linalg.norm(tree.pos[idx] - M1, axis=-1)  # (n, 4)
        ok = ~np.any(tree.arrived[idx] & ~arrived, axis=-1)
        ok &= np.all(steps <= self.preset.planner.eta * (1 + 1e-9), axis=-1)
        ok &= steps.sum(axis=-1) <= self.preset.planner.r_c
        cand = idx[ok]
        if cand.size <= 1:
            return near
        total = tree.cost[cand] + steps[ok].sum(axis=-1)
        best_cost = tree.cost[near] + float(edge_cost(tree.pos[near], M1))
        for k, c in zip(cand[np.argsort(total, kind="stable")], np.sort(total, kind="stable"),
                        strict=True):
            if c >= best_cost - 1e-12:
                break
            if not self._edge_violations(tree, int(k), M1).any():
                return int(k)
        return near

    def walk(self, tree: Tree, goal: np.ndarray, route: np.ndarray, lo: int, budget: int
             ) -> tuple[int, int, int]:
        """Follow the proposed ``route (N, 4, 2)`` [m] with Algorithm 1's own steps
        (docs/planner.md, "Route walks"): from the active vertex nearest the goal (eq. 15;
        active: index ≥ ``lo``), steer (Algorithm 3) towards the route point after the one
        nearest it, step by step, each step move- and turn-checked (eq. 2–4, the arena) and
        witnessed (eq. 5–7) like an extension, and appended as a chain; a failed step skips to
        the next route point, and :data:`ROUTE_FAILS` failures in a row end the walk, as do the
        route's end, the bases' arrival and ``budget`` steps. The tree's extension statistics
        count every step. Returns ``(tip, lo, steps)``: the chain's last vertex, the Nearest
        range's new start (where a base arrived) and the steps taken."""
        tip = lo + int(np.argmin(edge_cost(tree.pos[lo: tree.n], goal)))
        i = int(np.argmin(edge_cost(route, tree.pos[tip]))) + 1
        fails = steps = 0
        while i < len(route) and fails < ROUTE_FAILS and steps < budget:
            M1, arrived = self._steer(tree, tip, route[i], goal)
            if np.allclose(M1, tree.pos[tip]):  # at this route point: on to the next
                i += 1
                continue
            steps += 1
            moving = ~tree.arrived[tip]
            tree.tries[tip] += moving
            bad = self._edge_violations(tree, tip, M1)
            k = None
            if bad.any():
                tree.fails[tip] += bad & moving
            else:
                k = self._add_candidate(tree, tip, tip, M1, arrived)
            if k is None:
                fails, i = fails + 1, i + 1
                continue
            if np.any(arrived & ~tree.arrived[tip]):
                lo = k
            tip, fails = k, 0
            if arrived.all():
                break
        return tip, lo, steps

    def _walked_root(self) -> tuple[Tree, np.ndarray, int, int, int]:
        """The first tree: the start vertex and :attr:`routes` walked into it in order
        (:meth:`walk`). Returns ``(tree, goal, frontier, lo, steps)``; the steps count as
        iterations."""
        routes = checked_routes(self.routes)
        tree, goal = self._root()
        frontier = lo = steps = 0
        for route in routes:
            if tree.arrived[frontier].all() or steps >= self.max_iterations:
                break
            if len(route) == 0:  # e.g. a learned route whose every point was rejected
                continue
            if self.checker.use_kernels:
                frontier, lo, steps = self._walk_compiled(tree, goal, route, lo, steps)
            else:
                frontier, lo, n = self.walk(tree, goal, route, lo, self.max_iterations - steps)
                steps += n
        return tree, goal, frontier, lo, steps

    def _walk_compiled(self, tree: Tree, goal: np.ndarray, route: np.ndarray, lo: int,
                       steps: int) -> tuple[int, int, int]:
        """:meth:`walk` on :func:`planners.rrt_kernels.walk_route`, after ``steps`` iterations;
        returns ``(tip, lo, steps)`` with the steps counted on."""
        K = rrt_kernels
        st = np.zeros(K.STATE_SIZE, dtype=np.int64)
        st[K.N], st[K.LO], st[K.IT] = tree.n, lo, steps
        tip = K.nearest(tree.pos, lo, tree.n, goal)
        ws = np.array([K.nearest(route, 0, len(route), tree.pos[tip]) + 1, 0, tip],
                      dtype=np.int64)
        args = (np.array(goal), float(self.preset.planner.eta), *self.move_args(),
                *self.witness_args())
        while True:
            if tree.n == tree.capacity:
                tree._grow()
            out = K.walk_route(tree.arrays(), st, ws, route, self.max_iterations, K.CHUNK,
                               *args)
            tree.n = int(st[K.N])
            if out in (K.ARRIVED, K.ITERATIONS_DONE):
                break
        self.checker.collision_checks += 2 * int(st[K.CHECKS])
        self.checker.ee_checks += int(st[K.EE_CHECKS])
        return int(ws[K.TIP]), int(st[K.LO]), int(st[K.IT])

    def _root(self) -> tuple[Tree, np.ndarray]:
        """A tree holding the start vertex, and the base goals ``(4, 2)`` [m]."""
        scn = self.checker.scenario
        goal = np.asarray(scn.bases_goal, dtype=float)
        tree = Tree()
        start = np.asarray(scn.bases_start, dtype=float)
        tree.add(start[:, :2], np.zeros((4, 2)), start[:, 2], -1, 0.0,
                 np.linalg.norm(start[:, :2] - goal, axis=-1) < 1e-12, scn.ee_start)
        return tree, goal

    def _add_candidate(self, tree: Tree, near: int, parent: int, M1: np.ndarray,
                       arrived: np.ndarray) -> int | None:
        """Witness the candidate vertex ``M1`` (child of ``parent``, extended from ``near``) and
        append it; its index, or None (a failed extension of ``near``) without a witness."""
        direction, heading = self._poses(tree, parent, M1)
        final = bool(arrived.all())
        ee = self._witness(np.column_stack([M1, heading]), tree.ee[parent], final)
        if ee is None:
            tree.fails[near] += ~tree.arrived[near]
            return None
        cost = tree.cost[parent] + float(edge_cost(tree.pos[parent], M1))
        return tree.add(M1, direction, heading, parent, cost, arrived, ee)  # copied in

    def solve(self, rng: np.random.Generator, time_limit: float) -> RRTResult:
        """Grow the tree until all bases arrive, the time limit [s] or the iteration cap.

        A tree that gains no vertex in ``PlannerConfig.restart_after`` iterations (> 0) is
        given up: the search starts a new tree at the start formation, with the same generator
        and the iterations counted on (docs/planner.md, "Restarts").

        The built-in samplers run the compiled loop of :mod:`planners.rrt_kernels` (unless
        ``MCDPR_KERNELS=numpy``); any other sampler, the Python loop below. Both give the same
        tree for the same generator state.
        """
        kind = rrt_kernels.sampler_kind(self.sampler)
        if kind is not None and self.checker.use_kernels:
            return self._solve_compiled(rng, time_limit, kind)
        t0 = time.perf_counter()
        tree, goal, frontier, lo, it = self._walked_root()
        ctx = SamplingContext(goal=goal, lower=self.checker.lower, upper=self.checker.upper,
                              r_gc=self.preset.planner.r_gc, parent=0, positions=tree.pos,
                              goal_extended=tree.goal_extended, tries=tree.tries,
                              fails=tree.fails, active_from=0)
        partial = bool(self.preset.planner.partial_steps)
        restart = int(self.preset.planner.restart_after)
        grown = it  # the iteration that added the latest vertex (walk steps are iterations)
        built, restarts = 0, 0  # vertices of the trees given up, and their number

        def result(success: bool, message: str, path: list[int], iterations: int) -> RRTResult:
            if not success:
                message += restarted(restarts, restart)
            return RRTResult(success, message, tree, path, iterations,
                             time.perf_counter() - t0, nodes=built + tree.n, restarts=restarts)

        if it and tree.arrived[frontier].all():  # a walked route reached the goal
            return result(True, "", tree.path(frontier), it)
        while it < self.max_iterations:
            if restart and it - grown >= restart:  # a new tree
                built, restarts = built + tree.n, restarts + 1
                tree, goal = self._root()
                frontier, lo, grown = 0, 0, it
            it += 1
            if time.perf_counter() - t0 > time_limit:
                return result(False, f"base search stopped by the time limit after {it - 1} "
                              f"iterations, {tree.n} vertices", [], it - 1)
            ctx.parent, ctx.active_from = frontier, lo
            ctx.positions, ctx.goal_extended = tree.pos, tree.goal_extended
            ctx.tries, ctx.fails = tree.tries, tree.fails
            M_rand = self.sampler.sample(rng, ctx)
            tree.goal_extended[frontier] |= np.all(M_rand == goal, axis=-1)
            near = lo + int(np.argmin(edge_cost(tree.pos[lo: tree.n], M_rand)))
            frontier = near
            M1, arrived = self._steer(tree, near, M_rand, goal)
            moving = ~tree.arrived[near]
            tree.tries[near] += moving
            if np.allclose(M1, tree.pos[near]):
                continue
            bad = self._edge_violations(tree, near, M1)
            if bad.any():
                tree.fails[near] += bad & moving
                if not partial:
                    continue
                M1, arrived = self._partial_step(tree, near, M1, arrived, bad)
                if np.allclose(M1, tree.pos[near]) or self._edge_violations(tree, near, M1).any():
                    continue
            parent = self._choose_parent(tree, near, M1, arrived, lo)
            k = self._add_candidate(tree, near, parent, M1, arrived)
            if k is None:
                continue
            frontier, grown = k, it
            if np.any(arrived & ~tree.arrived[parent]):
                lo = k  # Nearest now searches the descendants of this vertex only
            if arrived.all():
                return result(True, "", tree.path(k), it)
        return result(False, f"no plan within {self.max_iterations} iterations", [], it)

    def _solve_compiled(self, rng: np.random.Generator, time_limit: float, kind: int
                        ) -> RRTResult:
        """:meth:`solve` on the compiled loop: :func:`planners.rrt_kernels.grow` runs the
        iterations and the witnesses and appends the vertices; this method grows the tree's
        arrays, restarts trees and looks at the clock (every ``CHUNK`` iterations)."""
        K = rrt_kernels
        t0 = time.perf_counter()
        tree, goal, frontier, lo, steps = self._walked_root()
        chk, pl = self.checker, self.preset.planner
        st = np.zeros(K.STATE_SIZE, dtype=np.int64)
        st[K.N], st[K.FRONTIER], st[K.LO] = tree.n, frontier, lo
        st[K.IT] = st[K.GROWN] = steps  # the walks' steps are iterations
        lower, upper, obs_xy, clear, L_m, cos_beta = self.move_args()
        fixed = (np.array(goal), lower, upper, float(pl.r_gc), float(pl.eta), float(pl.r_c),
                 obs_xy, clear, L_m, cos_beta, *self.witness_args())
        partial = bool(pl.partial_steps)
        restart = int(pl.restart_after)
        built, restarts = 0, 0  # vertices of the trees given up, and their number
        p_goal = float(getattr(self.sampler, "p", 0.0))
        pool, lam = K.sampler_pool(self.sampler)

        def result(success: bool, message: str, path: list[int]) -> RRTResult:
            chk.collision_checks += 2 * int(st[K.CHECKS])
            chk.ee_checks += int(st[K.EE_CHECKS])
            if not success:
                message += restarted(restarts, restart)
            return RRTResult(success, message, tree, path, int(st[K.IT]),
                             time.perf_counter() - t0, nodes=built + tree.n, restarts=restarts)

        if steps and tree.arrived[frontier].all():  # a walked route reached the goal
            return result(True, "", tree.path(frontier))
        while True:
            if time.perf_counter() - t0 > time_limit:
                return result(False, f"base search stopped by the time limit after "
                                     f"{st[K.IT]} iterations, {tree.n} vertices", [])
            if tree.n == tree.capacity:
                tree._grow()
            out = K.grow(rng, kind, p_goal, pool, lam, tree.arrays(), st, self.max_iterations,
                         restart, K.CHUNK, partial, *fixed)
            tree.n = int(st[K.N])
            if out == K.ITERATIONS_DONE and st[K.IT] >= self.max_iterations:
                return result(False, f"no plan within {self.max_iterations} iterations", [])
            if out == K.ITERATIONS_DONE:  # restart_after iterations without a vertex: a new tree
                built, restarts = built + tree.n, restarts + 1
                tree, _ = self._root()
                st[K.FRONTIER], st[K.LO], st[K.N], st[K.GROWN] = 0, 0, tree.n, st[K.IT]
                continue
            if out == K.ARRIVED:
                return result(True, "", tree.path(int(st[K.FRONTIER])))
