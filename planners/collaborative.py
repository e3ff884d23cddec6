"""The collaborative planner end to end: bases (RRT), end-effector (grid search), smoothing.

:func:`plan_scenario` is what ``mcdpr plan`` runs. The stages are the paper's: the adaptive
goal-biased RRT of :mod:`planners.rrt` finds the bases' path; Algorithm 4 (or its DP variant)
places the end-effector at every waypoint; quintic splines (:mod:`planners.smoothing`) turn the
waypoints into a geometric path, which toppra times within the robot's motion limits
(:mod:`planners.timing`). The timed trajectory is then checked against every constraint, with the
robust margins and the inertial load of its accelerations; where it breaks one, the segment gets
an extra knot and the path is fitted and timed again. A plan is ``success`` only if its timed
trajectory passes (docs/planner.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mcdpr_gym.config import MAX_ITERATIONS, Preset
from mcdpr_gym.model.constraints import CONSTRAINTS, arena_margin, base_separation_margin
from mcdpr_gym.model.indices import cable_state, performance
from mcdpr_gym.model.statics import tension_distribution
from mcdpr_gym.model.tipping import inertial_tipping_moments
from mcdpr_gym.plan import MAX_SEED, Plan
from mcdpr_gym.scenario import Scenario, scenario_problems, validate_scenario
from planners.ee_search import EE_STEP_WEIGHT, EMPTY, Cells, dp_path, near_point, search_many
from planners.registry import PLANNERS, make_base_planner, prepare_planner
from planners.rrt import BaseRRT
from planners.samplers import Sampler
from planners.shortcut import shortcut_path
from planners.smoothing import Trajectory, insert_midpoints
from planners.timing import MotionPath, TimedTrajectory, TimingError, path_poses, time_path
from planners.validity import ROBUST_SLACK, Checker

DENSE_DT = 0.1  # sample interval of the timed trajectory and its dense re-check [s] (the env's
# control period; at the bases' 0.4 m/s a sample every 4 cm at most)
REPAIR_ROUNDS = 4
PATH_REPAIR_ROUNDS = 8  # repairs of the untimed path (each costs no toppra run)
# the path repairs stop when the broken part of the path grows beyond this many times its least
# so far, or shrinks by less than PATH_PROGRESS in PATH_STALE rounds running [-]
# (docs/planner.md, "Repair before timing")
PATH_DIVERGES = 3.0
PATH_PROGRESS = 0.9
PATH_STALE = 2
PATH_SUBSTEPS = 10  # points per waypoint interval at which the untimed path is checked [-]
# Share of the eq. 5 and eq. 6 waypoint slack kept where no cell keeps all of it
# (docs/planner.md, "Slack"): the RRT's witnesses keep the slack at the RRT's own headings, the
# smoothed trajectory turns the bases slightly otherwise, and a waypoint without a cell would
# cost the whole attempt. Eq. 7's slack (the margin from tipping) is always kept in full.
FALLBACK_SLACK = 0.5  # [-]


@dataclass
class PlanOptions:
    """Choices of the pipeline beyond the paper's parameters."""

    ee_mode: str = "dp"  # "dp" (whole path at once) or "greedy" (Algorithm 4 per waypoint)
    ee_candidates: int = 6  # cells kept per waypoint for the DP
    ee_max_step: float = 0.2  # bound on the end-effector step between waypoints (DP) [m]
    ee_step_weight: float = EE_STEP_WEIGHT  # the DP's cost of squared steps [1/m²]
    shortcut: bool = True  # shortcut the RRT path before smoothing (planners.shortcut)
    slack: tuple[float, float, float] = ROBUST_SLACK  # kept at waypoints: eq. 5, 6 [m], 7 [N]
    fallback_slack: float = FALLBACK_SLACK  # share of eq. 5–6 slack where none keeps all (1: off)
    # every base kept this far from tipping, dense re-check too [N·m], and the bases this much
    # beyond eq. 2 and 3 [m]; None: the preset's PlannerConfig.tip_margin / .clearance
    tip_margin: float | None = None
    clearance: float | None = None
    # a new tree after this many iterations without a vertex (0: one tree); None: the preset's
    # PlannerConfig.restart_after
    restart_after: int | None = None

    def __post_init__(self) -> None:
        if self.ee_mode not in ("dp", "greedy"):
            raise ValueError(f"ee_mode = {self.ee_mode!r}: expected 'dp' or 'greedy'")
        if not 0.0 <= self.fallback_slack <= 1.0:
            raise ValueError(f"fallback_slack = {self.fallback_slack!r}: expected a share in "
                             "[0, 1]")
        if not _is_int(self.ee_candidates) or self.ee_candidates < 1:
            raise ValueError(f"ee_candidates = {self.ee_candidates!r}: expected an integer ≥ 1")


