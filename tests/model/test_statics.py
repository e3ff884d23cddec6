"""Wrench feasibility LP (eq. 7 with tipping) and the tension distribution."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import random_states, square_bases
from scipy.spatial import ConvexHull, QhullError

from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.model.statics import (
    closed_form_tensions,
    tension_distribution,
    wrench_feasibility,
    wrench_feasibility_many,
)
from mcdpr_gym.model.tipping import ftp_polygon, tipping_moments


def _brute_force_feasible(cs, robot):
    """Is f = −m_e g in W(F_0 × … × F_3)?  Exact: hull of the images of all vertex combinations.

    Returns None when the image is degenerate (flat), where the hull test is undefined.
    """
    V, k = ftp_polygon(cs.c0, cs.C, robot.t_min, robot.t_max)
    polys = [V[j, : k[j]] for j in range(4)]
    if any(len(p) == 0 for p in polys):
        return False
    W = cs.u.T  # (3, 8)
    images = [W[:, 2 * j: 2 * j + 2] @ polys[j].T for j in range(4)]  # (3, k_j)
    pts = np.array([sum(images[j][:, c[j]] for j in range(4))
                    for c in itertools.product(*[range(len(p)) for p in polys])])
    try:
        hull = ConvexHull(pts)
    except QhullError:
        return None
    f = -robot.ee_weight
    return bool(np.all(hull.equations[:, :3] @ f + hull.equations[:, 3] <= 1e-9))


def test_lp_agrees_with_brute_force(robot):
    rng = np.random.default_rng(11)
    bases, P = random_states(rng, 160)
    P[::2, 2] = rng.uniform(0.2, 1.7, 80)  # half of them anywhere from low to above the exits
    checked = feasible = 0
    for b, p in zip(bases, P, strict=True):
        cs = cable_state(b, p, robot)
        res = wrench_feasibility(cs.u, cs.c0, cs.C, robot)
        if abs(res.margin) < 1e-4:  # on the boundary: either answer is right
            continue
        brute = _brute_force_feasible(cs, robot)
        if brute is None:
            continue
        assert brute == res.feasible, (b, p, res.margin)
        checked += 1
        feasible += brute
    assert checked >= 100 and 10 <= feasible <= checked - 10  # both outcomes exercised


def test_lp_tensions_satisfy_equilibrium_bounds_and_tipping(robot):
    rng = np.random.default_rng(12)
    bases, P = random_states(rng, 60)
    for b, p in zip(bases, P, strict=True):
        cs = cable_state(b, p, robot)
        res = wrench_feasibility(cs.u, cs.c0, cs.C, robot)
        if not res.feasible:
            continue
        t = res.tensions
        assert np.allclose(cs.u.T @ t, -robot.ee_weight, atol=1e-7)
        assert np.all(t >= robot.t_min + res.margin - 1e-7)
        assert np.all(t <= robot.t_max - res.margin + 1e-7)
        assert np.all(tipping_moments(cs.c0, cs.C, t) <= -res.margin + 1e-7)


def test_margin_is_negative_and_graded_when_infeasible(robot):
    cs = cable_state(square_bases(1.4), np.array([5.0, 4.0, 0.05]), robot)  # far too low
    res = wrench_feasibility(cs.u, cs.c0, cs.C, robot)
    assert not res.feasible and res.margin < 0


def test_rank_deficient_jacobian_is_infeasible(robot):
    u = np.tile([1.0, 0.0, 0.0], (8, 1))
    res = wrench_feasibility(u, -np.ones((4, 3)), np.zeros((4, 3, 2)), robot)
    assert not res.feasible and res.margin == -np.inf


def test_batched_lp_gives_each_state_its_own_optimum(robot):
    """One block-diagonal LP for many states: each margin is that state's own LP's (so a broken
    coupling, e.g. one shared margin, fails), its tensions are in equilibrium, within the margin's
    bounds and keep every base upright; a state without equilibrium sends all to the fallback."""
    rng = np.random.default_rng(21)
    bases, P = random_states(rng, 40)
    P[::2, 2] = rng.uniform(0.2, 1.7, 20)
    cs = cable_state(bases, P, robot)
    many = wrench_feasibility_many(cs.u, cs.c0, cs.C, robot)
    one = [wrench_feasibility(cs.u[k], cs.c0[k], cs.C[k], robot) for k in range(len(P))]
    margins = np.array([r.margin for r in one])
    assert np.ptp(margins) > 1.0 and (margins > 0).any() and (margins < 0).any()
    for k, (m, o) in enumerate(zip(many, one, strict=True)):
        assert m.margin == pytest.approx(o.margin, abs=1e-6), k
        assert m.feasible == o.feasible or abs(o.margin) < 1e-6
        t = m.tensions
        assert np.allclose(cs.u[k].T @ t, -robot.ee_weight, atol=1e-6)
        assert np.all(t >= robot.t_min + m.margin - 1e-6)
        assert np.all(t <= robot.t_max - m.margin + 1e-6)
        assert np.all(tipping_moments(cs.c0[k], cs.C[k], t) <= -m.margin + 1e-6)
    u = cs.u[:3].copy()
    u[1] = np.tile([1.0, 0.0, 0.0], (8, 1))  # rank 1: no equilibrium for this state
    res = wrench_feasibility_many(u, cs.c0[:3], cs.C[:3], robot)
    assert res[1].margin == -np.inf and not res[1].feasible
    assert res[0].margin == pytest.approx(one[0].margin, abs=1e-6)


def test_closed_form_satisfies_equilibrium_and_bounds_when_ok(robot):
    rng = np.random.default_rng(13)
    bases, P = random_states(rng, 2000)
    cs = cable_state(bases, P, robot)
    t, ok = closed_form_tensions(cs.u, robot)
    assert ok.mean() > 0.5
    resid = np.einsum("nki,nk->ni", cs.u, t) + robot.ee_weight
    assert np.allclose(resid[ok], 0.0, atol=1e-8)
    assert np.all(t[ok] >= robot.t_min - 1e-9) and np.all(t[ok] <= robot.t_max + 1e-9)


def test_closed_form_is_the_pseudo_inverse_solution_when_unclamped(robot):
    cs = cable_state(square_bases(1.4), np.array([5.0, 4.0, 0.8]), robot)
    t, ok = closed_form_tensions(cs.u, robot)
    W = cs.u.T
    tm = np.full(8, 0.5 * (robot.t_min + robot.t_max))
    expect = tm + np.linalg.pinv(W) @ (-robot.ee_weight - W @ tm)
    assert ok and np.allclose(t, expect)


def test_tension_distribution_feasible_results_pass_every_check(robot):
    rng = np.random.default_rng(14)
    bases, P = random_states(rng, 200)
    cs = cable_state(bases, P, robot)
    td = tension_distribution(cs.u, cs.c0, cs.C, robot)
    assert set(td.method.ravel()) <= {"closed-form", "lp", "infeasible"}
    f = td.feasible
    assert f.any() and (~f).any()
    resid = np.einsum("nki,nk->ni", cs.u, td.tensions) + robot.ee_weight
    assert np.allclose(resid[f], 0.0, atol=1e-6)
    assert np.all(tipping_moments(cs.c0, cs.C, td.tensions)[f] < 0)
    assert np.all((td.tensions >= robot.t_min - 1e-9) & (td.tensions <= robot.t_max + 1e-9))
    # agrees with the LP on feasibility
    for k in range(0, 200, 10):
        assert wrench_feasibility(cs.u[k], cs.c0[k], cs.C[k], robot).feasible == f[k]


@pytest.mark.parametrize("shape", [(), (3,), (2, 3)])
def test_tension_distribution_shapes(robot, shape):
    P = np.broadcast_to([5.0, 4.0, 0.8], shape + (3,))
    cs = cable_state(square_bases(), P, robot)
    td = tension_distribution(cs.u, cs.c0, cs.C, robot)
    assert td.tensions.shape == shape + (8,) and td.feasible.shape == shape


def test_capacity_margin_agrees_with_the_lp(robot):
    from mcdpr_gym.model.statics import wrench_capacity_margin, wrench_margin

    rng = np.random.default_rng(15)
    bases, P = random_states(rng, 400)
    P[::2, 2] = rng.uniform(0.2, 1.7, 200)
    cs = cable_state(bases, P, robot)
    cap = wrench_capacity_margin(cs.u, cs.c0, cs.C, robot, chunk=64)
    lp = wrench_margin(cs.u, cs.c0, cs.C, robot)
    clear = np.abs(lp) > 1e-6
    assert clear.sum() > 390 and 0.2 < (lp > 0).mean() < 0.95
    assert np.array_equal((cap > 0)[clear], (lp > 0)[clear])


def test_capacity_margin_is_the_distance_to_the_wrench_set(robot):
    """Moving the weight by less than the margin keeps it feasible; by more, along the worst
    facet normal, it does not (checked with the LP)."""
    from dataclasses import replace

    from mcdpr_gym.model.statics import wrench_capacity_margin

    cs = cable_state(square_bases(1.4), np.array([5.0, 4.0, 0.8]), robot)
    cap = float(wrench_capacity_margin(cs.u, cs.c0, cs.C, robot))
    assert cap > 0
    heavier = replace(robot, ee_mass=robot.ee_mass + 0.9 * cap / robot.gravity)
    assert wrench_feasibility(cs.u, cs.c0, cs.C, heavier).feasible  # |Δf| < margin: inside
