"""The margins of eq. 2–6 and the arena (``mcdpr_gym.model.constraints``) on hand-computed and
densely sampled cases, and the wrench capacity margin (eq. 7) at its boundary, both ways."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import random_states, square_bases

from mcdpr_gym.model.constraints import (
    BASE_PAIRS,
    arena_margin,
    base_obstacle_margin,
    base_separation_margin,
    cable_length_margin,
    cable_obstacle_margin,
    state_margins,
    turning_margin,
    violated,
)
from mcdpr_gym.model.geometry import anchor_points
from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.model.statics import wrench_capacity_margin, wrench_feasibility

# -- eq. 2, 3 and the arena -------------------------------------------------------------------


def test_base_separation_is_the_distance_of_each_pair_less_L_m():
    xy = square_bases(1.0)[:, :2]  # corners 0, 1, 2, 3 counter-clockwise, side 1 m
    expected = {(0, 1): 1.0, (0, 2): np.sqrt(2), (0, 3): 1.0, (1, 2): 1.0, (1, 3): np.sqrt(2),
                (2, 3): 1.0}
    m = base_separation_margin(xy, 0.38)
    assert m.shape == (6,)
    np.testing.assert_allclose(m, [expected[p] - 0.38 for p in BASE_PAIRS], atol=1e-12)
    batch = base_separation_margin(np.stack([xy, 2 * xy]), 0.38)  # leading axes broadcast
    assert batch.shape == (2, 6) and np.allclose(batch[0], m)


def test_base_obstacle_is_the_centre_distance_less_both_radii():
    xy = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0], [1.0, 1.0]])
    obstacles = np.array([[0.0, 0.0, 0.25, 0.4], [3.0, 4.0, 0.5, 0.4]])
    m = base_obstacle_margin(xy, obstacles, 0.2)
    assert m.shape == (4, 2)
    np.testing.assert_allclose(m[:, 0], [0.0, 3.0, 4.0, np.sqrt(2)] - np.float64(0.45))
    np.testing.assert_allclose(m[:, 1], [5.0, 4.0, 3.0, np.hypot(2, 3)] - np.float64(0.7))


def test_arena_margin_is_the_discs_distance_to_the_nearest_wall():
    arena = np.array([0.0, 0.0, 10.0, 8.0])
    xy = np.array([[5.0, 4.0], [0.2, 4.0], [9.5, 7.9], [-1.0, 4.0]])
    np.testing.assert_allclose(arena_margin(xy, arena, 0.2), [3.8, 0.0, -0.1, -1.2], atol=1e-12)


# -- eq. 4 ----------------------------------------------------------------------------------

def _path(*steps: tuple[float, float]) -> np.ndarray:
    """A path (K, 4, 2) on which every base makes the same moves ``steps``."""
    xy = np.cumsum(np.array([(0.0, 0.0), *steps]), axis=0)
    return np.repeat(xy[:, None, :], 4, axis=1) + np.arange(4)[None, :, None] * 2.0


@pytest.mark.parametrize("turn_deg", [0.0, 30.0, 89.0, 90.0, 135.0, 180.0])
def test_turning_margin_is_beta_max_less_the_turning_angle(turn_deg):
    a = np.radians(turn_deg)
    path = _path((0.2, 0.0), (0.2 * np.cos(a), 0.2 * np.sin(a)))
    m = turning_margin(path, np.radians(90.0))
    assert m.shape == (1, 4)
    np.testing.assert_allclose(m, np.radians(90.0 - turn_deg), atol=1e-7)


def test_turning_skips_a_stop_and_checks_the_last_direction_of_travel():
    beta = np.radians(90.0)
    path = _path((0.2, 0.0), (0.0, 0.0), (0.0, 0.0), (-0.2, 0.0))  # stop, then reverse
    m = turning_margin(path, beta)
    np.testing.assert_allclose(m[:2], beta)  # segments at rest: no turn
    np.testing.assert_allclose(m[2], beta - np.pi)  # the reversal is against +x
    late = _path((0.0, 0.0), (0.0, 0.0), (0.0, 0.2))  # still, then the first motion
    np.testing.assert_allclose(turning_margin(late, beta), beta)


# -- eq. 5 and 6 ----------------------------------------------------------------------------

def _point_cylinder(p: np.ndarray, cyl: np.ndarray) -> np.ndarray:
    """Distance of points ``p (..., 3)`` to the solid upright cylinder ``[x, y, r, h]``."""
    radial = np.maximum(np.hypot(p[..., 0] - cyl[0], p[..., 1] - cyl[1]) - cyl[2], 0.0)
    vertical = np.maximum(np.maximum(-p[..., 2], p[..., 2] - cyl[3]), 0.0)
    return np.hypot(radial, vertical)


def test_cable_and_cube_clearance_match_dense_sampling(robot):
    """Each cable row: the minimum over 4001 points of the segment; the cube row: over a dense
    grid on the cube's surface; both less ``L_c``."""
    rng = np.random.default_rng(3)
    bases, P = random_states(rng, 6)
    L_c, s = 0.05, np.linspace(0.0, 1.0, 4001)
    half = 0.5 * robot.ee_size
    g = np.linspace(-half, half, 41)
    cube = np.array([(x, y, z) for x in g for y in g for z in g
                     if max(abs(x), abs(y), abs(z)) == half])
    for b, p in zip(bases, P, strict=True):
        # obstacles placed near the cables' middle and next to the cube
        cs = cable_state(b, p, robot)
        B = anchor_points(p, robot.anchors)
        mid = 0.5 * (B[[0, 5]] + cs.a[[0, 5]])
        obstacles = np.array([[mid[0, 0] + 0.3, mid[0, 1], 0.25, 0.4],
                              [mid[1, 0], mid[1, 1] - 0.35, 0.25, 1.0],
                              [p[0] + 0.4, p[1], 0.2, p[2]]])
        m = cable_obstacle_margin(cs, p, robot, obstacles, L_c)
        assert m.shape == (9, 3)
        pts = B[:, None, :] + s[:, None] * (cs.a - B)[:, None, :]  # (8, S, 3)
        for q, cyl in enumerate(obstacles):
            dense = _point_cylinder(pts, cyl).min(axis=1)
            np.testing.assert_allclose(m[:8, q] + L_c, dense, atol=2e-3)
            assert np.all(m[:8, q] + L_c <= dense + 1e-9)  # exact: never above a sample
            np.testing.assert_allclose(m[8, q] + L_c, _point_cylinder(p + cube, cyl).min(),
                                       atol=2e-3)


