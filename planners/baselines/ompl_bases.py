"""OMPL's planners for the four bases, on the same 8-D state space and constraint code.

Only the base search differs from the collaborative planner: the path OMPL returns goes through
the same shortcutting, end-effector search, smoothing and dense re-check
(:func:`planners.collaborative.plan_scenario`).

* **State space**: ``RealVectorStateSpace`` of ``M = [x_1, y_1, …, x_4, y_4]`` [m], bounded by
  the base workspace (arena shrunk by ``r_m``).
* **Validity checker** (called by OMPL): eq. 2, eq. 3 and the arena at the state, plus a blacklist
  (below). Edges are checked by OMPL at a resolution of ``η/2`` of the 8-D distance.
* **Lazy part**: eq. 4 (a property of the path, not of a state) and the existence of a feasible
  end-effector position (eq. 5–7, which needs the heading, i.e. the direction of travel) are
  checked on the solution path after OMPL's ``simplifySolution``: the path is resampled at most
  ``η`` per base, every move is checked exactly (swept, as in the RRT), every turn against
  ``β_max``, and every state must have an end-effector witness. A state that fails is
  blacklisted (every state within ``η`` of it per base becomes invalid) and OMPL plans again in
  the remaining time, like a lazy RRT.
* **Termination**: at the first exact solution (or the time limit) for every planner, RRT* and
  BIT* included, so that the same seed gives the same plan; the asymptotically optimal planners
  thus return their first solution, simplified.
* **Seed**: OMPL's global seed is set from the plan's generator before each solve.

Needs the optional ``ompl`` package (``pip install -e ".[ompl]"``).
"""

from __future__ import annotations

import contextlib
import itertools
import time
from dataclasses import dataclass, field

import numpy as np

from planners.baselines import StandInSampler
from planners.rrt import BaseRRT, RRTResult, Tree
from planners.shortcut import resample

OMPL_PLANNERS = {  # our name → OMPL geometric planner class
    "ompl-rrt": "RRT",
    "ompl-rrtconnect": "RRTConnect",
    "ompl-rrtstar": "RRTstar",
    "ompl-bitstar": "BITstar",
    "ompl-kpiece": "KPIECE1",
}
OPTIMIZING = {"RRTstar", "BITstar"}  # asymptotically optimal: they improve until satisfied
GOAL_TOLERANCE = 1e-3  # OMPL's goal threshold in the 8-D distance [m]; the goal is then appended
MAX_LAZY_ROUNDS = 50  # re-plans after blacklisting a state


def ompl_modules():
    """``(ompl.base, ompl.geometric, ompl.util)``, or ``ValueError`` naming the extra."""
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError:
        raise ValueError("OMPL planners need the optional 'ompl' package: "
                         "pip install -e \".[ompl]\"") from None
    return ob, og, ou


@dataclass
class OMPLSampler(StandInSampler):
    """Stands in for the sampler in the plan's stats: OMPL samples with its own samplers."""

    name: str = "ompl"


