"""The motion limits of ``RobotConfig`` on a sampled trajectory, by difference quotients.

A plan file holds samples, not the spline between them. The first difference quotient of a
sampled coordinate over an interval is the mean of its derivative there, and the central second
difference a weighted mean of its second derivative, so neither exceeds a limit unless the
motion between the samples does: what a check of the file can assert without the spline. The
planner's timing refines its grid until the quotients of its samples keep the limits
(:mod:`planners.timing`), and :func:`mcdpr_gym.plan.plan_problems` checks them in a plan file.
"""

from __future__ import annotations

import numpy as np

from mcdpr_gym.config import RobotConfig
from mcdpr_gym.model.geometry import cable_vectors, exit_points


def first_differences(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``Δx/Δt`` per interval, shape ``(N − 1, ...)`` (the mean of ``ẋ`` over it), ``t (N,)``."""
    return np.diff(x, axis=0) / np.diff(t).reshape((-1,) + (1,) * (x.ndim - 1))


def second_differences(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Central second difference quotients, shape ``(N − 2, ...)`` (a weighted mean of ``ẍ``)."""
    v = first_differences(t, x)
    span = (t[2:] - t[:-2]).reshape((-1,) + (1,) * (x.ndim - 1))
    return 2.0 * np.diff(v, axis=0) / span


def cable_lengths(bases: np.ndarray, ee: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """Cable lengths ``(N, 8)`` [m] of base poses ``(N, 4, ≥2)`` and end-effector positions
    ``(N, 3)`` [m] (exit points on the columns' axes, eq. 1)."""
    l = cable_vectors(exit_points(bases, robot.heights), ee, robot.anchors)
    return np.linalg.norm(l, axis=-1)


def difference_rates(t: np.ndarray, bases: np.ndarray, ee: np.ndarray,
                     wheel: np.ndarray | None, robot: RobotConfig
                     ) -> list[tuple[str, np.ndarray, int]]:
    """``(limit, values, order)`` per motion limit of ``robot``: the magnitudes ``(N − order,
    k)`` of the difference quotients that it bounds, over the samples ``t (N,)`` [s], ``bases
    (N, 4, 3)`` [m, rad] (columns and headings), ``ee (N, 3)`` [m] and the wheel speeds ``wheel
    (N, 4, 2)`` [rad/s] (None: not checked). ``order`` 1: per interval; 2: per interior sample."""
    th = np.unwrap(bases[..., 2], axis=0)
    n = len(t)
    out = [
        ("max_base_speed", np.linalg.norm(first_differences(t, bases[..., :2]), axis=-1), 1),
        ("max_turn_rate", np.abs(first_differences(t, th)), 1),
        ("max_ee_speed", np.linalg.norm(first_differences(t, ee), axis=-1)[:, None], 1),
        ("max_cable_speed", np.abs(first_differences(t, cable_lengths(bases, ee, robot))), 1),
        ("max_base_accel", np.linalg.norm(second_differences(t, bases[..., :2]), axis=-1), 2),
        ("max_turn_accel", np.abs(second_differences(t, th)), 2),
        ("max_ee_accel", np.linalg.norm(second_differences(t, ee), axis=-1)[:, None], 2)]
    if wheel is not None:
        w = np.asarray(wheel, dtype=float).reshape(n, -1)
        out += [("max_wheel_speed", np.abs(w), 0),
                ("max_wheel_accel", np.abs(first_differences(t, w)), 1)]
    return out


def difference_violations(t: np.ndarray, bases: np.ndarray, ee: np.ndarray,
                          wheel: np.ndarray | None, robot: RobotConfig, k: float = 1.0
                          ) -> np.ndarray:
    """Samples ``(N,)`` next to a quotient of :func:`difference_rates` above ``k`` × its limit."""
    bad = np.zeros(len(t), dtype=bool)
    for name, values, order in difference_rates(t, bases, ee, wheel, robot):
        over = (values > k * getattr(robot, name)).any(axis=-1)
        for shift in range(order + 1):
            bad[shift: len(t) - order + shift] |= over
    return bad


def difference_excess(t: np.ndarray, bases: np.ndarray, ee: np.ndarray,
                      wheel: np.ndarray | None, robot: RobotConfig, tol: float = 1e-6
                      ) -> dict[str, tuple[float, int]]:
    """Per motion limit that a quotient exceeds by more than ``tol`` (relative): ``(value /
    limit − 1, first sample of the worst quotient)``."""
    out = {}
    for name, values, _ in difference_rates(t, bases, ee, wheel, robot):
        if not values.size:
            continue
        per = values.max(axis=-1) / getattr(robot, name) - 1.0
        worst = int(np.argmax(per))
        if per[worst] > tol:
            out[name] = (float(per[worst]), worst)
    return out