def _is_int(value: Any) -> bool:
    """Whether ``value`` is an integer (Python's or NumPy's), not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def check_plan_args(scenario: Any, seed: Any, time_limit: Any, max_iterations: Any) -> None:
    """``ValueError`` naming the argument of :func:`plan_scenario` that is not of its kind: the
    scenario a :class:`~mcdpr_gym.scenario.Scenario`, ``seed`` in [0, 2^64 - 1], ``time_limit`` a
    positive number [s], ``max_iterations`` None or an integer ≥ 1 (RRT iterations)."""
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario = {type(scenario).__name__}: expected a Scenario "
                         "(mcdpr_gym.scenario.scenario_from_seed or load_scenario)")
    if not _is_int(seed) or not 0 <= seed <= MAX_SEED:  # a plan file keeps 64 bits
        raise ValueError(f"seed = {seed!r}: expected an integer in [0, 2^64 - 1]")
    if isinstance(time_limit, bool) or not isinstance(time_limit, (int, float, np.number)) \
            or not time_limit > 0:
        raise ValueError(f"time_limit = {time_limit!r}: expected a positive number of seconds")
    check_max_iterations(max_iterations)


def check_max_iterations(max_iterations: Any) -> None:
    """``ValueError`` unless ``max_iterations`` (a work budget of RRT iterations) is None or an
    integer in [1, ``MAX_ITERATIONS``]."""
    if max_iterations is not None and (not _is_int(max_iterations)
                                       or not 1 <= max_iterations <= MAX_ITERATIONS):
        raise ValueError(f"max_iterations = {max_iterations!r}: expected None or an integer in "
                         f"[1, {MAX_ITERATIONS:.0e}]")


@dataclass(frozen=True)
class Deadline:
    """The planning time budget: ``limit`` seconds from ``start``, a ``time.perf_counter()``
    value (the moment :func:`plan_scenario` was called)."""

    limit: float
    start: float = field(default_factory=time.perf_counter)

    @property
    def at(self) -> float:
        """The ``time.perf_counter()`` value at which the budget is spent."""
        return self.start + self.limit

    def remaining(self) -> float:
        """Seconds left (negative once passed)."""
        return self.at - time.perf_counter()

    def passed(self) -> bool:
        return time.perf_counter() > self.at

    def ran_out(self, why: str) -> str:
        """``why`` as the message of a search cut short by the limit."""
        return f"no plan within the time limit of {self.limit:g} s ({why})"


@dataclass
class Attempt:
    """What one search (:func:`_attempt`) gave: its work counts and times, how far it got, and
    the waypoints and trajectory when it got as far as timing them."""

    iterations: int
    nodes: int
    timing: dict[str, float]  # seconds of this attempt per stage: rrt_s, ee_s, smoothing_s
    stage: str  # where it stopped: "rrt", "end-effector", "smoothing", or "done" (success)
    message: str = ""  # why it failed ('' when it succeeded)
    final: bool = False  # another attempt cannot help: the search failed or the time is spent
    waypoints: dict[str, np.ndarray] | None = None
    trajectory: TimedTrajectory | None = None
    stats: dict[str, int] = field(default_factory=dict)  # waypoints, repair_rounds, dense_samples
    restarts: int = 0  # trees the base search gave up (``PlannerConfig.restart_after``)

    @property
    def success(self) -> bool:
        return self.stage == "done"


def with_margins(preset: Preset, options: PlanOptions) -> Preset:
    """``preset`` with the margins and the restarts ``options`` overrides (validated by
    ``PlannerConfig``)."""
    over = {k: v for k, v in (("tip_margin", options.tip_margin),
                              ("clearance", options.clearance),
                              ("restart_after", options.restart_after)) if v is not None}
    return preset.with_params(over) if over else preset


def margin_preset(preset: Preset, clearance: float) -> Preset:
    """``preset`` with the base radius ``r_m`` grown by ``clearance`` [m] and the base
    separation ``L_m`` by twice that: a plan for it keeps that much room for the bases' tracking
    errors. (The cable clearance ``L_c`` stays: at the goal the cube sits just above the target
    obstacle, and a larger ``L_c`` makes every paper scenario's goal infeasible; the planner's
    eq. 5 slack keeps room at the waypoints.)"""
    params = preset.to_params()
    return preset.with_params({"r_m": params["r_m"] + clearance,
                               "L_m": params["L_m"] + 2 * clearance})


def clearance_preset(scenario: Scenario, preset: Preset) -> Preset:
    """The preset the search uses: the bases ``PlannerConfig.clearance`` fatter
    (:func:`margin_preset`), or half, a quarter of it, or none where the scenario's start or
    goals leave no more room. With a clearance, the base separation never drops below the
    bases' contact, ``L_m ≥ 2 r_m`` (the paper's L_m = 0.38 m is less than 2 r_m = 0.4 m); the
    ``paper-exact`` preset (no clearance) keeps the paper's eq. 2."""
    clearance = preset.planner.clearance
    if not clearance > 0.0:
        return preset
    contact = 2.0 * preset.robot.base_radius
    for share in (1.0, 0.5, 0.25, 0.0):
        fat = margin_preset(preset, share * clearance)
        if fat.constraints.L_m < contact:
            fat = fat.with_params({"L_m": contact})
        if not scenario_problems(scenario, fat):
            return fat
    return preset


