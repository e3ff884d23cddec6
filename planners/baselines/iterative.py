"""The Iterative Algorithm of Rasheed, Long, Marquez-Gamez, Caro (CableCon 2019), as we read it.

What the paper we reproduce says of it (docs/baselines.md): "traverse the pre-defined next states of
every base, pick the one maximising the wrench capacity". Our reading, step by step:

1. From the current formation ``M`` (all bases move together, one step per iteration), every
   base that has not arrived has ``len(MOVE_ANGLES) + 1`` pre-defined next states: stay, or a
   step of ``η`` at the angles ``MOVE_ANGLES`` from its direction to the goal (a step that would
   pass the goal stops on it); an arrived base stays. All combinations are enumerated
   (at most 6⁴ = 1296).
2. A combination is kept if the move satisfies eq. 2–4 and the arena (the same exact swept checks
   as the RRT, :meth:`planners.validity.Checker.move_violations`) and **progresses**: the summed
   distance to the goals (eq. 15's metric) drops by at least ``MIN_PROGRESS·η``. This keeps the
   traversal finite.
3. Each kept combination is scored by the **wrench capacity margin** (the distance [N] from the
   end-effector's weight to the boundary of the wrench set the cables can hold with every base
   upright, :func:`mcdpr_gym.model.statics.wrench_capacity_margin`) of an end-effector at the
   formation's centre, at the best of ``EE_HEIGHTS`` (at the last step: at ``ee_goal``), with the
   headings the move gives, among the positions that keep eq. 5–7 with the planner's slack,
   less ``PROGRESS_WEIGHT`` × the summed goal distance after the move (without this term the
   traversal lets the formation collapse and gets stuck). That position is the combination's
   end-effector witness.
4. Depth first: take the best combination and continue from it; where no combination is left,
   go back to the previous formation and take its next best (formations already visited, to
   1 cm, are skipped). This is the exhaustive traversal whose cost the paper reports (it grows
   exponentially with the number of pre-defined states); it ends when every base is at its
   goal, at the time limit, or when everything reachable was traversed.

The path then goes through the same end-effector search (Algorithm 4 / DP), smoothing and dense
re-check as every other planner, so only the bases' path differs. Not from the original: the
progress rule, the candidate angles, the end-effector heights scored.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import numpy as np

from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.model.statics import wrench_capacity_margin
from planners.baselines import StandInSampler
from planners.rrt import SNAP, BaseRRT, RRTResult, Tree, edge_cost

MOVE_ANGLES = np.radians([0.0, 45.0, -45.0, 90.0, -90.0])  # from the direction to the goal
MIN_PROGRESS = 0.1  # least decrease of the summed goal distance per step [× η]
PROGRESS_WEIGHT = 30.0  # [N/m]: ranking = capacity margin − this × summed goal distance
EE_HEIGHTS = (0.8, 1.0, 0.6)  # end-effector heights scored above the formation's centre [m]


@dataclass
class IterativeSampler(StandInSampler):
    """Stands in for the sampler in the plan's stats: the Iterative Algorithm does not sample."""

    name: str = "iterative"


def base_options(M: np.ndarray, goal: np.ndarray, arrived: np.ndarray, eta: float
                 ) -> list[np.ndarray]:
    """Per base, its pre-defined next positions ``(k_j, 2)`` [m], distinct and sorted: stay, and
    steps of ``eta`` [m] at ``MOVE_ANGLES`` from the goal direction (onto the goal when within
    reach)."""
    out = []
    for j in range(4):
        if arrived[j]:
            out.append(M[j][None])
            continue
        d = goal[j] - M[j]
        dist = float(np.linalg.norm(d))
        a0 = np.arctan2(d[1], d[0])
        steps = [M[j]]
        for a in MOVE_ANGLES:
            p = M[j] + eta * np.array([np.cos(a0 + a), np.sin(a0 + a)])
            # onto the goal when the step would pass it or end within η/2 of it (as the RRT)
            reach = (a == 0.0 and dist <= eta) or np.linalg.norm(p - goal[j]) <= SNAP * eta
            steps.append(goal[j].copy() if reach else p)
        out.append(np.unique(np.array(steps), axis=0))
    return out


def combinations(options: list[np.ndarray]) -> np.ndarray:
    """All formations ``(C, 4, 2)`` from the per-base options."""
    idx = itertools.product(*[range(len(o)) for o in options])
    return np.array([[options[j][k] for j, k in enumerate(c)] for c in idx])