@dataclass
class OMPLBasePlanner(BaseRRT):
    """A base planner that runs OMPL's ``ompl_class`` (e.g. ``"RRTConnect"``) in our state space
    with our validity checker; same ``solve(rng, time_limit)`` as :class:`BaseRRT`."""

    ompl_class: str = "RRTConnect"
    blacklist: list[np.ndarray] = field(default_factory=list)

    def solve(self, rng: np.random.Generator, time_limit: float) -> RRTResult:
        """Plan with OMPL, then validate the path lazily; re-plan after a blacklisted state."""
        t0 = time.perf_counter()
        deadline = t0 + time_limit
        ob, og, ou = ompl_modules()
        level = ou.getLogLevel()
        ou.setLogLevel(ou.LOG_NONE)  # OMPL warns on every re-seed (the seed still takes effect)
        ou.RNG.setSeed(int(rng.integers(1, 2**31 - 1)))
        ou.setLogLevel(level)
        ss = self._setup(ob, og)
        nodes, why = 0, "no path"
        for _ in range(MAX_LAZY_ROUNDS):
            remaining = time_limit - (time.perf_counter() - t0)
            if remaining <= 0:
                break
            ss.clear()
            pdef = ss.getProblemDefinition()
            ptc = ob.plannerOrTerminationCondition(ob.timedPlannerTerminationCondition(remaining),
                                                   ob.exactSolnPlannerTerminationCondition(pdef))
            ss.solve(ptc)
            data = ob.PlannerData(ss.getSpaceInformation())
            ss.getPlanner().getPlannerData(data)
            nodes += data.numVertices()
            if not ss.haveExactSolutionPath():
                why = f"OMPL {self.ompl_class} found no path"
                if time.perf_counter() - t0 >= 0.999 * time_limit:
                    why += " within the time limit"
                break
            left = deadline - time.perf_counter()
            if left > 0:  # bounded by the time limit (OMPL's default, 0, means no bound)
                ss.simplifySolution(ob.timedPlannerTerminationCondition(left))
            path = ss.getSolutionPath()
            states = np.array([[path.getState(k)[i] for i in range(8)]
                               for k in range(path.getStateCount())]).reshape(-1, 4, 2)
            tree, bad, why = self._chain(states, deadline)
            if not why:
                return RRTResult(True, "", tree, list(range(tree.n)), self.checker.collision_checks,
                                 time.perf_counter() - t0, nodes=nodes)
            if bad is None:  # the time limit ran out while checking the path
                break
            if self._near_ends(bad):
                break  # blacklisting would make the start or goal invalid
            self.blacklist.append(bad)
        return RRTResult(False, f"base search: {why}",
                         Tree(), [], self.checker.collision_checks, time.perf_counter() - t0,
                         nodes=nodes)

    def _setup(self, ob, og):
        """SimpleSetup with the state space, validity checker, start, goal and planner."""
        chk, scn, eta = self.checker, self.checker.scenario, self.preset.planner.eta
        space = ob.RealVectorStateSpace()
        for _ in range(4):
            space.addDimension(float(chk.lower[0]), float(chk.upper[0]))
            space.addDimension(float(chk.lower[1]), float(chk.upper[1]))
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(lambda s: self._valid(np.array([s[i] for i in range(8)])))
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(0.5 * eta / si.getMaximumExtent())
        start, goal = space.allocState(), space.allocState()
        M0 = np.asarray(scn.bases_start, dtype=float)[:, :2].ravel()
        M1 = np.asarray(scn.bases_goal, dtype=float).ravel()
        for i in range(8):
            start[i], goal[i] = float(M0[i]), float(M1[i])
        ss.setStartAndGoalStates(start, goal, GOAL_TOLERANCE)
        planner = getattr(og, self.ompl_class)(si)
        with contextlib.suppress(AttributeError):
            planner.setRange(2.0 * eta)  # every base ~η per step, as in our RRT
        if self.ompl_class in OPTIMIZING:
            # RRT* and BIT* stop when the objective is satisfied, not at an exact solution (they
            # publish it only when they stop): without a threshold every path satisfies, they
            # spend the whole time limit improving and leave none for the lazy check
            objective = ob.PathLengthOptimizationObjective(si)
            objective.setCostThreshold(ob.Cost(float("inf")))
            ss.setOptimizationObjective(objective)
        ss.setPlanner(planner)
        return ss

    def _near_ends(self, M: np.ndarray) -> bool:
        """Whether ``M (4, 2)`` lies within the blacklist radius of the start or the goal."""
        scn, eta = self.checker.scenario, self.preset.planner.eta
        ends = (np.asarray(scn.bases_start, dtype=float)[:, :2],
                np.asarray(scn.bases_goal, dtype=float))
        return any(np.all(np.linalg.norm(M - e, axis=-1) < eta) for e in ends)

    def _valid(self, flat: np.ndarray) -> bool:
        """OMPL's state validity: eq. 2, eq. 3, arena, and not near a blacklisted state."""
        M = flat.reshape(4, 2)
        eta = self.preset.planner.eta
        for bad in self.blacklist:
            if np.all(np.linalg.norm(M - bad, axis=-1) < eta):
                return False
        return not self.checker.state_violations(M).any()

    def _chain(self, states: np.ndarray, deadline: float = np.inf
               ) -> tuple[Tree, np.ndarray | None, str]:
        """The OMPL path as a chain of vertices ≤ η apart per base, with exact move and turn
        checks and witnesses; returns the tree, the first failing state and why (``""`` when
        the whole path passes; no state when ``deadline``, a ``time.perf_counter()`` value,
        passed first)."""
        scn = self.checker.scenario
        goal = np.asarray(scn.bases_goal, dtype=float)
        start = np.asarray(scn.bases_start, dtype=float)
        if np.linalg.norm(states[-1] - goal) <= GOAL_TOLERANCE:
            states[-1] = goal  # OMPL's goal region: end exactly on the goal
        else:
            states = np.concatenate([states, goal[None]], axis=0)
        tree = Tree()
        tree.add(start[:, :2], np.zeros((4, 2)), start[:, 2], -1, 0.0,
                 np.zeros(4, dtype=bool), scn.ee_start)
        pieces = [resample(a, b, self.preset.planner.eta) for a, b in itertools.pairwise(states)]
        fine = np.concatenate(pieces, axis=0) if pieces else np.zeros((0, 4, 2))
        why = {"move": "eq. 2–4 or the arena broken on a path edge",
               "end-effector": "no feasible end-effector position (eq. 5–7) on the path"}
        for k, M1 in enumerate(fine):
            if time.perf_counter() > deadline:
                return tree, None, "the time limit ran out while checking OMPL's path"
            failed = self.append_checked(tree, M1, final=k == len(fine) - 1)
            if failed:
                return tree, M1, why[failed]
        return tree, None, ""