def planning_checker(scenario: Scenario, preset: Preset, options: PlanOptions) -> Checker:
    """The checker a plan's search uses: ``preset`` (with its margins) made fatter by the
    clearance (:func:`clearance_preset`), the options' slack, the preset's tip margin and the
    edge room (:func:`edge_room`)."""
    fat = clearance_preset(scenario, preset)
    return Checker(scenario, fat, slack=(*options.slack,), tip_margin=preset.planner.tip_margin,
                   edge_room=edge_room(scenario, fat))


def edge_room(scenario: Scenario, preset: Preset) -> float:
    """``PlannerConfig.edge_room`` [m], or half the least distance beyond eq. 3 (for
    ``preset``'s ``r_m``) of the scenario's start and goal bases to the obstacles where that is
    less: the start and the goal must pass the base checks that keep it. The smoothed spline
    strays from the straight edges by millimetres; an edge grazing an obstacle at the limit
    left the repair, which pulls the spline towards the edges, short of it in every round."""
    room = preset.planner.edge_room
    obs = np.asarray(scenario.obstacles, dtype=float).reshape(-1, 4)
    if not len(obs):
        return room
    ends = np.concatenate([np.asarray(scenario.bases_start)[:, :2],
                           np.asarray(scenario.bases_goal)[:, :2]])
    gap = (np.linalg.norm(ends[:, None, :] - obs[None, :, :2], axis=-1)
           - preset.robot.base_radius - obs[:, 2])
    return float(max(0.0, min(room, 0.5 * gap.min())))


def ee_path(checker: Checker, bases: np.ndarray, options: PlanOptions,
            witness: np.ndarray | None = None, around: np.ndarray | None = None,
            deadline: Deadline | None = None) -> tuple[np.ndarray | None, str]:
    """End-effector waypoints ``(Q, 3)`` for base waypoints ``(Q, 4, 3)``, or None and why.

    ``witness (Q, 3)``: the RRT's feasible end-effector per vertex, added to each search.
    ``around (Q, S, 4, 3)``: base poses of the smoothed trajectory around each waypoint; a cell
    must be feasible for all of them (the end-effector passes through while the bases turn);
    where no cell is, one feasible at the waypoint itself, and where none is either, one keeping
    ``options.fallback_slack`` of the eq. 5–6 slack. ``deadline``: after it the search gives up
    (None: never).
    """
    scn, step = checker.scenario, checker.preset.planner.grid_step
    until = np.inf if deadline is None else deadline.at
    Q = len(bases)
    k = options.ee_candidates if options.ee_mode == "dp" else 1
    fixed = {0: scn.ee_start}
    if scn.ee_goal is not None:
        fixed[Q - 1] = scn.ee_goal
    free = np.array([q for q in range(Q) if q not in fixed], dtype=int)
    cands: list[Cells] = [EMPTY] * Q
    for q, p in fixed.items():
        P = np.asarray(p, dtype=float)[None]
        cands[q] = Cells(P, performance(bases[q], P, checker.preset.robot)[2])
    s5, s6, s7 = checker.slack
    rounds = [(around, checker.slack),  # at the waypoint and the poses around it
              (None, checker.slack)]  # where none: at the waypoint itself
    if options.fallback_slack < 1.0:  # none still: less eq. 5–6 slack; the dense check decides
        rounds.append((None, (options.fallback_slack * s5, options.fallback_slack * s6, s7)))
    for i, (near, slack) in enumerate(rounds):
        todo = np.array([q for q in free if len(cands[q].P) == 0], dtype=int)
        if not todo.size or (i == 1 and around is None):
            continue
        found = search_many(checker, bases[todo], step, k=k,
                            extra=None if witness is None else witness[todo],
                            around=None if near is None else near[todo], deadline=until,
                            slack=slack)
        if found is None:
            return None, "end-effector search ran out of the time limit"
        for q, cells in zip(todo, found, strict=True):
            cands[q] = cells
    missing = [q for q in free if len(cands[q].P) == 0]
    if missing:
        return None, f"no feasible end-effector cell at waypoint {missing[0]} (eq. 5–7)"
    if options.ee_mode == "dp":
        for bound in (options.ee_max_step, 2 * options.ee_max_step, np.inf):
            idx = dp_path(cands, scn.ee_start, scn.ee_goal, bound, options.ee_step_weight)
            if idx is not None:
                return np.array([c.P[i] for c, i in zip(cands, idx, strict=True)]), ""
    return np.array([c.P[0] for c in cands]), ""