def test_cable_length_margin_is_the_nearer_bound():
    length = np.array([0.3, 0.5, 1.0, 2.25, 4.0, 4.5])
    np.testing.assert_allclose(cable_length_margin(length, 0.5, 4.0),
                               [-0.2, 0.0, 0.5, 1.75, 0.0, -0.5])


def test_violated_treats_strict_and_closed_constraints_apart():
    zero = {"base_separation": np.zeros(6), "cable_length": np.zeros(8), "arena": np.zeros(4)}
    assert violated(zero) == {"base_separation": True, "cable_length": False, "arena": False}
    below = {k: v - 1e-12 for k, v in zero.items()}
    assert all(violated(below).values())


def test_state_margins_of_a_feasible_square_formation(robot, preset):
    """The paper's square formation with the cube in the middle: every margin positive."""
    out = state_margins(square_bases(1.4), np.array([5.0, 4.0, 0.8]), robot,
                        preset.constraints, np.array([[8.0, 4.0, 0.25, 0.4]]),
                        np.array([0.0, 0.0, 10.0, 8.0]))
    assert not any(violated(out).values()), {k: float(np.min(v)) for k, v in out.items()}
    np.testing.assert_allclose(out["arena"], 3.3 - 0.2)  # y = 4 − 0.7 from the wall y = 0


@pytest.mark.parametrize("which,bad,name", [
    ("bases", np.zeros((3, 3)), "bases"), ("P", np.zeros(2), "P"),
    ("obstacles", np.zeros((3, 2)), "obstacles"), ("arena", np.zeros(3), "arena")])
