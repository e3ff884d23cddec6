"""Post-processing of a planned path: rest-to-rest quintic splines, headings and wheel speeds.

The paper smooths the waypoint path with "cubic splines … velocities and accelerations at initial
and final position points are null". A cubic spline cannot impose both the velocity and the
acceleration at both ends, so we use quintic splines (degree 5, C⁴ at the interior knots) with
``v = a = 0`` at the ends (docs/planner.md, "Post-processing"). Waypoint ``k`` is reached at
``t_k = k ΔT`` (``PlannerConfig.dt``).

A base that has arrived stays exactly at its goal: in our RRT each base moves on waypoints
``0..A_j`` and repeats its goal afterwards. One spline through repeated points rings, so
:func:`fit_base_path` and :func:`fit_ee_path` split the path at every run of identical consecutive
points into independent rest-to-rest pieces (``v = a = 0`` at both ends of each piece) and hold
the point during the runs. The pieces join with ``v = a = 0``, so the whole path is C².

Units: positions [m], times [s], velocities [m/s], accelerations [m/s²], angles [rad], wheel
speeds [rad/s].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from mcdpr_gym.config import RobotConfig

DEGREE = 5  # quintic splines
WHEEL_RADIUS = 0.05  # radius of the driven wheels [m]; our choice (the paper gives none)
DEFAULT_TRACK = 0.32  # distance between the driven-wheel contacts of the paper preset [m]
REST_TOL = 1e-12  # two consecutive waypoints closer than this (max-norm) [m] are "identical"


@dataclass(frozen=True, eq=False)
class PathSpline:
    """A path ``p(t)`` of dimension ``d`` on ``[t0, t1]``, held constant outside.

    ``spline`` is a degree-5 :class:`scipy.interpolate.BSpline` with values of shape (d,), or
    ``None`` for a constant path (then ``start`` is the point). Knots of multiplicity 6 join
    independent rest-to-rest pieces. On the rest intervals ``holds`` (H, 2) [s] the path is
    exactly ``hold_points`` (H, d) [m] (no round-off of the spline), and at ``t <= t0`` /
    ``t >= t1`` exactly ``start`` / ``end``.
    """

    t0: float  # start time [s]
    t1: float  # end time [s]
    spline: BSpline | None
    start: np.ndarray  # (d,) position at t0 [m]
    end: np.ndarray  # (d,) position at t1 [m]
    holds: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (H, 2) [s]
    hold_points: np.ndarray | None = None  # (H, d) [m]; None: no holds

    @property
    def dim(self) -> int:
        """Dimension ``d`` of the path."""
        return int(self.start.shape[0])

    def __call__(self, t: np.ndarray | float, nu: int = 0) -> np.ndarray:
        """Position (``nu = 0``), velocity (1) or acceleration (2) at times ``t``.

        ``t`` of shape (N,) [s] gives an array (N, d). Outside ``[t0, t1]`` the end positions are
        held and all derivatives are zero.
        """
        if nu < 0:
            raise ValueError(f"nu = {nu!r}: expected a non-negative derivative order")
        t = np.asarray(t, dtype=float)
        shape = t.shape + (self.dim,)
        if self.spline is None:
            out = np.zeros(shape)
        else:
            tc = np.clip(t, self.t0, self.t1)
            out = np.asarray(self.spline(tc.ravel(), nu)).reshape(shape)
        points = [self.start, self.end]
        masks = [t <= self.t0, t >= self.t1]
        if self.hold_points is not None and self.hold_points.shape[0]:
            idx = np.searchsorted(self.holds[:, 0], t, side="right") - 1
            inside = (idx >= 0) & (t <= self.holds[np.maximum(idx, 0), 1])
            points.append(self.hold_points[np.maximum(idx, 0)][inside])
            masks.append(inside)
        if self.spline is None:
            points, masks = [self.start], [np.ones(t.shape, dtype=bool)]
        for p, mask in zip(points, masks, strict=True):
            out[mask] = p if nu == 0 else 0.0
        return out


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A densely sampled trajectory of the four bases and the end-effector (N samples)."""

    t: np.ndarray  # (N,) sample times [s], last one exactly T
    bases: np.ndarray  # (N, 4, 3) base poses x [m], y [m], θ [rad]
    ee: np.ndarray  # (N, 3) end-effector position [m]
    base_vel: np.ndarray  # (N, 4, 2) base velocities [m/s]
    base_acc: np.ndarray  # (N, 4, 2) base accelerations [m/s²]
    ee_vel: np.ndarray  # (N, 3) end-effector velocity [m/s]
    ee_acc: np.ndarray  # (N, 3) end-effector acceleration [m/s²]
    wheel: np.ndarray  # (N, 4, 2) left, right wheel angular speeds [rad/s]