def dense_violations(checker: Checker, traj: Trajectory) -> tuple[np.ndarray, str]:
    """Samples of the trajectory that break a constraint, and a message naming the first one."""
    load = inertial_tipping_moments(traj.bases, traj.base_acc, checker.preset.robot)  # ZMP
    bad, name = _state_violations(checker, traj.bases, traj.ee, load)
    if not bad.any():
        return bad, ""
    first = int(np.flatnonzero(bad)[0])
    return bad, f"dense trajectory breaks {name} at t = {traj.t[first]:.2f} s"


def path_violations(checker: Checker, path: MotionPath, u: np.ndarray
                    ) -> tuple[np.ndarray, str]:
    """Points ``u (N,)`` [s of the waypoint clock] of the geometric path (before it is timed)
    that break a constraint which depends on the path alone, and a message naming the first
    one: the bases' (eq. 2, 3, the arena) and eq. 5–6. The timed trajectory breaks these at the
    same point. Eq. 7 is left to :func:`dense_violations`: the inertial load of the timing adds
    to the gravity moments, and may lower them."""
    st = path.state(u)
    bad, name = _state_violations(checker, np.concatenate([st["p"], st["th"][..., None]], -1),
                                  st["P"], None)
    if not bad.any():
        return bad, ""
    return bad, f"smoothed path breaks {name} at u = {u[np.flatnonzero(bad)[0]]:.2f} s"


def _state_violations(checker: Checker, B: np.ndarray, P: np.ndarray,
                      load: np.ndarray | None) -> tuple[np.ndarray, str]:
    """States (bases ``B (N, 4, 3)``, end-effector ``P (N, 3)`` [m]) that break a constraint, and
    the name and equations of the first one's constraint ('' when none does). ``load (N, 4, 3)``
    [N·m]: the inertial tipping moments, added to the gravity moments for eq. 7; None: eq. 7 is
    not tested (eq. 5–6 are)."""
    preset, scn = checker.preset, checker.scenario
    bad = np.zeros(len(B), dtype=bool)
    names = np.full(len(B), "", dtype=object)
    xy = B[..., :2]
    d_obs = np.linalg.norm(xy[:, :, None, :] - scn.obstacles[None, None, :, :2], axis=-1)
    checks = {
        "base_separation": base_separation_margin(xy, preset.constraints.L_m).min(-1) <= 0,
        "base_obstacle": np.any(d_obs <= preset.robot.base_radius + scn.obstacles[:, 2], (1, 2)),
        "arena": arena_margin(xy, scn.arena, preset.robot.base_radius).min(-1) < 0,
    }
    ee = np.ones(len(B), dtype=bool)
    for k in range(0, len(B), 512):  # eq. 5–7, bases batched with their end-effector
        if load is None:
            ee[k: k + 512] = checker.ee_geometry_holds(B[k: k + 512], P[k: k + 512])
        else:
            ee[k: k + 512] = checker.ee_feasible(B[k: k + 512], P[k: k + 512],
                                                 tip_load=load[k: k + 512])
    checks["cable_obstacle / cable_length" + ("" if load is None else " / wrench")] = ~ee
    for name, flags in checks.items():
        names[flags & ~bad] = name
        bad |= flags
    if not bad.any():
        return bad, ""
    first = str(names[int(np.flatnonzero(bad)[0])])
    return bad, f"{first} ({', '.join(f'eq. {CONSTRAINTS[n].eq}' for n in first.split(' / '))})"