@dataclass
class IterativePlanner(BaseRRT):
    """Depth-first traversal of pre-defined next states, best ranked first (wrench capacity
    margin less the progress term)."""

    def solve(self, rng: np.random.Generator, time_limit: float) -> RRTResult:
        """Traverse until all bases arrive; ``rng`` is unused (the algorithm is deterministic)."""
        del rng
        t0 = time.perf_counter()
        scn = self.checker.scenario
        goal = np.asarray(scn.bases_goal, dtype=float)
        start = np.asarray(scn.bases_start, dtype=float)
        tree = Tree()
        at_goal = np.linalg.norm(start[:, :2] - goal, axis=-1) < 1e-12
        tree.add(start[:, :2], np.zeros((4, 2)), start[:, 2], -1, 0.0, at_goal, scn.ee_start)
        stack: list[list] = [[0, None]]  # [vertex, its untried moves, best first]
        visited = {_key(tree.pos[0])}
        backtracks = 0
        while stack:
            if time.perf_counter() - t0 > time_limit:
                return self._result(False, f"time limit reached after {tree.n} states, "
                                    f"{backtracks} backtracks", tree, t0)
            k, moves = stack[-1]
            if tree.arrived[k].all():
                return RRTResult(True, "", tree, tree.path(k), tree.n, time.perf_counter() - t0)
            if moves is None:
                moves = stack[-1][1] = self._ranked_moves(tree, k, goal)
            if not moves:
                stack.pop()
                backtracks += 1
                continue
            M1, ee = moves.pop(0)
            if _key(M1) in visited:
                continue
            visited.add(_key(M1))
            direction, heading = self._poses(tree, k, M1)
            arrived = tree.arrived[k] | (np.linalg.norm(M1 - goal, axis=-1) < 1e-12)
            cost = tree.cost[k] + float(edge_cost(tree.pos[k], M1))
            stack.append([tree.add(M1, direction, heading, k, cost, arrived, ee), None])
        return self._result(False, f"every pre-defined move traversed ({tree.n} states, "
                            f"{backtracks} backtracks): none keeps eq. 2–7 while progressing",
                            tree, t0)

    def _result(self, ok: bool, message: str, tree: Tree, t0: float) -> RRTResult:
        return RRTResult(ok, message, tree, [], tree.n, time.perf_counter() - t0)

    def _ranked_moves(self, tree: Tree, k: int, goal: np.ndarray
                      ) -> list[tuple[np.ndarray, np.ndarray]]:
        """The kept combinations from vertex ``k``, highest wrench capacity margin first, each
        with its end-effector position."""
        eta = self.preset.planner.eta
        M0 = tree.pos[k]
        cand = combinations(base_options(M0, goal, tree.arrived[k], eta))
        phi0 = np.linalg.norm(M0 - goal, axis=-1).sum()
        phi = np.linalg.norm(cand - goal, axis=-1).sum(axis=-1)
        cand = cand[phi <= phi0 - min(MIN_PROGRESS * eta, phi0) + 1e-12]
        if len(cand) == 0:
            return []
        bad = self.checker.move_violations(M0, cand)
        bad |= self.checker.turn_violations(tree.direction[k], M0, cand)
        cand = cand[~bad.any(axis=-1)]
        if len(cand) == 0:
            return []
        score, ee = self._capacity(tree, k, cand, goal)
        score = score - PROGRESS_WEIGHT * np.linalg.norm(cand - goal, axis=-1).sum(axis=-1)
        order = np.argsort(-score, kind="stable")
        return [(cand[i], ee[i]) for i in order if np.isfinite(score[i])]

    def _capacity(self, tree: Tree, k: int, cand: np.ndarray, goal: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Best wrench capacity margin [N] (``-inf`` where none keeps eq. 5–7 with slack) over
        the scored end-effector positions, and that position, per candidate ``(C, 4, 2)``:
        the formation's centre at ``EE_HEIGHTS`` and the current end-effector moved with the
        formation's centre (at the last step only ``ee_goal``)."""
        scn, robot, slack = self.checker.scenario, self.preset.robot, self.checker.slack
        d = cand - tree.pos[k]
        moved = np.linalg.norm(d, axis=-1) > 1e-12
        heading = np.where(moved, np.arctan2(d[..., 1], d[..., 0]), tree.heading[k])
        bases = np.concatenate([cand, heading[..., None]], axis=-1)  # (C, 4, 3)
        final = np.all(np.linalg.norm(cand - goal, axis=-1) < 1e-12, axis=-1)
        centre = cand.mean(axis=1)
        carried = tree.ee[k] + np.column_stack([centre - tree.pos[k].mean(axis=0),
                                                np.zeros(len(cand))])
        P = np.stack([np.column_stack([centre, np.full(len(cand), z)]) for z in EE_HEIGHTS]
                     + [carried], axis=1)
        if scn.ee_goal is not None:
            P[final] = np.asarray(scn.ee_goal, dtype=float)
        H = P.shape[1]
        B = np.repeat(bases, H, axis=0)
        flatP = P.reshape(-1, 3)
        last = np.repeat(final, H)  # the goal itself needs no slack (as in the RRT)
        geo = self.checker.ee_margins(B, flatP, wrench=False, slack=slack)
        if last.any():
            geo[last] = self.checker.ee_margins(B[last], flatP[last], wrench=False)
        score = np.full(len(flatP), -np.inf)
        ok = np.flatnonzero(geo > 0.0)
        if ok.size:
            cs = cable_state(B[ok], flatP[ok], robot)
            cap = wrench_capacity_margin(cs.u, cs.c0, cs.C, robot)
            score[ok] = np.where(cap > np.where(last[ok], 0.0, slack[2]), cap, -np.inf)
        per_height = score.reshape(-1, H)
        pick = np.argmax(per_height, axis=1)
        rows = np.arange(len(cand))
        return per_height[rows, pick], P[rows, pick]


def _key(M: np.ndarray) -> tuple[int, ...]:
    """A formation rounded to 1 cm, for the visited set."""
    return tuple(np.round(np.asarray(M) * 100.0).astype(int).ravel())
