"""Time parameterisation of a planned path within the robot's motion limits (toppra).

The planner fixes the *geometric* path: per base the rest-to-rest quintic spline through its
waypoints and the end-effector's likewise (:mod:`planners.smoothing`), all on one path parameter
``u`` [s] (waypoint ``k`` at ``u = k ΔT``, the planner's own clock). This module finds how fast to
run along it: ``u(t)`` with ``u̇ ≥ 0``, from rest to rest, as fast as the limits of
:class:`~mcdpr_gym.config.RobotConfig` allow. The solver is toppra (time-optimal path
parameterisation by reachability analysis, Pham & Pham 2018), given the path's derivatives.

Headings. A base is a differential drive whose column (the point the path gives) lies ``d``
ahead of its wheel axle (:func:`mcdpr_gym.envs.backends.axle_offset`). The axle moves along the
heading, so the heading follows the column's path like a trailer:
``dθ/du = h⊥(θ)·p'(u) / d`` from the start heading — a function of the path alone, not of its
timing. The column may then move sideways at ``d ω``, the axle never does, and the env's
tracker (which commands exactly this point) can follow it. The ODE is integrated with RK4 on a
fine grid, whose nodes are joined by cubic Hermite pieces with the ODE's own rates.

Every limit is a constraint on a *virtual coordinate* ``q(u)`` of the path, of toppra's two forms
``|q'(u) u̇| ≤ v`` and ``|q'(u) ü + q''(u) u̇²| ≤ a``:

* base forward speed: ``q' = |p_j'|``; end-effector speed: ``q' = |P'|``;
* wheel speeds and accelerations: ``q' = (p_j'·h_j ∓ θ_j' b/2) / r`` (``p_j'·h_j`` is the
  axle's speed; track ``b``, wheel radius ``r``);
* cable rates: ``q' = u_ij·(P' − p_j')`` (exit points ride on the column's axis);
* turn rate and turn acceleration: ``q = θ_j``;
* base acceleration: its projections on four directions 45° apart, each bounded by
  ``a cos(π/8)``: an octagon inside the disk ``|a| ≤ a_max`` (at most 7.6 % of it is given up);
  the end-effector: the same octagon horizontally at ``a_e/√2`` and ``|z̈| ≤ a_e/√2``.

toppra enforces the constraints at its grid points; the result is sampled and checked against
the true limits, and timed again with tighter limits if a sample breaks one
(:data:`SAFETY`).

Units: metres, seconds, radians; speeds [m/s], [rad/s]; accelerations [m/s²], [rad/s²].
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import toppra.algorithm as algo  # imported here (≈ 2 s, it loads matplotlib), not in a time limit
import toppra.constraint as constraint
from scipy.interpolate import CubicHermiteSpline

from mcdpr_gym.config import RobotConfig
from mcdpr_gym.envs.backends import axle_offset
from mcdpr_gym.model import kernels
from mcdpr_gym.model.motion import difference_violations
from planners.smoothing import (
    PathSpline,
    Trajectory,
    drive_wheel_speeds,
    fit_base_path,
    fit_ee_path,
    sample_times,
    track_width,
)

ODE_STEP = 0.01  # largest RK4 step of the heading ODE in path units [s]
GRID_PER_U = 12.0  # toppra grid points per path unit (ΔT = 0.2 s: 2.4) [1/s]
GRID_MIN = 40  # fewest toppra grid points of a path
# shares of the limits tried in turn until every sample passes [-]; the plan keeps the rest of
# every limit for the tracker's feedback (a reference at 100 % leaves none: measured in
# PyBullet, docs/planner.md "Motion limits and timing")
SAFETY = (0.8, 0.72, 0.64)
REFINE_ROUNDS = 3  # grid refinements around violating samples at each share
BIG = 1.0e6  # bound of the coordinates a constraint does not apply to
_DIRS = np.array([[1.0, 0.0], [np.sqrt(0.5), np.sqrt(0.5)], [0.0, 1.0],
                  [-np.sqrt(0.5), np.sqrt(0.5)]])  # (4, 2) octagon directions
_OCTAGON = np.cos(np.pi / 8)  # inscribed share of the disk


class TimingError(ValueError):
    """The path cannot be timed within the limits (toppra found no parameterisation)."""


@dataclass(frozen=True, eq=False)
class TimedTrajectory(Trajectory):
    """A :class:`~planners.smoothing.Trajectory` on the robot's own clock, with the rates the
    motion limits bound (N samples, Q waypoints)."""

    s: np.ndarray  # (N,) path parameter of each sample [s of the waypoint clock]
    turn_rate: np.ndarray  # (N, 4) heading rates [rad/s]
    turn_acc: np.ndarray  # (N, 4) heading accelerations [rad/s²]
    wheel_acc: np.ndarray  # (N, 4, 2) wheel angular accelerations [rad/s²]
    cable_rate: np.ndarray  # (N, 8) cable length rates [m/s]
    waypoint_t: np.ndarray  # (Q,) times at which the waypoints are passed [s]
    waypoint_theta: np.ndarray  # (Q, 4) the bases' headings there [rad]


class TrailerHeadings:
    """Headings of the bases along their column paths: ``dθ/du = h⊥(θ)·p'(u) / d``.

    ``splines`` (4 :class:`PathSpline`, columns [m] against ``u`` [s]), ``theta0 (4,)`` [rad],
    ``d`` [m] > 0, integrated by RK4 with steps of at most :data:`ODE_STEP` on ``[u0, u1]``.
    """

    def __init__(self, splines: list[PathSpline], theta0: np.ndarray, d: float, u0: float,
                 u1: float) -> None:
        if not d > 0.0:
            raise ValueError(f"axle offset d = {d!r}: expected > 0 (the column ahead of the axle)")
        self.splines, self.d = splines, float(d)
        n = max(int(np.ceil((u1 - u0) / ODE_STEP)), 1)
        self.u = np.linspace(u0, u1, n + 1)
        half = np.linspace(u0, u1, 2 * n + 1)
        dp = np.stack([s(half, 1) for s in splines], axis=1)  # (2n + 1, 4, 2)
        th = np.empty((n + 1, len(splines)))
        h = float(self.u[1] - self.u[0])
        if kernels.enabled():
            kernels.trailer_headings_rk4(np.ascontiguousarray(dp), np.array(theta0, dtype=float),
                                         h, self.d, th)
        else:
            th[0] = theta0
            for k in range(n):
                a, m, b = dp[2 * k], dp[2 * k + 1], dp[2 * k + 2]
                k1 = self._rate(th[k], a)
                k2 = self._rate(th[k] + 0.5 * h * k1, m)
                k3 = self._rate(th[k] + 0.5 * h * k2, m)
                k4 = self._rate(th[k] + h * k3, b)
                th[k + 1] = th[k] + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.theta = th
        # C¹ between the nodes (Hermite with the ODE's own rates): the samples' heading
        # differences then agree with the rates (a linear interpolation has kinks at the nodes)
        self.spline = CubicHermiteSpline(self.u, th, self._rate(th, dp[::2]), axis=0)

    def _rate(self, th: np.ndarray, dp: np.ndarray) -> np.ndarray:
        return (-np.sin(th) * dp[..., 0] + np.cos(th) * dp[..., 1]) / self.d

    def __call__(self, u: np.ndarray, dp: np.ndarray, ddp: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``θ`` (N, 4) [rad], ``θ'`` and ``θ''`` w.r.t. ``u`` at ``u (N,)`` given the columns'
        ``p'`` and ``p''`` (N, 4, 2) there."""
        th = np.asarray(self.spline(np.clip(u, self.u[0], self.u[-1])))
        c, s = np.cos(th), np.sin(th)
        d1 = (-s * dp[..., 0] + c * dp[..., 1]) / self.d
        fwd = c * dp[..., 0] + s * dp[..., 1]
        d2 = (-fwd * d1 + (-s * ddp[..., 0] + c * ddp[..., 1])) / self.d
        return th, d1, d2


