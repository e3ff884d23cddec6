"""``mcdpr_gym.envs.backends.unicycle``, the kinematic env's base motion, against a numerical
integration of the differential-drive ODE and on the cases with a closed answer."""

from __future__ import annotations

import numpy as np
import pytest

from mcdpr_gym.envs.backends import axle_offset, unicycle


def _integrate(pose: np.ndarray, v: float, w: float, dt: float, d: float,
               n: int = 2000) -> np.ndarray:
    """RK4 of the axle centre ``(ẋ, ẏ, θ̇) = (v cos θ, v sin θ, ω)``; the frame origin is ``d``
    ahead of it along the heading."""
    th = pose[2]
    s = np.array([pose[0] - d * np.cos(th), pose[1] - d * np.sin(th), th])

    def f(q):
        return np.array([v * np.cos(q[2]), v * np.sin(q[2]), w])

    h = dt / n
    for _ in range(n):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array([s[0] + d * np.cos(s[2]), s[1] + d * np.sin(s[2]), s[2]])


def _same_pose(a: np.ndarray, b: np.ndarray, atol: float) -> None:
    np.testing.assert_allclose(a[..., :2], b[..., :2], atol=atol)
    wrapped = np.angle(np.exp(1j * (a[..., 2] - b[..., 2])))
    np.testing.assert_allclose(wrapped, 0.0, atol=atol)


@pytest.mark.parametrize("d", [0.0, 0.08])
def test_matches_the_integrated_ode_for_constant_commands(d):
    rng = np.random.default_rng(0)
    for _ in range(40):
        pose = np.array([*rng.uniform(0, 10, 2), rng.uniform(-np.pi, np.pi)])
        v, w = rng.uniform(-0.6, 0.6), rng.choice([0.0, 1e-12, rng.uniform(-3, 3)])
        dt = rng.uniform(0.01, 1.5)
        out = unicycle(pose, np.float64(v), np.float64(w), dt, d)
        _same_pose(out, _integrate(pose, v, w, dt, d), atol=1e-9)


def test_straight_line_and_turn_on_the_spot():
    pose = np.array([1.0, 2.0, np.pi / 3])
    ahead = unicycle(pose, np.float64(0.5), np.float64(0.0), 2.0, 0.08)
    np.testing.assert_allclose(ahead, [1.0 + 0.5, 2.0 + np.sqrt(3) / 2, np.pi / 3], atol=1e-12)
    # on the spot: the axle stays, the frame origin (d ahead) swings around it
    d = 0.08
    spun = unicycle(pose, np.float64(0.0), np.float64(np.pi / 2), 1.0, d)
    axle = pose[:2] - d * np.array([np.cos(pose[2]), np.sin(pose[2])])
    th = pose[2] + np.pi / 2
    np.testing.assert_allclose(spun, [*(axle + d * np.array([np.cos(th), np.sin(th)])), th],
                               atol=1e-12)


def test_a_circle_closes_after_one_period():
    pose = np.array([4.0, 3.0, 0.2])
    w = 1.3
    back = unicycle(pose, np.float64(0.4), np.float64(w), 2 * np.pi / w, 0.08)
    _same_pose(back, pose, atol=1e-12)
    half = unicycle(pose, np.float64(0.4), np.float64(w), np.pi / w, 0.0)  # diameter 2 v / ω
    assert np.linalg.norm(half[:2] - pose[:2]) == pytest.approx(2 * 0.4 / w, abs=1e-12)


def test_two_half_steps_are_one_step_and_the_heading_is_wrapped():
    rng = np.random.default_rng(1)
    bases = np.concatenate([rng.uniform(0, 10, (5, 4, 2)), rng.uniform(-np.pi, np.pi, (5, 4, 1))],
                           axis=-1)
    speed, turn = rng.uniform(-0.5, 0.5, (5, 4)), rng.uniform(-3, 3, (5, 4))
    turn[0] = 0.0  # straight for one robot
    one = unicycle(bases, speed, turn, 0.8, 0.08)
    two = unicycle(unicycle(bases, speed, turn, 0.4, 0.08), speed, turn, 0.4, 0.08)
    assert one.shape == bases.shape
    _same_pose(one, two, atol=1e-12)
    assert np.all(one[..., 2] > -np.pi - 1e-12) and np.all(one[..., 2] <= np.pi + 1e-12)


def test_a_tiny_turn_rate_is_continuous_with_the_straight_line():
    pose = np.array([1.0, 1.0, 0.7])
    straight = unicycle(pose, np.float64(0.3), np.float64(0.0), 1.0, 0.08)
    for w in (1e-10, 1e-8, 1e-6):
        _same_pose(unicycle(pose, np.float64(0.3), np.float64(w), 1.0, 0.08), straight,
                   atol=2 * w)


def test_axle_offset_of_the_paper_preset(robot):
    # the driven wheels sit at x = −0.08 m in the base frame: the origin is 0.08 m ahead
    assert axle_offset(robot) == pytest.approx(0.08)