class OutOfTime(Exception):
    """The planning budget ran out in a stage that has nothing to show for it yet."""


def smooth_and_check(checker: Checker, t: np.ndarray, bases_xy: np.ndarray, ee: np.ndarray,
                     theta0: np.ndarray, deadline: Deadline | None = None
                     ) -> tuple[TimedTrajectory, np.ndarray, np.ndarray, int, int, str]:
    """Splines, time parameterisation within the robot's motion limits
    (:func:`planners.timing.timed_trajectory`), dense re-check (with the inertial load of the
    timed accelerations) and repair by extra knots; returns the trajectory, the (possibly
    refined) waypoints, the repair rounds used before and after timing, and a message ('' when
    the trajectory passes).

    The untimed path is checked first, every ``ΔT / PATH_SUBSTEPS`` of the waypoint clock
    (:func:`path_violations`), and repaired without a timing while it breaks a constraint
    (:func:`_repair_untimed`): the splines stray from the straight edges near corners, and most
    rounds were spent on that, each costing a toppra run to find. Only then is the path timed
    and re-checked densely, which alone decides; up to ``REPAIR_ROUNDS`` repairs follow from
    that check (none when the untimed path still breaks a constraint: timing cannot mend it).
    No repair starts after ``deadline`` (None: no limit), and no timing when it passes before
    the first (then :class:`OutOfTime`). A path that cannot be timed within the limits raises
    :class:`planners.timing.TimingError`."""
    path_rounds = rounds = 0
    timed: tuple[TimedTrajectory, np.ndarray, np.ndarray, str] | None = None  # the latest
    while True:
        t, bases_xy, ee, path, n, clean = _repair_untimed(checker, t, bases_xy, ee, theta0,
                                                          deadline)
        path_rounds += n
        if deadline is not None and deadline.passed():  # no timing starts after the deadline
            if timed is None:
                raise OutOfTime("the time limit passed before the trajectory was timed")
            return timed[0], timed[1], timed[2], path_rounds, rounds - 1, timed[3]
        traj = time_path(path, t, DENSE_DT)  # the dense re-check of the timed path decides
        bad, msg = dense_violations(checker, traj)
        if not bad.any():
            return traj, bases_xy, ee, path_rounds, rounds, ""
        if (not clean or rounds == REPAIR_ROUNDS
                or (deadline is not None and deadline.passed())):
            return traj, bases_xy, ee, path_rounds, rounds, msg
        timed = (traj, bases_xy, ee, msg)
        rounds += 1
        t, bases_xy, ee = _repair(checker, t, bases_xy, ee, theta0, traj.s[bad])


def _repair_untimed(checker: Checker, t: np.ndarray, bases_xy: np.ndarray, ee: np.ndarray,
                    theta0: np.ndarray, deadline: Deadline | None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, MotionPath, int, bool]:
    """:func:`_repair` of the untimed path while :func:`path_violations` finds a point that
    breaks a constraint, up to ``PATH_REPAIR_ROUNDS`` times, none once ``deadline`` has passed.
    The repairs stop early when they do not pay: when the broken part of the path
    (:func:`_broken_extent`, in metres of travel, which inserting knots does not change) grows
    beyond ``PATH_DIVERGES`` times its least so far, or shrinks by less than ``PATH_PROGRESS``
    in ``PATH_STALE`` rounds running; the waypoints with the least broken part are kept then.
    Returns the waypoints (``t`` [s], ``bases_xy`` [m], ``ee`` [m]), their path, the repairs
    made and whether the path passes."""
    path = MotionPath(t, bases_xy, ee, theta0, checker.preset.robot)
    best: tuple[float, np.ndarray, np.ndarray, np.ndarray, MotionPath] | None = None
    rounds = stale = 0
    while True:
        u = np.linspace(t[0], t[-1], PATH_SUBSTEPS * (len(t) - 1) + 1)
        bad = path_violations(checker, path, u)[0]
        if not bad.any():
            return t, bases_xy, ee, path, rounds, True
        extent = _broken_extent(path, u, bad)
        if best is None or extent < PATH_PROGRESS * best[0]:
            stale = 0
        else:
            stale += 1
        if best is None or extent < best[0]:
            best = (extent, t, bases_xy, ee, path)
        if (rounds == PATH_REPAIR_ROUNDS or stale == PATH_STALE
                or extent > PATH_DIVERGES * best[0]
                or (deadline is not None and deadline.passed())):
            _, t, bases_xy, ee, path = best
            return t, bases_xy, ee, path, rounds, False
        rounds += 1
        t, bases_xy, ee = _repair(checker, t, bases_xy, ee, theta0, u[bad])
        path = MotionPath(t, bases_xy, ee, theta0, checker.preset.robot)