class MotionPath:
    """The geometric path of bases and end-effector as toppra sees it: the virtual coordinates
    of the module docstring, their first and second derivatives w.r.t. ``u``.

    Implements toppra's ``AbstractGeometricPath`` interface (``__call__(u, order)``, ``dof``,
    ``path_interval``); order 0 returns zeros (toppra's velocity and acceleration constraints
    need derivatives only; positions come from :meth:`state`).
    """

    def __init__(self, t_way: np.ndarray, bases_xy: np.ndarray, ee: np.ndarray,
                 theta0: np.ndarray, robot: RobotConfig) -> None:
        self.robot, self.track = robot, track_width(robot)
        self.ee_spline = fit_ee_path(t_way, ee)
        self.splines = [fit_base_path(t_way, bases_xy[:, j]) for j in range(bases_xy.shape[1])]
        self.u0, self.u1 = float(t_way[0]), float(t_way[-1])
        self.headings = TrailerHeadings(self.splines, theta0, axle_offset(robot), self.u0,
                                        self.u1)
        self.anchors = robot.anchors  # (8, 3) b_ij
        self.heights = robot.heights  # (8,) h_i per cable
        self._last: tuple[bytes, dict[str, np.ndarray]] | None = None  # see state()

    @property
    def dof(self) -> int:
        return 4 + 1 + 8 + 8 + 16 + 4 + 5

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.u0, self.u1])

    def state(self, u: np.ndarray) -> dict[str, np.ndarray]:
        """Positions and ``u``-derivatives at ``u (N,)``: ``p`` (N, 4, 2) and ``dp``, ``ddp``;
        ``P``, ``dP``, ``ddP`` (N, 3); ``th``, ``dth``, ``ddth`` (N, 4). The last answer is kept:
        toppra asks for the first and the second derivatives at the same grid, once per
        constraint."""
        u = np.asarray(u, dtype=float)
        key = u.tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        st = self._state(u)
        self._last = (key, st)
        return st

    def _state(self, u: np.ndarray) -> dict[str, np.ndarray]:
        p, dp, ddp = (np.stack([s(u, k) for s in self.splines], axis=1) for k in (0, 1, 2))
        th, dth, ddth = self.headings(u, dp, ddp)
        return {"p": p, "dp": dp, "ddp": ddp, "P": self.ee_spline(u),
                "dP": self.ee_spline(u, 1), "ddP": self.ee_spline(u, 2),
                "th": th, "dth": dth, "ddth": ddth}

    def cable_rates(self, st: dict[str, np.ndarray]) -> np.ndarray:
        """``dl/du`` (N, 8) of every cable [m per path unit]."""
        a = np.repeat(st["p"], 2, axis=1)  # (N, 8, 2) exit points' xy
        a = np.concatenate([a, np.broadcast_to(self.heights[None, :, None], a.shape[:2] + (1,))],
                           axis=-1)
        l = st["P"][:, None, :] + self.anchors[None] - a
        unit = l / np.linalg.norm(l, axis=-1, keepdims=True)
        da = np.concatenate([np.repeat(st["dp"], 2, axis=1), np.zeros(a.shape[:2] + (1,))], -1)
        return np.sum(unit * (st["dP"][:, None, :] - da), axis=-1)

    def wheels(self, st: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Wheel angular speeds per path unit (N, 8) [rad] (left, right per base, ``(p'·h ∓
        θ' b/2) / r``) and their derivatives w.r.t. ``u``."""
        c, s = np.cos(st["th"]), np.sin(st["th"])
        dp, ddp, dth = st["dp"], st["ddp"], st["dth"]
        fwd = c * dp[..., 0] + s * dp[..., 1]
        dfwd = dth * (-s * dp[..., 0] + c * dp[..., 1]) + c * ddp[..., 0] + s * ddp[..., 1]
        w1 = drive_wheel_speeds(fwd, dth, self.track, self.robot.wheel_radius)
        w2 = drive_wheel_speeds(dfwd, st["ddth"], self.track, self.robot.wheel_radius)
        return w1.reshape(len(fwd), -1), w2.reshape(len(fwd), -1)

    def __call__(self, u: np.ndarray | float, order: int = 0) -> np.ndarray:
        u = np.atleast_1d(np.asarray(u, dtype=float))
        if order == 0:
            return np.zeros((u.shape[0], self.dof))
        st = self.state(u)
        n = u.shape[0]
        w1, w2 = self.wheels(st)
        if order == 1:
            return np.concatenate([
                np.linalg.norm(st["dp"], axis=-1),  # base speeds
                np.linalg.norm(st["dP"], axis=-1)[:, None],  # end-effector speed
                self.cable_rates(st),
                w1,  # wheels
                (st["dp"] @ _DIRS.T).reshape(n, 16),  # base acceleration octagons
                st["dth"],  # headings
                st["dP"][:, :2] @ _DIRS.T, st["dP"][:, 2:]], axis=1)
        if order == 2:
            return np.concatenate([np.zeros((n, 4 + 1 + 8)), w2,
                                   (st["ddp"] @ _DIRS.T).reshape(n, 16), st["ddth"],
                                   st["ddP"][:, :2] @ _DIRS.T, st["ddP"][:, 2:]], axis=1)
        raise ValueError(f"order = {order!r}: expected 0, 1 or 2")

    def limits(self, share: float) -> tuple[np.ndarray, np.ndarray]:
        """toppra's velocity and acceleration bounds ``(dof, 2)`` at ``share`` of the limits."""
        r = self.robot
        v = np.r_[np.full(4, r.max_base_speed), r.max_ee_speed, np.full(8, r.max_cable_speed),
                  np.full(8, r.max_wheel_speed), np.full(16, BIG), np.full(4, r.max_turn_rate),
                  np.full(5, BIG)]
        a = np.r_[np.full(13, BIG), np.full(8, r.max_wheel_accel),
                  np.full(16, r.max_base_accel * _OCTAGON), np.full(4, r.max_turn_accel),
                  np.full(4, r.max_ee_accel * _OCTAGON / np.sqrt(2.0)),
                  r.max_ee_accel / np.sqrt(2.0)]
        v, a = v * share, a * share
        return np.column_stack([-v, v]), np.column_stack([-a, a])


def _grid(path: MotionPath, t_way: np.ndarray) -> np.ndarray:
    """The waypoints (and the prefix's start), each interval between them split evenly into
    pieces of at most ``1 / GRID_PER_U`` (no sliver intervals, which upset toppra's solver)."""
    knots = _merge(np.r_[path.u0, t_way])
    per = max(GRID_PER_U, GRID_MIN / max(path.u1 - path.u0, 1e-9))
    parts = [np.linspace(a, b, max(int(np.ceil((b - a) * per)), 1) + 1)[:-1]
             for a, b in itertools.pairwise(knots)]
    return _merge(np.r_[np.concatenate(parts), knots[-1]])


def _merge(points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Sorted unique grid points, dropping any within ``tol`` [s] of its predecessor."""
    g = np.unique(points)
    keep = np.r_[True, np.diff(g) > tol]
    return g[keep]


class _Window:
    """``path`` restricted to ``[grid[0], grid[-1]]`` (toppra's grid must span the interval)."""

    def __init__(self, path: MotionPath, grid: np.ndarray) -> None:
        self.path, self.path_interval, self.dof = path, np.array([grid[0], grid[-1]]), path.dof

    def __call__(self, u: np.ndarray | float, order: int = 0) -> np.ndarray:
        return self.path(u, order)


class _Columns:
    """A path seen through some of its coordinates ``cols`` (toppra's constraints evaluate the
    path they are given in full)."""

    def __init__(self, path: _Window, cols: np.ndarray) -> None:
        self.path, self.cols, self.dof = path, cols, len(cols)
        self.path_interval = path.path_interval

    def __call__(self, u: np.ndarray | float, order: int = 0) -> np.ndarray:
        return self.path(u, order)[:, self.cols]


class _VelocityOn(constraint.JointVelocityConstraint):
    """toppra's velocity bounds on the coordinates ``cols`` of the path only."""

    def __init__(self, vlim: np.ndarray, cols: np.ndarray) -> None:
        super().__init__(vlim[cols])
        self.cols = cols

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):  # type: ignore[no-untyped-def]
        return super().compute_constraint_params(_Columns(path, self.cols), gridpoints)


class _AccelerationOn(constraint.JointAccelerationConstraint):
    """toppra's acceleration bounds on the coordinates ``cols`` of the path only."""

    def __init__(self, alim: np.ndarray, cols: np.ndarray) -> None:
        super().__init__(alim[cols],
                         discretization_scheme=constraint.DiscretizationType.Interpolation)
        self.cols = cols

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):  # type: ignore[no-untyped-def]
        return super().compute_constraint_params(_Columns(path, self.cols), gridpoints)


_CONSTRAINTS: dict[bytes, list] = {}  # toppra's constraints by their limits (see _constraints)


def _constraints(path: MotionPath, share: float) -> list:
    """toppra's velocity and acceleration constraints on the virtual coordinates, at ``share``
    of every limit, each on the coordinates it bounds (the ``BIG`` ones are left out). Built
    once per set of limits and kept (they hold nothing of a path; their construction formats
    the limits for a log, ~15 ms)."""
    vlim, alim = path.limits(share)
    key = vlim.tobytes() + alim.tobytes()
    if key not in _CONSTRAINTS:
        if len(_CONSTRAINTS) >= 64:
            _CONSTRAINTS.clear()
        _CONSTRAINTS[key] = [_VelocityOn(vlim, np.flatnonzero(vlim[:, 1] < share * BIG)),
                             _AccelerationOn(alim, np.flatnonzero(alim[:, 1] < share * BIG))]
    return _CONSTRAINTS[key]


def _toppra(path: MotionPath, grid: np.ndarray, cons: list) -> np.ndarray:
    """Path speeds ``u̇`` (len(grid),) at the grid points under the constraints ``cons``, or
    :class:`TimingError`."""
    inst = algo.TOPPRA(cons, _Window(path, grid), gridpoints=grid, solver_wrapper="seidel")
    _, sd, _ = inst.compute_parameterization(0.0, 0.0)
    if sd is None or not np.all(np.isfinite(sd)):
        raise TimingError("no time parameterisation within the motion limits (toppra)")
    return np.maximum(np.asarray(sd, dtype=float), 0.0)


def _rest_points(path: MotionPath, grid: np.ndarray) -> np.ndarray:
    """Indices of the grid points where nothing moves (every ``q'(u) = 0``): the motion must
    stop there (``u̇ = 0``), since no constraint bounds ``u̇`` at such a point."""
    q1 = np.abs(path(grid, 1)).max(axis=1)
    idx = np.flatnonzero(q1 <= 1e-12)
    return np.unique(np.r_[0, idx, len(grid) - 1])


def _refine(path: MotionPath, grid: np.ndarray) -> np.ndarray:
    """``grid`` with points added between two adjacent rest points that have motion between."""
    rest = _rest_points(path, grid)
    adjacent = rest[:-1][np.diff(rest) == 1]
    if not adjacent.size:
        return grid
    extra = [np.linspace(grid[i], grid[i + 1], 10)[1:-1] for i in adjacent]
    return _merge(np.r_[grid, np.concatenate(extra)])


def _speeds(path: MotionPath, grid: np.ndarray, share: float) -> np.ndarray:
    """``u̇`` at the grid points: toppra on every stretch between two rest points."""
    sd = np.zeros(len(grid))
    rest = _rest_points(path, grid)
    cons = _constraints(path, share)
    for a, b in itertools.pairwise(rest):
        if b - a < 2:
            continue  # adjacent rest points: nothing moves between them (see _refine)
        sd[a: b + 1] = _toppra(path, grid[a: b + 1], cons)
    return sd


def _clock(grid: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """Times [s] at the grid points for constant path acceleration between them."""
    du = np.diff(grid)
    mean = 0.5 * (sd[1:] + sd[:-1])
    dt = np.divide(du, mean, out=np.zeros_like(du), where=mean > 0.0)  # still: no time
    return np.r_[0.0, np.cumsum(dt)]


def _sample_rates(traj: TimedTrajectory) -> dict[str, np.ndarray]:
    """The analytic rate each motion limit bounds, largest per sample (N,), by field name."""
    per_sample = {
        "max_base_speed": np.linalg.norm(traj.base_vel, axis=-1),
        "max_base_accel": np.linalg.norm(traj.base_acc, axis=-1),
        "max_turn_rate": np.abs(traj.turn_rate),
        "max_turn_accel": np.abs(traj.turn_acc),
        "max_wheel_speed": np.abs(traj.wheel),
        "max_wheel_accel": np.abs(traj.wheel_acc),
        "max_ee_speed": np.linalg.norm(traj.ee_vel, axis=-1),
        "max_ee_accel": np.linalg.norm(traj.ee_acc, axis=-1),
        "max_cable_speed": np.abs(traj.cable_rate),
    }
    return {k: v.reshape(len(traj.t), -1).max(axis=1) for k, v in per_sample.items()}


def limit_violations(traj: TimedTrajectory, robot: RobotConfig, tol: float = 1e-6
                     ) -> dict[str, float]:
    """Largest value / limit − 1 of every motion limit over the samples, where above ``tol``.

    Uses the analytic velocities and accelerations of the record (``base_vel``, ``turn_rate``,
    …); an empty result means every sample is within every limit.
    """
    out = {}
    for name, values in _sample_rates(traj).items():
        worst = float(values.max(initial=0.0)) / getattr(robot, name) - 1.0
        if worst > tol:
            out[name] = worst
    return out


def _difference_violations(traj: TimedTrajectory, robot: RobotConfig, k: float) -> np.ndarray:
    """Samples (N,) next to a difference quotient of the samples beyond a limit (× ``k``): what
    an independent check of the plan file sees (tests/planners/recheck.py,
    :func:`mcdpr_gym.plan.plan_problems`). A quotient is a mean of the derivative, so it exceeds
    a limit only where the motion between samples does."""
    return difference_violations(traj.t, traj.bases, traj.ee, traj.wheel, robot, k)


def _bad_samples(traj: TimedTrajectory, robot: RobotConfig, tol: float = 1e-6) -> np.ndarray:
    """Samples (N,) at which some motion limit is exceeded by more than ``tol`` (relative), by
    the analytic rates or by the difference quotients of the samples."""
    k = 1.0 + tol
    bad = _difference_violations(traj, robot, k) if len(traj.t) >= 3 else \
        np.zeros(len(traj.t), dtype=bool)
    for name, values in _sample_rates(traj).items():
        bad |= values > k * getattr(robot, name)
    return bad


def _densify(grid: np.ndarray, u_bad: np.ndarray) -> np.ndarray:
    """``grid`` with every interval that holds a ``u_bad`` value split in four."""
    i = np.unique(np.clip(np.searchsorted(grid, u_bad) - 1, 0, len(grid) - 2))
    i = np.unique(np.r_[i, np.clip(i - 1, 0, None), np.clip(i + 1, None, len(grid) - 2)])
    extra = grid[i, None] + np.diff(grid)[i, None] * np.array([0.25, 0.5, 0.75])[None]
    return _merge(np.r_[grid, extra.ravel()])


def path_poses(t_way: np.ndarray, bases_xy: np.ndarray, theta0: np.ndarray, robot: RobotConfig,
               u: np.ndarray) -> np.ndarray:
    """Base poses ``(N, 4, 3)`` [m, m, rad] at the path parameters ``u (N,)`` [s] of the path
    that :func:`timed_trajectory` times: the columns on their splines through ``bases_xy
    (Q, 4, 2)`` at ``t_way (Q,)``, the headings of the trailer model (:class:`TrailerHeadings`)
    from ``theta0 (4,)``. These are the poses the timed trajectory passes (and the dense
    re-check tests); they depend neither on the end-effector nor on the timing. ``u`` outside
    ``[t_way[0], t_way[-1]]`` gives the end poses. Raises ``ValueError`` for fewer than 2 knots."""
    t_way = np.asarray(t_way, float)
    if t_way.shape[0] < 2:
        raise ValueError(f"t_way: expected at least 2 knots, got {t_way.shape[0]}")
    path = MotionPath(t_way, np.asarray(bases_xy, float), np.zeros((len(t_way), 3)),
                      np.asarray(theta0, float), robot)
    st = path.state(np.asarray(u, float))
    return np.concatenate([st["p"], st["th"][..., None]], axis=-1)


def timed_trajectory(t_way: np.ndarray, bases_xy: np.ndarray, ee: np.ndarray,
                     theta0: np.ndarray, robot: RobotConfig, dt_sample: float
                     ) -> TimedTrajectory:
    """The fastest rest-to-rest motion along the planned path within ``robot``'s limits.

    ``t_way (Q,)`` [s] the waypoints' path parameters, ``bases_xy (Q, 4, 2)`` [m], ``ee (Q, 3)``
    [m], ``theta0 (4,)`` start headings [rad]; samples every ``dt_sample`` [s] and at the end.
    Raises :class:`TimingError` (a ``ValueError``) where no timing keeps every sample within the
    limits.
    """
    path = MotionPath(np.asarray(t_way, float), np.asarray(bases_xy, float),
                      np.asarray(ee, float), np.asarray(theta0, float), robot)
    return time_path(path, t_way, dt_sample)


def time_path(path: MotionPath, t_way: np.ndarray, dt_sample: float) -> TimedTrajectory:
    """:func:`timed_trajectory` of a built ``path`` through the knots ``t_way (Q,)`` [s] (the
    path's own), within its robot's limits."""
    robot = path.robot
    grid = _refine(path, _grid(path, np.asarray(t_way, float)))
    worst: dict[str, float] = {}
    for share in SAFETY:
        for _ in range(REFINE_ROUNDS + 1):
            sd = _speeds(path, grid, share)
            traj = _sample(path, grid, sd, _clock(grid, sd), np.asarray(t_way, float),
                           dt_sample)
            bad = _bad_samples(traj, robot)
            if not bad.any():
                return traj
            grid = _refine(path, _densify(grid, traj.s[bad]))
        worst = limit_violations(traj, robot)
    if not worst:  # only the difference quotients: the motion between samples breaks a limit
        raise TimingError("timed trajectory breaks a motion limit between its samples even at "
                          f"{SAFETY[-1]:.0%} of the limits")
    name = max(worst, key=worst.__getitem__)
    raise TimingError(f"timed trajectory exceeds {name} by {100 * worst[name]:.1f} % "
                      f"even at {SAFETY[-1]:.0%} of the limits")


def _sample(path: MotionPath, grid: np.ndarray, sd: np.ndarray, t_grid: np.ndarray,
            t_way: np.ndarray, dt_sample: float) -> TimedTrajectory:
    """The timed motion sampled every ``dt_sample`` [s] (and at its end)."""
    t = sample_times(0.0, float(t_grid[-1]), dt_sample)
    i = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, len(grid) - 2)
    du = grid[i + 1] - grid[i]
    sdd = (sd[i + 1] ** 2 - sd[i] ** 2) / (2.0 * du)  # constant between grid points
    tau = t - t_grid[i]
    u = np.minimum(grid[i] + sd[i] * tau + 0.5 * sdd * tau**2, grid[i + 1])
    ud = np.maximum(sd[i] + sdd * tau, 0.0)
    u[-1], ud[-1] = grid[-1], 0.0
    st = path.state(u)
    vel = st["dp"] * ud[:, None, None]
    acc = st["ddp"] * (ud**2)[:, None, None] + st["dp"] * sdd[:, None, None]
    omega = st["dth"] * ud[:, None]
    w1, w2 = path.wheels(st)
    wheel = (w1 * ud[:, None]).reshape(-1, 4, 2)
    wheel_acc = (w2 * (ud**2)[:, None] + w1 * sdd[:, None]).reshape(-1, 4, 2)
    bases = np.concatenate([st["p"], st["th"][..., None]], axis=-1)
    k = np.searchsorted(grid, t_way)
    return TimedTrajectory(
        t=t, bases=bases, ee=st["P"], base_vel=vel, base_acc=acc,
        ee_vel=st["dP"] * ud[:, None],
        ee_acc=st["ddP"] * (ud**2)[:, None] + st["dP"] * sdd[:, None], wheel=wheel,
        s=u, turn_rate=omega, turn_acc=st["ddth"] * (ud**2)[:, None] + st["dth"] * sdd[:, None],
        cable_rate=path.cable_rates(st) * ud[:, None], waypoint_t=t_grid[k],
        waypoint_theta=path.state(np.asarray(t_way, float))["th"], wheel_acc=wheel_acc)