def test_state_margins_name_an_argument_of_the_wrong_shape(robot, preset, which, bad, name):
    """Was numpy's broadcast or reshape message naming no argument, or an IndexError (arena)."""
    args = {"bases": square_bases(1.4), "P": np.array([5.0, 4.0, 0.8]),
            "obstacles": np.array([[8.0, 4.0, 0.25, 0.4]]),
            "arena": np.array([0.0, 0.0, 10.0, 8.0]), which: bad}
    with pytest.raises(ValueError, match=rf"^{name}: expected shape"):
        state_margins(args["bases"], args["P"], robot, preset.constraints, args["obstacles"],
                      args["arena"])


# -- eq. 7: the capacity margin is tight both ways -------------------------------------------

def _crossing(g, lo: float, hi: float) -> tuple[float, float]:
    """``lo < hi`` with ``g(lo) > 0 ≥ g(hi)``, as close as bisection gets them."""
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(mid) > 0 else (lo, mid)
    return lo, hi


def _check_boundary(f, lp_feasible, hi: float, eps: float) -> bool:
    """Along a family whose capacity margin ``f`` falls from ``f(0) > 0`` to ``f(hi) ≤ 0``:
    where ``f = +ε`` the LP is feasible, where ``f = −ε`` it is not. A margin that jumps to
    ``-inf`` (a base's feasible tension polygon empties) is checked on both sides of the jump
    instead, ``δ`` away from it: at the jump the polygon is a sliver, whose LP margin (~1e-9 N)
    is within the solver's tolerance. Returns whether the crossing was continuous."""
    a = _crossing(lambda x: f(x) - eps, 0.0, hi)[1]  # f(a) ≤ ε, the first such point
    c = _crossing(lambda x: f(x) + eps, 0.0, hi)[0]  # f(c) > −ε, the last such point
    if 0.0 < f(a) <= eps and -eps <= f(c) < 0.0:
        assert lp_feasible(a), (a, f(a))
        assert not lp_feasible(c), (c, f(c))
        return True
    lo, hi = _crossing(f, 0.0, hi)
    delta = 1e-4
    assert f(lo - delta) > 0 and lp_feasible(lo - delta), (lo, f(lo - delta))
    assert f(hi + delta) < 0 and not lp_feasible(hi + delta), (hi, f(hi + delta))
    return False


@pytest.mark.parametrize("eps", [1e-3, 1e-5])
def test_capacity_margin_of_plus_eps_is_feasible_and_minus_eps_is_not(robot, eps):
    """Two one-parameter families cross the boundary of eq. 7: tighter tipping (every moment
    raised by ``τ`` N·m, as the planner's tip margin does) and a heavier end-effector (the
    tension bounds). At capacity margin ``+ε`` the LP ``wrench_feasibility`` finds tensions,
    at ``−ε`` it finds none."""
    rng = np.random.default_rng(21)
    bases, P = random_states(rng, 40)
    states = tight = 0
    for b, p in zip(bases, P, strict=True):
        cs = cable_state(b, p, robot)
        if wrench_capacity_margin(cs.u, cs.c0, cs.C, robot) <= 0.0 or states >= 5:
            continue
        states += 1

        def tipping(tau, cs=cs):
            return float(wrench_capacity_margin(cs.u, cs.c0 + tau, cs.C, robot))

        def tipping_lp(tau, cs=cs):
            return wrench_feasibility(cs.u, cs.c0 + tau, cs.C, robot).feasible

        tight += _check_boundary(tipping, tipping_lp, 200.0, eps)

        def heavy(dm):
            return replace(robot, ee_mass=robot.ee_mass + dm)

        def weight(dm, cs=cs):
            return float(wrench_capacity_margin(cs.u, cs.c0, cs.C, heavy(dm)))

        def weight_lp(dm, cs=cs):
            return wrench_feasibility(cs.u, cs.c0, cs.C, heavy(dm)).feasible

        if weight(50.0) <= 0.0:  # a heavy enough cube breaks the state
            tight += _check_boundary(weight, weight_lp, 50.0, eps)
    assert states == 5 and tight >= 6, (states, tight)
