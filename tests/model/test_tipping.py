"""Tipping moments (eq. 12–13) and the feasible tension polygon (eq. 14)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_states, square_bases

from mcdpr_gym.model.geometry import base_to_world, exit_points
from mcdpr_gym.model.indices import cable_state, performance
from mcdpr_gym.model.tipping import (
    centres_of_mass,
    contact_points,
    ftp_area,
    ftp_polygon,
    gamma_s,
    tipping_coefficients,
    tipping_moments,
)


def _edge_moment_brute(base, robot, forces):
    """Moment of weight + applied forces about each support edge, from first principles.

    ``forces`` is a list of (application point, force vector) in the world frame.
    """
    c = contact_points(base[None], robot)[0]
    g = centres_of_mass(base[None], robot)[0]
    loads = [(g, np.array([0, 0, -robot.base_mass * robot.gravity]))] + forces
    out = []
    for n in range(3):
        e = c[(n + 1) % 3] - c[n]
        e /= np.linalg.norm(e)
        out.append(sum(e @ np.cross(p - c[n], F) for p, F in loads))
    return np.array(out)


def test_contacts_are_counter_clockwise_and_follow_the_heading(robot):
    base = np.array([[1.0, 2.0, np.pi / 2]])
    c = contact_points(base, robot)[0]
    assert np.allclose(c[0, :2], [1.0, 2.15])  # the caster is in front, along the heading
    area = 0.5 * np.sum(c[:, 0] * np.roll(c[:, 1], -1) - np.roll(c[:, 0], -1) * c[:, 1])
    assert area > 0


def test_coefficients_equal_first_principles_moments(robot):
    rng = np.random.default_rng(4)
    bases, P = random_states(rng, 20)
    for b, p in zip(bases, P, strict=True):
        cs = cable_state(b, p, robot)
        t = rng.uniform(robot.t_min, robot.t_max, 8)
        m = tipping_moments(cs.c0, cs.C, t)
        for j in range(4):
            forces = [(cs.a[2 * j + i], -t[2 * j + i] * cs.u[2 * j + i]) for i in range(2)]
            assert np.allclose(m[j], _edge_moment_brute(b[j], robot, forces), atol=1e-9)


def test_gravity_alone_never_tips_a_base(robot):
    rng = np.random.default_rng(5)
    bases, P = random_states(rng, 200)
    cs = cable_state(bases, P, robot)
    assert np.all(cs.c0 < 0)  # com inside the support triangle: all edge moments negative
    assert np.all(tipping_moments(cs.c0, cs.C, np.zeros((200, 8))) < 0)


def test_large_enough_tension_tips_a_base(robot):
    bases = square_bases(heading=0.0)
    cs = cable_state(bases, np.array([5.0, 4.0, 0.8]), robot)
    t = np.full(8, robot.t_min)
    assert np.all(tipping_moments(cs.c0, cs.C, t) < 0)
    t[3] = 500.0  # a hard pull on base 1's upper cable
    m = tipping_moments(cs.c0, cs.C, t)
    assert np.any(m[1] > 0) and np.all(np.delete(m, 1, axis=0) < 0)


def test_ftp_area_matches_monte_carlo(robot):
    rng = np.random.default_rng(6)
    bases, P = random_states(rng, 30)
    cs = cable_state(bases, P, robot)
    area = ftp_area(cs.c0, cs.C, robot.t_min, robot.t_max)  # (30, 4)
    n = 40000
    samples = rng.uniform(robot.t_min, robot.t_max, size=(n, 2))
    dt2 = (robot.t_max - robot.t_min) ** 2
    for k in range(30):
        for j in range(4):
            m = cs.c0[k, j][None] + samples @ cs.C[k, j].T  # (n, 3)
            frac = np.mean(np.all(m <= 0, axis=1))
            se = np.sqrt(max(frac * (1 - frac), 1e-4) / n)
            assert abs(area[k, j] / dt2 - frac) < 5 * se + 1e-3


def test_ftp_polygon_vertices_are_feasible_and_convex(robot):
    rng = np.random.default_rng(7)
    bases, P = random_states(rng, 100)
    cs = cable_state(bases, P, robot)
    V, k = ftp_polygon(cs.c0, cs.C, robot.t_min, robot.t_max)
    for idx in np.ndindex(k.shape):
        poly = V[idx][: k[idx]]
        if len(poly) == 0:
            continue
        assert np.all(poly >= robot.t_min - 1e-9) and np.all(poly <= robot.t_max + 1e-9)
        m = cs.c0[idx][None] + poly @ cs.C[idx].T
        assert np.all(m <= 1e-7)
        e = np.roll(poly, -1, axis=0) - poly
        cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        assert np.all(cross >= -1e-6)  # counter-clockwise, convex


@pytest.mark.parametrize("cut,expected", [
    ((0.0, 0.0, -1.0), 1.0),  # c0 < 0, no tension dependence: the whole square
    ((0.0, 0.0, 1.0), 0.0),  # always tipping: empty
])
def test_ftp_trivial_cases(cut, expected):
    c0 = np.array([cut[2], -1.0, -1.0])
    C = np.array([[cut[0], cut[1]], [0.0, 0.0], [0.0, 0.0]])
    assert np.isclose(ftp_area(c0, C, 0.0, 1.0), expected)


def test_ftp_half_square_by_diagonal():
    c0 = np.array([-1.0, -1.0, -1.0])  # t1 + t2 − 1 ≤ 0 cuts the unit square in half
    C = np.array([[1.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    assert np.isclose(ftp_area(c0, C, 0.0, 1.0), 0.5)


def test_gamma_s_is_min_over_bases_and_in_range(robot):
    rng = np.random.default_rng(8)
    bases, P = random_states(rng, 200)
    cs = cable_state(bases, P, robot)
    gs = gamma_s(cs.c0, cs.C, robot.t_min, robot.t_max)
    area = ftp_area(cs.c0, cs.C, robot.t_min, robot.t_max)
    assert np.allclose(gs, area.min(axis=1) / (robot.t_max - robot.t_min) ** 2)
    assert np.all((gs >= 0) & (gs <= 1))


def test_batched_grid_equals_one_by_one(robot):
    bases = square_bases(1.6, heading=0.3)
    rng = np.random.default_rng(9)
    P = rng.uniform([4.5, 3.5, 0.4], [5.5, 4.5, 1.3], size=(64, 3))
    gk, gs, g = performance(bases, P, robot)
    for k in range(0, 64, 7):
        one = performance(bases, P[k], robot)
        assert np.allclose([gk[k], gs[k], g[k]], one)
    assert np.allclose(g, gk + gs)


def test_base_to_world_rotates_about_the_column_axis():
    out = base_to_world(np.array([[1.0, 1.0, np.pi / 2]]), np.array([[1.0, 0.0]]))
    assert np.allclose(out, [[[1.0, 2.0]]])
    assert exit_points(np.zeros((4, 3)), np.arange(8.0)).shape == (8, 3)


def test_tipping_coefficient_shapes_broadcast(robot):
    bases = square_bases()
    P = np.zeros((5, 3)) + [5, 4, 0.8]
    cs = cable_state(bases, P, robot)
    c0, C = tipping_coefficients(bases, cs.a, cs.u, robot)
    assert c0.shape == (5, 4, 3) and C.shape == (5, 4, 3, 2)
