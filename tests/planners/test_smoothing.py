"""Tests of the post-processing: rest-to-rest quintic splines, headings and wheel speeds."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.smoothing import (
    WHEEL_RADIUS,
    Trajectory,
    fit_base_path,
    fit_ee_path,
    fit_path,
    headings,
    insert_midpoints,
    sample_trajectory,
    split_at_rests,
    track_width,
    waypoint_times,
    wheel_speeds,
)

DT = 0.2


def rrt_like(rng: np.random.Generator, n_moves: int, step: float = 0.2, dim: int = 2,
             start=None) -> np.ndarray:
    """n_moves + 1 points with steps of length ``step`` and turns below 90°."""
    start = np.zeros(dim) if start is None else np.asarray(start, dtype=float)
    pts = [start]
    heading = rng.normal(size=dim)
    heading /= np.linalg.norm(heading)
    for _ in range(n_moves):
        d = heading + rng.normal(scale=0.4, size=dim)
        d /= np.linalg.norm(d)
        if d @ heading <= 0.0:
            d = heading
        heading = d
        pts.append(pts[-1] + step * d)
    return np.array(pts)


def knot_jumps(spline, t: np.ndarray, nu: int, h: float = 1e-7) -> float:
    """Largest jump of derivative ``nu`` across the interior times ``t``."""
    return float(np.abs(spline(t + h, nu) - spline(t - h, nu)).max())


def test_waypoint_times():
    np.testing.assert_allclose(waypoint_times(4, DT), [0.0, 0.2, 0.4, 0.6])
    assert waypoint_times(1, DT).shape == (1,)
    with pytest.raises(ValueError):
        waypoint_times(3, 0.0)


@pytest.mark.parametrize("fit", [fit_path, fit_base_path])
def test_interpolates_with_rest_ends(fit):
    rng = np.random.default_rng(1)
    xy = rrt_like(rng, 9)
    t = waypoint_times(len(xy), DT)
    s = fit(t, xy)
    np.testing.assert_allclose(s(t), xy, atol=1e-9, rtol=0)
    for nu in (1, 2):
        np.testing.assert_allclose(s(t[[0, -1]], nu), 0.0, atol=1e-9)
    assert (s.t0, s.t1) == (t[0], t[-1])
    # C² (indeed C⁴): no jumps of velocity or acceleration at the interior knots.
    assert knot_jumps(s, t[1:-1], 1) < 1e-4
    assert knot_jumps(s, t[1:-1], 2) < 1e-4 * max(1.0, np.abs(s(t, 2)).max())


def test_small_q():
    p0, p1 = np.array([1.0, 2.0]), np.array([2.0, 0.5])
    # Q = 1: constant.
    for fit in (fit_path, fit_base_path):
        s = fit(np.array([0.0]), p0[None])
        tt = np.linspace(-1, 1, 5)
        np.testing.assert_array_equal(s(tt), np.tile(p0, (5, 1)))
        np.testing.assert_array_equal(s(tt, 1), 0.0)
        np.testing.assert_array_equal(s(tt, 2), 0.0)
    # Q = 2: the quintic rest-to-rest polynomial.
    t = waypoint_times(2, DT)
    tt = np.linspace(0, DT, 11)
    u = tt / DT
    expected = p0 + np.outer(10 * u**3 - 15 * u**4 + 6 * u**5, p1 - p0)
    for fit in (fit_path, fit_base_path):
        s = fit(t, np.array([p0, p1]))
        np.testing.assert_allclose(s(tt), expected, atol=1e-12)
        np.testing.assert_allclose(s(t, 1), 0.0, atol=1e-12)
        np.testing.assert_allclose(s(t, 2), 0.0, atol=1e-9)
    # Q = 3.
    xy = np.array([p0, p1, [3.0, 1.0]])
    t = waypoint_times(3, DT)
    for fit in (fit_path, fit_base_path):
        s = fit(t, xy)
        np.testing.assert_allclose(s(t), xy, atol=1e-9)
        np.testing.assert_allclose(s(t[[0, -1]], 1), 0.0, atol=1e-9)
        np.testing.assert_allclose(s(t[[0, -1]], 2), 0.0, atol=1e-9)


def test_clamped_outside_range():
    rng = np.random.default_rng(2)
    xy = rrt_like(rng, 4)
    t = waypoint_times(len(xy), DT)
    s = fit_base_path(t, xy)
    out = np.array([-5.0, -1e-3, t[-1] + 1e-3, 100.0])
    np.testing.assert_allclose(s(out), xy[[0, 0, -1, -1]], atol=1e-12)
    np.testing.assert_array_equal(s(out, 1), 0.0)
    np.testing.assert_array_equal(s(out, 2), 0.0)
    assert s(np.linspace(0, 1, 7)).shape == (7, 2)


def test_arrived_base_stays_and_does_not_ring():
    rng = np.random.default_rng(3)
    moving = rrt_like(rng, 7, start=[2.0, 3.0])
    xy = np.vstack([moving, np.repeat(moving[-1:], 12, axis=0)])
    t = waypoint_times(len(xy), DT)
    s = fit_base_path(t, xy)
    arrive = t[len(moving) - 1]
    after = np.linspace(arrive, t[-1], 200)
    np.testing.assert_array_equal(s(after), np.tile(moving[-1], (200, 1)))
    np.testing.assert_array_equal(s(after, 1), 0.0)
    np.testing.assert_array_equal(s(after, 2), 0.0)
    dense = s(np.linspace(0, t[-1], 4001))
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1).max()
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    overshoot = max(np.max(lo - dense), np.max(dense - hi), 0.0)
    assert overshoot <= 0.05 * seg
    np.testing.assert_allclose(s(t), xy, atol=1e-9)
    # A single spline through the repeated points does ring (why fit_base_path exists).
    plain = fit_path(t, xy)(after)
    assert np.abs(plain - moving[-1]).max() > 1e-4


def test_leading_and_interior_rests():
    rng = np.random.default_rng(4)
    a = rrt_like(rng, 3, start=[1.0, 1.0])
    b = rrt_like(rng, 4, start=a[-1])
    xy = np.vstack([np.repeat(a[:1], 3, axis=0), a[1:], np.repeat(a[-1:], 4, axis=0), b[1:]])
    t = waypoint_times(len(xy), DT)
    assert [m for _, _, m in split_at_rests(xy)] == [False, True, False, True]
    s = fit_base_path(t, xy)
    np.testing.assert_allclose(s(t), xy, atol=1e-9)
    hold0 = np.linspace(0, t[2], 50)
    np.testing.assert_array_equal(s(hold0), np.tile(a[0], (50, 1)))
    i0, i1 = 2 + len(a) - 1, 2 + len(a) - 1 + 4
    hold1 = np.linspace(t[i0], t[i1], 50)
    np.testing.assert_array_equal(s(hold1), np.tile(a[-1], (50, 1)))
    for nu in (1, 2):
        np.testing.assert_allclose(s(t[[0, 2, i0, i1, -1]], nu), 0.0, atol=1e-9)
    # C² across the joints of the pieces and the interior knots.
    assert knot_jumps(s, t[1:-1], 1) < 1e-4
    assert knot_jumps(s, t[1:-1], 2) < 1e-4 * max(1.0, np.abs(s(t, 2)).max())


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), dim=st.sampled_from([2, 3]),
       pattern=st.lists(st.integers(0, 4), min_size=1, max_size=6))
def test_random_paths_with_rests(seed, dim, pattern):
    """Alternating moves and rests: interpolation, exact holds, v = a = 0 at every rest."""
    rng = np.random.default_rng(seed)
    pts = [rng.normal(size=dim)]
    rests = [0]
    for k, n in enumerate(pattern):
        if k % 2 == 0:
            pts.extend(rrt_like(rng, n + 1, dim=dim, start=pts[-1])[1:])
        else:
            pts.extend([pts[-1]] * (n + 1))
        rests.append(len(pts) - 1)
    xy = np.array(pts)
    t = waypoint_times(len(xy), DT)
    s = fit_ee_path(t, xy) if dim == 3 else fit_base_path(t, xy)
    np.testing.assert_allclose(s(t), xy, atol=1e-9)
    for nu in (1, 2):
        np.testing.assert_allclose(s(t[rests], nu), 0.0, atol=1e-8)
    for a, b, moving in split_at_rests(xy):
        if not moving:
            tt = np.linspace(t[a], t[b], 7)
            np.testing.assert_array_equal(s(tt), np.tile(xy[a], (7, 1)))
    assert np.all(np.isfinite(s(np.linspace(-1, t[-1] + 1, 301), 2)))


def test_ee_path():
    rng = np.random.default_rng(5)
    P = np.vstack([rrt_like(rng, 5, step=0.1, dim=3, start=[5, 4, 0.8])])
    P = np.vstack([P, np.repeat(P[-1:], 5, axis=0)])
    t = waypoint_times(len(P), DT)
    s = fit_ee_path(t, P)
    np.testing.assert_allclose(s(t), P, atol=1e-9)
    np.testing.assert_allclose(s(t[[0, 5, -1]], 1), 0.0, atol=1e-9)
    np.testing.assert_allclose(s(t[[0, 5, -1]], 2), 0.0, atol=1e-9)
    np.testing.assert_array_equal(s(np.linspace(t[5], t[-1], 9)), np.tile(P[-1], (9, 1)))
    with pytest.raises(ValueError):
        fit_ee_path(t, P[:, :2])


def test_headings_follow_travel_and_hold():
    vel = np.array([[0, 0], [0, 0], [0, 1.0], [0, 2.0], [0, 0], [-1.0, 0], [0, 0]])
    th = headings(vel, theta0=0.3)
    np.testing.assert_allclose(th, [0.3, 0.3, np.pi / 2, np.pi / 2, np.pi / 2, np.pi, np.pi])
    # Unwrapped: a base driving around a circle three times turns by 6π continuously.
    phi = np.linspace(0, 6 * np.pi, 601)
    th = headings(np.column_stack([-np.sin(phi), np.cos(phi)]), theta0=np.pi / 2)
    np.testing.assert_allclose(th, phi + np.pi / 2, atol=1e-9)
    # Travelling backwards across ±π stays continuous near π.
    th = headings(np.array([[-1.0, 1e-3], [-1.0, -1e-3]]), theta0=3.0)
    assert np.all(np.abs(th - np.pi) < 0.01)


def test_track_width(robot):
    assert track_width(robot) == pytest.approx(0.32)


def test_wheel_speeds_straight_line():
    n = 5
    v = np.linspace(0.1, 1.0, n)
    d = np.array([np.cos(0.7), np.sin(0.7)])
    vel, acc = np.outer(v, d), np.outer(np.full(n, 0.3), d)
    theta = headings(vel, 0.7)
    w = wheel_speeds(np.zeros(n), np.zeros((n, 2)), vel, acc, theta, 0.32, WHEEL_RADIUS)
    np.testing.assert_allclose(w[:, 0], w[:, 1], atol=1e-12)
    np.testing.assert_allclose(w[:, 0], v / WHEEL_RADIUS, atol=1e-12)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_wheel_speeds_circle(direction):
    R, Om, track, r = 1.5, direction * 0.8, 0.32, 0.05
    tt = np.linspace(0, 10, 50)
    phi = Om * tt
    xy = R * np.column_stack([np.cos(phi), np.sin(phi)])
    vel = R * Om * np.column_stack([-np.sin(phi), np.cos(phi)])
    acc = -R * Om**2 * np.column_stack([np.cos(phi), np.sin(phi)])
    theta = headings(vel, float(np.arctan2(vel[0, 1], vel[0, 0])))
    w = wheel_speeds(tt, xy, vel, acc, theta, track, r)
    ratio = (R + track / 2) / (R - track / 2)
    if direction > 0:  # counter-clockwise: the right wheel is outside
        np.testing.assert_allclose(w[:, 1] / w[:, 0], ratio, rtol=1e-9)
    else:
        np.testing.assert_allclose(w[:, 0] / w[:, 1], ratio, rtol=1e-9)
    np.testing.assert_allclose(w.mean(axis=1), R * abs(Om) / r, rtol=1e-9)


def test_wheel_speeds_zero_at_rest():
    w = wheel_speeds(np.zeros(2), np.zeros((2, 2)), np.zeros((2, 2)), np.ones((2, 2)),
                     np.zeros(2), 0.32, WHEEL_RADIUS)
    np.testing.assert_array_equal(w, 0.0)


def plan(rng: np.random.Generator, q_moves=(6, 4, 8, 3)):
    q = max(q_moves) + 1
    starts = np.array([[1, 1], [2.4, 1], [2.4, 2.4], [1, 2.4]], dtype=float)
    bases = np.empty((q, 4, 2))
    for j, n in enumerate(q_moves):
        path = rrt_like(rng, n, start=starts[j])
        bases[:, j] = np.vstack([path, np.repeat(path[-1:], q - n - 1, axis=0)])
    ee = rrt_like(rng, q - 1, step=0.05, dim=3, start=[1.7, 1.7, 0.8])
    return waypoint_times(q, DT), bases, ee


def test_sample_trajectory():
    rng = np.random.default_rng(6)
    t_way, bases, ee = plan(rng)
    theta0 = np.array([0.1, 0.2, 0.3, 0.4])
    traj = sample_trajectory(t_way, bases, ee, theta0, dt_sample=0.03)
    assert isinstance(traj, Trajectory)
    n = len(traj.t)
    assert traj.t[0] == 0.0 and traj.t[-1] == t_way[-1]
    assert np.all(np.diff(traj.t) > 0) and np.all(np.diff(traj.t) <= 0.03 + 1e-12)
    assert traj.bases.shape == (n, 4, 3) and traj.ee.shape == (n, 3)
    assert traj.base_vel.shape == (n, 4, 2) and traj.base_acc.shape == (n, 4, 2)
    assert traj.ee_vel.shape == (n, 3) and traj.ee_acc.shape == (n, 3)
    assert traj.wheel.shape == (n, 4, 2)
    np.testing.assert_allclose(traj.bases[0, :, :2], bases[0], atol=1e-12)
    np.testing.assert_allclose(traj.bases[-1, :, :2], bases[-1], atol=1e-12)
    np.testing.assert_allclose(traj.bases[0, :, 2], theta0)
    np.testing.assert_allclose(traj.ee[[0, -1]], ee[[0, -1]], atol=1e-12)
    np.testing.assert_allclose(traj.base_vel[[0, -1]], 0.0, atol=1e-9)
    np.testing.assert_allclose(traj.ee_acc[[0, -1]], 0.0, atol=1e-9)
    # Base 3 arrives after 3 segments: it stays and its wheels stop.
    still = traj.t >= t_way[3]
    np.testing.assert_array_equal(traj.bases[still, 3, :2], np.tile(bases[-1, 3], (still.sum(), 1)))
    np.testing.assert_array_equal(traj.wheel[still, 3], 0.0)
    assert np.all(np.isfinite(traj.wheel))
    # Sampling on the waypoint times reproduces the waypoints.
    traj = sample_trajectory(t_way, bases, ee, theta0, dt_sample=DT)
    np.testing.assert_allclose(traj.t, t_way, atol=1e-12)
    np.testing.assert_allclose(traj.bases[:, :, :2], bases, atol=1e-9)
    np.testing.assert_allclose(traj.ee, ee, atol=1e-9)


def test_sample_trajectory_single_waypoint():
    traj = sample_trajectory(np.array([0.0]), np.ones((1, 4, 2)), np.ones((1, 3)),
                             np.zeros(4), dt_sample=0.05)
    assert traj.t.tolist() == [0.0]
    assert traj.bases.shape == (1, 4, 3) and traj.wheel.shape == (1, 4, 2)


def test_insert_midpoints():
    rng = np.random.default_rng(7)
    t, bases, _ = plan(rng)
    q = len(t)
    t_new, b_new = insert_midpoints(t, bases, np.array([4, 0, 4]))
    assert b_new.shape == (q + 2, 4, 2)
    np.testing.assert_allclose(np.diff(t_new), DT, atol=1e-12)
    assert t_new[0] == t[0]
    np.testing.assert_array_equal(b_new[[0, 2, 3, 4, 5, 7]], bases[[0, 1, 2, 3, 4, 5]])
    np.testing.assert_array_equal(b_new[8:], bases[6:])
    np.testing.assert_allclose(b_new[1], 0.5 * (bases[0] + bases[1]))
    np.testing.assert_allclose(b_new[6], 0.5 * (bases[4] + bases[5]))
    t_same, b_same = insert_midpoints(t, bases, np.array([], dtype=int))
    np.testing.assert_array_equal(b_same, bases)
    np.testing.assert_array_equal(t_same, t)
    with pytest.raises(ValueError):
        insert_midpoints(t, bases, np.array([q - 1]))
    # The refined polyline is still a valid rest-to-rest plan.
    s = fit_base_path(t_new, b_new[:, 0])
    np.testing.assert_allclose(s(t_new), b_new[:, 0], atol=1e-9)