def waypoint_times(n_waypoints: int, dt: float) -> np.ndarray:
    """Times ``t_k = k dt`` [s] of ``n_waypoints`` waypoints, shape (n_waypoints,)."""
    if n_waypoints < 0:
        raise ValueError(f"n_waypoints = {n_waypoints!r}: expected >= 0")
    if not dt > 0.0:
        raise ValueError(f"dt = {dt!r}: expected > 0")
    return np.arange(n_waypoints, dtype=float) * dt


def _check_path(t: np.ndarray, points: np.ndarray, dim: int | None = None) -> tuple[
        np.ndarray, np.ndarray]:
    """Validated ``t`` (Q,) strictly increasing and ``points`` (Q, d) as float arrays."""
    t = np.asarray(t, dtype=float)
    points = np.asarray(points, dtype=float)
    if t.ndim != 1 or t.shape[0] < 1:
        raise ValueError(f"t: expected shape (Q,) with Q >= 1, got {t.shape}")
    if points.ndim != 2 or points.shape[0] != t.shape[0]:
        raise ValueError(f"points: expected shape ({t.shape[0]}, d), got {points.shape}")
    if dim is not None and points.shape[1] != dim:
        raise ValueError(f"points: expected shape ({t.shape[0]}, {dim}), got {points.shape}")
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("t: expected strictly increasing times")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(points))):
        raise ValueError("t, points: expected finite numbers")
    return t, points


def _hold_piece(ta: float, tb: float, p: np.ndarray) -> BSpline:
    """Constant quintic piece ``p`` (d,) on ``[ta, tb]``."""
    knots = np.r_[np.full(DEGREE + 1, ta), np.full(DEGREE + 1, tb)]
    return BSpline(knots, np.repeat(p[None, :], DEGREE + 1, axis=0), DEGREE)


def _rest_to_rest_piece(t: np.ndarray, points: np.ndarray) -> BSpline:
    """Quintic interpolating piece through ``points`` (Q, d), Q >= 2, ``v = a = 0`` at both ends.

    For Q = 2 it is the polynomial ``p0 + (p1 − p0)(10s³ − 15s⁴ + 6s⁵)``, whose Bernstein
    coefficients are ``p0, p0, p0, p1, p1, p1``.
    """
    if t.shape[0] == 2:
        knots = np.r_[np.full(DEGREE + 1, t[0]), np.full(DEGREE + 1, t[1])]
        coef = np.repeat(points, 3, axis=0)
        return BSpline(knots, coef, DEGREE)
    zero = np.zeros(points.shape[1:])
    rest = [(1, zero), (2, zero)]  # v = a = 0
    return make_interp_spline(t, points, k=DEGREE, bc_type=(rest, rest), axis=0)


def _concat(pieces: list[BSpline]) -> BSpline:
    """One BSpline from clamped pieces on consecutive intervals (knot multiplicity 6 joins)."""
    knots = [pieces[0].t]
    for piece in pieces[1:]:
        knots.append(piece.t[DEGREE + 1:])
    coef = np.concatenate([piece.c for piece in pieces], axis=0)
    return BSpline(np.concatenate(knots), coef, DEGREE, extrapolate=False)


def fit_path(t: np.ndarray, xy: np.ndarray) -> PathSpline:
    """One C⁴ quintic spline through all waypoints, ``v = a = 0`` at both ends.

    ``t`` (Q,) strictly increasing [s], ``xy`` (Q, d) [m]. Q = 1 gives a constant, Q = 2 the
    quintic rest-to-rest polynomial. Repeated waypoints make this spline ring: use
    :func:`fit_base_path` / :func:`fit_ee_path` for planner paths.
    """
    t, xy = _check_path(t, xy)
    if t.shape[0] == 1:
        return PathSpline(float(t[0]), float(t[0]), None, xy[0].copy(), xy[0].copy())
    spline = _rest_to_rest_piece(t, xy)
    return PathSpline(float(t[0]), float(t[-1]), spline, xy[0].copy(), xy[-1].copy())


