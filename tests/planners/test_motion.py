"""One function each for the headings of straight moves and for differential-drive wheel speeds
(``planners.smoothing``), and the planners and the plot that use them."""

from __future__ import annotations

import numpy as np
import pytest

from planners.baselines.direct_transcription import _headings
from planners.plot import wheel_speeds_from_states
from planners.smoothing import (
    WHEEL_RADIUS,
    drive_wheel_speeds,
    headings,
    move_headings,
    wheel_speeds,
)


def test_move_headings_are_the_direction_of_travel_or_the_previous_one():
    d = np.array([[1.0, 0.0], [0.0, -2.0], [0.0, 0.0], [1e-13, 0.0]])
    prev = np.array([0.5, 0.5, 0.5, 0.5])
    np.testing.assert_allclose(move_headings(d, prev), [0.0, -np.pi / 2, 0.5, 0.5])
    assert move_headings(d, prev, eps=1e-14)[3] == 0.0  # moving by the caller's threshold
    batch = move_headings(np.stack([d, -d]), prev)  # leading axes broadcast
    np.testing.assert_allclose(np.exp(1j * batch[1, :2]), np.exp(1j * np.array([np.pi, np.pi / 2])))


def test_direct_transcription_headings_hold_while_a_base_is_still():
    M = np.zeros((4, 4, 2))
    M[1:, 0] = [[1.0, 0.0], [1.0, 0.0], [1.0, 1.0]]  # base 0: +x, still, then +y
    M[:, 1] = [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [-1.0, 0.0]]  # base 1 leaves late
    out = _headings(M, np.array([0.3, 0.4, 0.0, 0.0]))
    np.testing.assert_allclose(out[:, 0], [0.3, 0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(out[:, 1], [0.4, 0.4, 0.4, np.pi])


def test_drive_wheel_speeds_of_straight_travel_and_turns():
    ws = drive_wheel_speeds(np.array([0.5, 0.0, 0.4]), np.array([0.0, 1.0, -1.0]), 0.32, 0.05)
    np.testing.assert_allclose(ws, [[10.0, 10.0], [-3.2, 3.2], [11.2, 4.8]])


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_the_plot_and_the_smoothing_give_the_same_wheel_speeds(direction):
    """A circle of radius 1.5 m at 0.8 rad/s: the smoothing's exact rates and the plot's finite
    differences of sampled poses agree, both by the one differential-drive formula."""
    R, Om, track = 1.5, direction * 0.8, 0.32
    t = np.linspace(0.0, 6.0, 6001)
    phi = Om * t
    xy = R * np.column_stack([np.cos(phi), np.sin(phi)])
    vel = R * Om * np.column_stack([-np.sin(phi), np.cos(phi)])
    acc = -R * Om**2 * np.column_stack([np.cos(phi), np.sin(phi)])
    theta = headings(vel, float(np.arctan2(vel[0, 1], vel[0, 0])))
    exact = wheel_speeds(t, xy, vel, acc, theta, track, WHEEL_RADIUS)
    bases = np.repeat(np.column_stack([xy, theta])[:, None, :], 4, axis=1)
    plotted = wheel_speeds_from_states(t, bases, track, WHEEL_RADIUS)
    np.testing.assert_allclose(plotted[1:-1, 2], exact[1:-1], atol=1e-5)
    outer = 1 if direction > 0 else 0  # counter-clockwise: the right wheel is outside
    np.testing.assert_allclose(exact[:, outer], (R + track / 2) * abs(Om) / WHEEL_RADIUS)
