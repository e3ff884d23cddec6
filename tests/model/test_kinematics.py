"""Cable geometry and the kinematic index against first principles."""

from __future__ import annotations

import numpy as np
from conftest import random_states, square_bases

from mcdpr_gym.model.geometry import cable_vectors, exit_points, lengths_and_units
from mcdpr_gym.model.kinematics import gamma_k, jacobian, sym3_eigvals


def _lengths(bases, P, robot):
    a = exit_points(bases, robot.heights)
    return lengths_and_units(cable_vectors(a, P, robot.anchors))


def test_cable_vector_is_exit_minus_anchor(robot):
    bases = square_bases()
    P = np.array([5.1, 3.9, 0.8])
    a = exit_points(bases, robot.heights)
    l = cable_vectors(a, P, robot.anchors)
    for j in range(4):
        for i in range(2):
            k = 2 * j + i
            A = np.array([*bases[j, :2], robot.exit_heights[i]])
            assert np.allclose(l[k], A - (P + robot.anchors[k]))


def test_heading_does_not_move_exit_points(robot):
    b1, b2 = square_bases(heading=0.0), square_bases(heading=1.3)
    assert np.array_equal(exit_points(b1, robot.heights), exit_points(b2, robot.heights))


def test_jacobian_matches_finite_differences_of_lengths(robot):
    rng = np.random.default_rng(1)
    bases, P = random_states(rng, 50)
    _, u = _lengths(bases, P, robot)
    J = jacobian(u)
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        lp, _ = _lengths(bases, P + e, robot)
        lm, _ = _lengths(bases, P - e, robot)
        fd = (lp - lm) / (2 * h)
        assert np.allclose(fd, -J[..., k], atol=1e-7)  # d‖l‖/dP = −J (documented sign)


def test_closed_form_eigenvalues_match_numpy(robot):
    rng = np.random.default_rng(2)
    bases, P = random_states(rng, 500)
    _, u = _lengths(bases, P, robot)
    JtJ = np.einsum("nki,nkj->nij", u, u)
    assert np.allclose(sym3_eigvals(JtJ), np.linalg.eigvalsh(JtJ), atol=1e-10)
    A = rng.normal(size=(200, 3, 3))
    A = A + np.swapaxes(A, 1, 2)
    assert np.allclose(sym3_eigvals(A), np.linalg.eigvalsh(A), atol=1e-9)


def test_jtj_structure_and_gamma_k_range(robot):
    rng = np.random.default_rng(3)
    bases, P = random_states(rng, 300)
    _, u = _lengths(bases, P, robot)
    JtJ = np.einsum("nki,nkj->nij", u, u)
    assert np.allclose(JtJ, np.swapaxes(JtJ, 1, 2))
    assert np.allclose(np.trace(JtJ, axis1=1, axis2=2), 8.0)  # Σ‖u‖² = 8 unit vectors
    lam = np.linalg.eigvalsh(JtJ)
    assert np.all(lam > 0)
    g = gamma_k(jacobian(u))
    assert np.all((g > 0) & (g <= 1))
    assert np.allclose(g, np.sqrt(lam[:, 0] / lam[:, 2]))


def test_gamma_k_is_one_for_isotropic_and_zero_for_planar():
    # three orthogonal pairs of unit vectors + two more along x and −x → not isotropic
    iso = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0],
                    [0, 0, 1], [0, 0, -1], [0, 0, 1], [0, 0, -1]], dtype=float)
    iso[6:] = 0.0  # two zero rows leave JᵀJ = 2 I
    assert np.isclose(gamma_k(iso), 1.0)
    planar = np.array([[np.cos(a), np.sin(a), 0] for a in np.linspace(0, 6, 8)])
    assert gamma_k(planar) < 1e-6


def test_performance_refuses_non_finite_and_misshapen_input(robot):
    import pytest

    from mcdpr_gym.model.indices import performance

    bases, P = square_bases(), np.array([0.0, 0.0, 0.8])
    assert np.isfinite(performance(bases, P, robot)[2])
    for bad, field in (([np.nan, 0.0, 0.8], "P"), ([0.0, 0.8], "P"), (None, "P")):
        with pytest.raises(ValueError, match=rf"^{field}: expected"):
            performance(bases, bad, robot)
    broken = bases.copy()
    broken[2, 1] = np.inf
    for bad in (broken, bases[:3]):
        with pytest.raises(ValueError, match=r"^bases: expected"):
            performance(bad, P, robot)