def split_at_rests(points: np.ndarray, tol: float = REST_TOL) -> list[tuple[int, int, bool]]:
    """Split waypoints (Q, d) into alternating pieces ``(a, b, moving)`` of indices ``a < b``.

    A piece with ``moving = False`` is a run of identical consecutive points (max-norm of the
    step <= ``tol`` [m]); a moving piece has every step above ``tol``. Consecutive pieces share
    their end index. Q = 1 gives an empty list.
    """
    flat = np.asarray(points, dtype=float)
    flat = flat.reshape(flat.shape[0], -1)
    moving = np.max(np.abs(np.diff(flat, axis=0)), axis=1, initial=0.0) > tol
    pieces: list[tuple[int, int, bool]] = []
    a = 0
    for k in range(1, moving.shape[0] + 1):
        if k == moving.shape[0] or moving[k] != moving[a]:
            pieces.append((a, k, bool(moving[a])))
            a = k
    return pieces


def fit_rest_path(t: np.ndarray, points: np.ndarray, tol: float = REST_TOL) -> PathSpline:
    """Rest-to-rest quintic path through ``points`` (Q, d) at times ``t`` (Q,) [s].

    Runs of identical consecutive points (see :func:`split_at_rests`) are held exactly; each
    moving stretch between them is an independent C⁴ quintic spline with ``v = a = 0`` at its
    ends. The whole path passes through every waypoint and is C².
    """
    t, points = _check_path(t, points)
    parts = split_at_rests(points, tol)
    if not parts:
        return PathSpline(float(t[0]), float(t[0]), None, points[0].copy(), points[0].copy())
    pieces, holds, hold_points = [], [], []
    for a, b, moving in parts:
        if moving:
            pieces.append(_rest_to_rest_piece(t[a:b + 1], points[a:b + 1]))
        else:
            pieces.append(_hold_piece(float(t[a]), float(t[b]), points[a]))
            holds.append((t[a], t[b]))
            hold_points.append(points[a])
    return PathSpline(float(t[0]), float(t[-1]), _concat(pieces), points[0].copy(),
                      points[-1].copy(), np.array(holds).reshape(-1, 2),
                      np.array(hold_points).reshape(-1, points.shape[1]))


def fit_base_path(t: np.ndarray, xy: np.ndarray, tol: float = REST_TOL) -> PathSpline:
    """Path of one base: ``t`` (Q,) [s], ``xy`` (Q, 2) [m]; see :func:`fit_rest_path`.

    A base that has arrived (trailing identical waypoints) stays exactly at its goal; leading and
    interior runs of identical waypoints are held as well.
    """
    t, xy = _check_path(t, xy, dim=2)
    return fit_rest_path(t, xy, tol)


def fit_ee_path(t: np.ndarray, P: np.ndarray, tol: float = REST_TOL) -> PathSpline:
    """Path of the end-effector: ``t`` (Q,) [s], ``P`` (Q, 3) [m]; see :func:`fit_rest_path`."""
    t, P = _check_path(t, P, dim=3)
    return fit_rest_path(t, P, tol)


def headings(vel_xy: np.ndarray, theta0: float, eps: float = 1e-6) -> np.ndarray:
    """Headings (N,) [rad] along the direction of travel of velocities ``vel_xy`` (N, 2) [m/s].

    Where the speed is below ``eps`` [m/s] the previous heading is kept (``theta0`` before the
    first motion). The result is unwrapped (no 2π jumps) starting from ``theta0``; a base that
    stops and leaves in another direction turns on the spot, which shows as a jump.
    """
    vel_xy = np.asarray(vel_xy, dtype=float)
    if vel_xy.ndim != 2 or vel_xy.shape[1] != 2:
        raise ValueError(f"vel_xy: expected shape (N, 2), got {vel_xy.shape}")
    n = vel_xy.shape[0]
    raw = np.arctan2(vel_xy[:, 1], vel_xy[:, 0])
    moving = np.hypot(vel_xy[:, 0], vel_xy[:, 1]) >= eps
    seq = np.r_[float(theta0), raw]
    valid = np.r_[True, moving]
    last = np.maximum.accumulate(np.where(valid, np.arange(n + 1), 0))
    return np.unwrap(seq[last])[1:]