def _broken_extent(path: MotionPath, u: np.ndarray, bad: np.ndarray) -> float:
    """How much of the path breaks a constraint [m]: the bases' and the end-effector's travel
    over the steps of the samples ``u (N,)`` (N ≥ 2) that start at a flagged point (the last
    point: the step before it). A length of the path, not a count of samples: each knot the
    repair inserts adds ``ΔT`` to the waypoint clock (every segment keeps ``ΔT``), so the
    samples that cover one stretch change with every repair."""
    st = path.state(u)
    step = (np.linalg.norm(np.diff(st["p"], axis=0), axis=-1).sum(axis=-1)
            + np.linalg.norm(np.diff(st["P"], axis=0), axis=-1))  # (N − 1,)
    return float(step[np.minimum(np.flatnonzero(bad), len(step) - 1)].sum())


def _repair(checker: Checker, t: np.ndarray, bases_xy: np.ndarray, ee: np.ndarray,
            theta0: np.ndarray, u_bad: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The waypoints (``t`` [s], ``bases_xy``, ``ee``) with a knot inserted in the middle of every
    segment that holds a path parameter of ``u_bad`` [s] and in its neighbours, the end-effector
    at the new knots re-placed (:func:`_replace_inserted_ee`)."""
    dt = checker.preset.planner.dt
    seg = np.unique(np.clip(np.floor(u_bad / dt).astype(int), 0, len(t) - 2))
    seg = np.unique(np.concatenate([seg, np.clip(seg - 1, 0, None),
                                    np.clip(seg + 1, None, len(t) - 2)]))
    _, bases_xy = insert_midpoints(t, bases_xy, seg)
    t, ee = insert_midpoints(t, ee, seg)
    return t, bases_xy, _replace_inserted_ee(checker, t, bases_xy, ee, seg, theta0)


def _replace_inserted_ee(checker: Checker, t: np.ndarray, bases_xy: np.ndarray,
                         ee: np.ndarray, seg: np.ndarray, theta0: np.ndarray) -> np.ndarray:
    """Local re-planning of the end-effector at knots just inserted after segments ``seg`` (of
    the path before the insertion), at the poses the new path (``t`` [s], ``bases_xy``, ``ee``:
    after it) will pass there and half a segment to either side, as the end-effector search's
    cells (:func:`planners.timing.path_poses`, headings from ``theta0`` [rad];
    :func:`planners.ee_search.near_point`): the repair is for what happens between knots."""
    ee = ee.copy()
    seg = np.unique(seg)
    knots = seg + 1 + np.arange(len(seg))  # the inserted knots
    u = t[knots][:, None] + np.array([-0.5, 0.0, 0.5]) * checker.preset.planner.dt
    poses = path_poses(t, bases_xy, theta0, checker.preset.robot, u.ravel()).reshape(
        len(knots), 3, 4, 3)
    for q, around in zip(knots, poses, strict=True):  # the knot's pose, and those beside it
        ee[q] = near_point(checker, around[1], ee[q], checker.preset.planner.grid_step,
                           around=around[[0, 2]])
    return ee


AT_GOAL_MESSAGE = ("every base starts at its goal: the planners move the bases (the paper's "
                   "method), and a plan that moves only the end-effector is not supported")


def bases_at_goal(scenario: Scenario) -> bool:
    """Whether every base starts at its goal (within 1e-12 m): then there is no base motion to
    plan, and the base search could never add a vertex (every base has arrived at the root)."""
    start = np.asarray(scenario.bases_start, dtype=float)[:, :2]
    return bool(np.all(np.linalg.norm(start - np.asarray(scenario.bases_goal), axis=-1) < 1e-12))


def plan_scenario(scenario: Scenario, planner: str = "adaptive-rrt", seed: int = 0,
                  time_limit: float = 10.0, preset: Preset | None = None,
                  options: PlanOptions | None = None, sampler: Sampler | None = None,
                  max_iterations: int | None = None) -> Plan:
    """Plan the bases and the end-effector for ``scenario``.

    Raises ``ValueError`` for bad input (unknown planner, invalid scenario: the message names the
    base, obstacle and constraint). A search that fails in the budget returns a plan with
    ``success = False`` and a message saying why. ``sampler`` overrides the planner's sampler
    (the injection point for learned samplers). ``max_iterations``: a work budget of RRT
    iterations over all attempts besides ``time_limit`` (recorded in ``stats``); with a generous
    time limit it makes the plan independent of the machine's load.
    """
    if planner not in PLANNERS:  # checked before anything else is built
        raise ValueError(f"planner {planner!r}: unknown; expected one of {', '.join(PLANNERS)}")
    prepare_planner(planner)  # its kernels beyond the checker's, before the clock starts
    deadline = Deadline(time_limit)
    check_plan_args(scenario, seed, time_limit, max_iterations)
    options = options or PlanOptions()
    preset = with_margins(preset or scenario.resolve(), options)
    validate_scenario(scenario, preset)
    if bases_at_goal(scenario):
        return Plan(planner=planner, scenario=scenario, params=preset.to_params(), seed=seed,
                    success=False, message=AT_GOAL_MESSAGE,
                    stats={"attempts": 0, "iterations": 0, "nodes": 0, "restarts": 0,
                           "collision_checks": 0},
                    timing={"planning_time_s": time.perf_counter() - deadline.start})
    rng = np.random.default_rng(seed)
    checker = planning_checker(scenario, preset, options)
    planning = checker.preset
    rrt_planner = make_base_planner(planner, checker, planning, sampler)
    stats: dict[str, Any] = {"sampler": rrt_planner.sampler.name, "attempts": 0,
                             "iterations": 0, "nodes": 0, "restarts": 0,
                             "clearance_used": round(planning.robot.base_radius
                                                     - preset.robot.base_radius, 12),
                             "base_separation_used": round(planning.constraints.L_m, 12)}
    if max_iterations is not None:
        stats["max_iterations"] = int(max_iterations)
    timing: dict[str, float] = {}
    last: Attempt | None = None  # the latest attempt
    shown: Plan | None = None  # the latest timed trajectory: a failed plan keeps it too
    while deadline.remaining() > 0:  # a new tree when post-processing fails
        if max_iterations is not None:  # the work budget left for this attempt
            if stats["iterations"] >= max_iterations:
                break
            rrt_planner.max_iterations = max_iterations - stats["iterations"]
        stats["attempts"] += 1
        last = _attempt(checker, rrt_planner, rng, options, deadline)
        stats["iterations"] += last.iterations
        stats["nodes"] += last.nodes
        stats["restarts"] += last.restarts
        for key, seconds in last.timing.items():
            timing[key] = timing.get(key, 0.0) + seconds
        if last.waypoints is not None and last.trajectory is not None:
            shown = Plan(planner=planner, scenario=scenario, params=preset.to_params(),
                         waypoints=last.waypoints, trajectory=_trajectory_block(last.trajectory))
            stats.update(last.stats, path_length=shown.path_length, gamma_avg=shown.gamma_avg,
                         duration_s=shown.duration)
        stats["stage"] = last.stage
        if not last.success:  # why each attempt failed, in order ("stage: message")
            stats.setdefault("failed_attempts", []).append(f"{last.stage}: {last.message}")
        if last.success or last.final:
            break
    stats["collision_checks"] = checker.collision_checks + checker.ee_checks
    stats["base_checks"] = checker.collision_checks
    stats["ee_checks"] = checker.ee_checks
    timing["planning_time_s"] = time.perf_counter() - deadline.start
    message = (last.message if last is not None else
               f"the time limit of {time_limit:g} s ran out before the first attempt")
    if (last is not None and not last.success and max_iterations is not None
            and stats["iterations"] >= max_iterations and stats["attempts"] > 1):
        # the last attempt's "within N iterations" counts only what the earlier ones left
        message = (f"no plan within {max_iterations} iterations, the work budget, over "
                   f"{stats['attempts']} attempts (the last: {last.message})")
    blocks = {} if shown is None else {"waypoints": shown.waypoints,
                                       "trajectory": shown.trajectory}
    return Plan(planner=planner, scenario=scenario, params=preset.to_params(), seed=seed,
                success=last is not None and last.success, message=message, stats=stats,
                timing=timing, **blocks)


def _attempt(checker: Checker, rrt_planner: BaseRRT, rng: np.random.Generator,
             options: PlanOptions, deadline: Deadline) -> Attempt:
    """One search: RRT, shortcut, end-effector, smoothing and dense check."""
    preset, scenario = checker.preset, checker.scenario
    rrt = rrt_planner.solve(rng, deadline.remaining())
    tree = rrt.tree
    done = Attempt(iterations=rrt.iterations, nodes=tree.n if rrt.nodes is None else rrt.nodes,
                   timing={"rrt_s": rrt.time_s}, stage="rrt", restarts=rrt.restarts)
    if not rrt.success:
        done.final = True
        done.message = (deadline.ran_out(rrt.message)
                        if deadline.remaining() <= 0.001 * deadline.limit else rrt.message)
        return done
    path = np.array(rrt.path)
    theta0 = np.asarray(scenario.bases_start)[:, 2]
    pos, witness = tree.pos[path], tree.ee[path]
    if deadline.passed():  # the search ended at the limit: no time for the stages after it
        done.final = True
        done.message = deadline.ran_out("the base search ended at the time limit")
        return done
    if options.shortcut:
        pos, witness = shortcut_path(rrt_planner, pos, witness, theta0)
    t_way = np.arange(len(pos)) * preset.planner.dt
    # the poses the timed trajectory will pass at the path parameters u = t_q − ΔT/2, t_q,
    # t_q + ΔT/2 (its headings follow the trailer model; the bases' path does not depend on the
    # end-effector); beyond the ends, path_poses gives the end poses
    u = t_way[:, None] + np.array([-0.5, 0.0, 0.5]) * preset.planner.dt
    around = path_poses(t_way, pos, theta0, preset.robot, u.ravel()).reshape(len(pos), 3, 4, 3)
    bases = np.concatenate([pos, around[:, 1, :, 2:]], axis=-1)
    t1 = time.perf_counter()
    ee, why = ee_path(checker, bases, options, witness=witness, around=around,
                      deadline=deadline)
    done.timing["ee_s"] = time.perf_counter() - t1
    if ee is None:
        done.stage = "end-effector"
        done.message = deadline.ran_out(why) if deadline.passed() else why
        return done
    t2 = time.perf_counter()
    done.stage = "smoothing"
    try:
        traj, bases_xy, ee, path_rounds, rounds, msg = smooth_and_check(
            checker, t_way, pos, ee, theta0, deadline=deadline)
    except (TimingError, OutOfTime) as exc:
        done.timing["smoothing_s"] = time.perf_counter() - t2
        done.message = str(exc)
        if isinstance(exc, OutOfTime):
            done.final, done.message = True, deadline.ran_out(str(exc))
        return done
    done.timing["smoothing_s"] = time.perf_counter() - t2
    done.trajectory = traj
    done.waypoints = _waypoints(checker, traj, bases_xy, ee)
    done.stats = {"waypoints": len(ee), "path_repair_rounds": path_rounds,
                  "repair_rounds": rounds, "dense_samples": len(traj.t)}
    if deadline.passed():
        done.stage, done.final = "rrt", True  # recorded as before: no time for another attempt
        done.message = f"plan took longer than the time limit of {deadline.limit:g} s"
    elif msg:
        done.message = msg
    else:
        done.stage = "done"
    return done


def _waypoints(checker: Checker, traj: TimedTrajectory, bases_xy: np.ndarray,
               ee: np.ndarray) -> dict[str, np.ndarray]:
    """The plan's waypoints: the trajectory's headings at the waypoints (not those of the
    nearest sample), and tensions that keep every tipping moment at most ``−tip_margin``
    [N·m] (eq. 7 with the planner's margin; the LP's most upright tensions where none does)."""
    robot = checker.preset.robot
    bases = np.concatenate([bases_xy, traj.waypoint_theta[..., None]], axis=-1)
    gk, gs, _ = performance(bases, ee, robot)
    cs = cable_state(bases, ee, robot)
    tensions = tension_distribution(cs.u, cs.c0 + checker.tip_margin, cs.C, robot).tensions
    return {"t": traj.waypoint_t, "bases": bases, "ee": ee, "gamma_k": gk, "gamma_s": gs,
            "tensions": tensions}


def _trajectory_block(traj: TimedTrajectory) -> dict[str, np.ndarray]:
    """The plan file's ``trajectory`` block of a timed trajectory."""
    return {"t": traj.t, "bases": traj.bases, "ee": traj.ee, "wheel_speeds": traj.wheel}