def move_headings(d: np.ndarray, prev: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Headings ``(...)`` [rad] of straight moves ``d (..., 2)`` [m]: the direction of travel,
    ``prev`` for a base that moves no more than ``eps`` [m] (docs/model.md, *Headings*)."""
    d = np.asarray(d, dtype=float)
    return np.where(np.linalg.norm(d, axis=-1) > eps, np.arctan2(d[..., 1], d[..., 0]), prev)


def track_width(robot_config: RobotConfig) -> float:
    """Distance [m] between the left and right driven-wheel contacts (``wheel_contacts[1, 2]``)."""
    c = robot_config.contacts
    return float(np.linalg.norm(c[1] - c[2]))


def wheel_speeds(t: np.ndarray, xy: np.ndarray, vel: np.ndarray, acc: np.ndarray,
                 theta: np.ndarray, track: float = DEFAULT_TRACK,
                 wheel_radius: float = WHEEL_RADIUS, eps: float = 1e-6) -> np.ndarray:
    """Left and right wheel angular speeds (N, 2) [rad/s] of a differential-drive base.

    ``t`` (N,) [s] and ``xy`` (N, 2) [m] only fix N (shape check); ``vel`` (N, 2) [m/s],
    ``acc`` (N, 2) [m/s²], ``theta`` (N,) [rad]. Forward speed ``v = ẋ cosθ + ẏ sinθ``; turn
    rate ``ω = (ẋ ÿ − ẏ ẍ) / (ẋ² + ẏ²)`` (the exact θ̇ of the direction of travel) where the
    speed is at least ``eps`` [m/s], 0 otherwise (turns on the spot at rest are not included).
    ``ω_l = (v − ω track/2) / r``, ``ω_r = (v + ω track/2) / r``.
    """
    n = np.asarray(t).shape[0]
    vel = np.asarray(vel, dtype=float)
    acc = np.asarray(acc, dtype=float)
    theta = np.asarray(theta, dtype=float)
    for name, arr, shape in (("xy", np.asarray(xy), (n, 2)), ("vel", vel, (n, 2)),
                             ("acc", acc, (n, 2)), ("theta", theta, (n,))):
        if arr.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not (track > 0.0 and wheel_radius > 0.0):
        raise ValueError(f"track = {track!r}, wheel_radius = {wheel_radius!r}: expected > 0")
    v = vel[:, 0] * np.cos(theta) + vel[:, 1] * np.sin(theta)
    speed2 = vel[:, 0] ** 2 + vel[:, 1] ** 2
    moving = speed2 >= eps**2
    cross = vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]
    omega = np.where(moving, cross / np.where(moving, speed2, 1.0), 0.0)
    return drive_wheel_speeds(v, omega, track, wheel_radius)


def drive_wheel_speeds(v: np.ndarray, omega: np.ndarray, track: float = DEFAULT_TRACK,
                       wheel_radius: float = WHEEL_RADIUS) -> np.ndarray:
    """Left and right wheel angular speeds ``(..., 2)`` [rad/s] of a differential-drive base
    moving forward at ``v (...)`` [m/s] and turning at ``omega (...)`` [rad/s]:
    ``ω_l = (v − ω track/2) / r``, ``ω_r = (v + ω track/2) / r``, track and ``r`` in metres."""
    half = 0.5 * track * np.asarray(omega, dtype=float)
    v = np.asarray(v, dtype=float)
    return np.stack([v - half, v + half], axis=-1) / wheel_radius


def sample_times(t0: float, t1: float, dt_sample: float) -> np.ndarray:
    """Times ``t0, t0 + dt_sample, …`` below ``t1``, then ``t1`` exactly; shape (N,) [s]."""
    if not dt_sample > 0.0:
        raise ValueError(f"dt_sample = {dt_sample!r}: expected > 0")
    n = max(int(np.ceil((t1 - t0) / dt_sample - 1e-9)), 0)
    return np.r_[t0 + np.arange(n) * dt_sample, t1]


def sample_trajectory(t_way: np.ndarray, bases_xy: np.ndarray, ee: np.ndarray,
                      theta0: np.ndarray, dt_sample: float, track: float = DEFAULT_TRACK,
                      wheel_radius: float = WHEEL_RADIUS) -> Trajectory:
    """Fit the four base paths and the end-effector path and sample them densely.

    ``t_way`` (Q,) [s], ``bases_xy`` (Q, 4, 2) [m], ``ee`` (Q, 3) [m], ``theta0`` (4,) initial
    headings [rad], ``dt_sample`` [s]. Samples at ``t_way[0], t_way[0] + dt_sample, …, T``
    (``T = t_way[-1]`` included exactly).

    The headings here are the splines' direction of travel (:func:`headings`), the model before
    the trailer one: the planner's poses and the plan's trajectory come from
    :mod:`planners.timing` (:func:`planners.timing.path_poses`, docs/planner.md "Search poses");
    this untimed sampling is kept for the splines' own tests.
    """
    t_way = np.asarray(t_way, dtype=float)
    bases_xy = np.asarray(bases_xy, dtype=float)
    theta0 = np.asarray(theta0, dtype=float)
    q = t_way.shape[0]
    if bases_xy.ndim != 3 or bases_xy.shape[0] != q or bases_xy.shape[2] != 2:
        raise ValueError(f"bases_xy: expected shape ({q}, n_bases, 2), got {bases_xy.shape}")
    n_bases = bases_xy.shape[1]
    if theta0.shape != (n_bases,):
        raise ValueError(f"theta0: expected shape ({n_bases},), got {theta0.shape}")
    t = sample_times(float(t_way[0]), float(t_way[-1]), dt_sample)
    ee_spline = fit_ee_path(t_way, ee)
    shape = (t.shape[0], n_bases)
    bases = np.empty(shape + (3,))
    vel = np.empty(shape + (2,))
    acc = np.empty(shape + (2,))
    wheel = np.empty(shape + (2,))
    for j in range(n_bases):
        spline = fit_base_path(t_way, bases_xy[:, j])
        bases[:, j, :2] = spline(t)
        vel[:, j] = spline(t, 1)
        acc[:, j] = spline(t, 2)
        bases[:, j, 2] = headings(vel[:, j], float(theta0[j]))
        wheel[:, j] = wheel_speeds(t, bases[:, j, :2], vel[:, j], acc[:, j], bases[:, j, 2],
                                   track, wheel_radius)
    return Trajectory(t=t, bases=bases, ee=ee_spline(t), base_vel=vel, base_acc=acc,
                      ee_vel=ee_spline(t, 1), ee_acc=ee_spline(t, 2), wheel=wheel)


def insert_midpoints(t: np.ndarray, points: np.ndarray,
                     segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Insert the midpoint of each listed segment of the waypoint polyline and re-time.

    ``t`` (Q,) [s] uniformly spaced by ``ΔT = t[1] − t[0]``, ``points`` (Q, ...) [m],
    ``segments`` indices in ``[0, Q − 2]`` (segment ``s`` joins points ``s`` and ``s + 1``;
    duplicates count once). Returns ``t_new = t[0] + arange(Q_new) ΔT`` and ``points_new``
    (Q_new, ...), so every segment keeps the duration ``ΔT``.
    """
    t = np.asarray(t, dtype=float)
    points = np.asarray(points, dtype=float)
    q = t.shape[0]
    if points.shape[:1] != (q,):
        raise ValueError(f"points: expected shape ({q}, ...), got {points.shape}")
    segs = np.unique(np.asarray(segments, dtype=int).ravel())
    if segs.size and (segs[0] < 0 or segs[-1] > q - 2):
        raise ValueError(f"segments: expected indices in [0, {q - 2}], got {segs.tolist()}")
    if q < 2:
        return t.copy(), points.copy()
    mids = 0.5 * (points[segs] + points[segs + 1])
    points_new = np.insert(points, segs + 1, mids, axis=0)
    dt = t[1] - t[0]
    return t[0] + np.arange(points_new.shape[0]) * dt, points_new
