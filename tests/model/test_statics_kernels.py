"""The compiled tension distribution (:mod:`mcdpr_gym.model.statics_kernels`) against its NumPy
reference (:mod:`mcdpr_gym.model.statics`) on 2·10⁴ random states (plausible ones, and wider ones
where the closed form clamps, fails and falls back to the capacity test) and on states placed at
the eq. 7 boundary (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_states
from hypothesis import given, settings
from hypothesis import strategies as st

from mcdpr_gym.config import get_preset
from mcdpr_gym.model import statics
from mcdpr_gym.model import statics_kernels as SK
from mcdpr_gym.model.indices import cable_state

ROBOT = get_preset("paper").robot
F = np.ascontiguousarray(-ROBOT.ee_weight)
T_MIN, T_MAX = float(ROBOT.t_min), float(ROBOT.t_max)
N = 10_000
TOL = 1e-9  # [N]


def _wide_states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """States with the end-effector anywhere from the floor to above the upper exit points and
    off the centre: many need clamping, many tip."""
    B, P = random_states(rng, n)
    P = P + np.column_stack([rng.uniform(-0.8, 0.8, (n, 2)), rng.uniform(-0.35, 0.6, n)])
    return B, P


@pytest.fixture(scope="module", params=["plausible", "wide"])
def states(request):
    rng = np.random.default_rng(15)
    B, P = random_states(rng, N) if request.param == "plausible" else _wide_states(rng, N)
    cs = cable_state(B, P, ROBOT)
    return (np.ascontiguousarray(cs.u), np.ascontiguousarray(cs.c0), np.ascontiguousarray(cs.C))


def test_solve_3x3_and_its_determinant():
    rng = np.random.default_rng(0)
    for _ in range(200):
        A, b = rng.normal(size=(3, 3)), rng.normal(size=3)
        det, *x = SK.solve_3x3(*A.ravel(), *b)
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-9, atol=1e-12)
        assert det == pytest.approx(np.linalg.det(A), rel=1e-9, abs=1e-14)
    A = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]])  # rank 2
    assert SK.solve_3x3(*A.ravel(), 1.0, 1.0, 1.0)[0] == 0.0


def test_closed_form_tensions_equal_the_reference(states):
    u, _, _ = states
    rng = np.random.default_rng(1)
    for t_ref in (np.full((N, 8), 0.5 * (T_MIN + T_MAX)), rng.uniform(T_MIN, T_MAX, (N, 8))):
        t, ok = SK.closed_form_tensions_batch(u, F, t_ref, T_MIN, T_MAX)
        t_np, ok_np = statics.closed_form_tensions(u, ROBOT, t_ref)
        np.testing.assert_array_equal(ok, ok_np)
        np.testing.assert_allclose(t, t_np, rtol=1e-9, atol=TOL)
        assert 0 < ok.sum() < N or ok.all()


def test_ftp_centres_equal_the_reference(states):
    _, c0, C = states
    np.testing.assert_allclose(SK.ftp_centres_batch(c0, C, T_MIN, T_MAX),
                               statics.ftp_centres(c0, C, ROBOT), rtol=0, atol=TOL)


@pytest.mark.parametrize("min_margin", [0.0, 5.0])
def test_closed_form_upright_equals_the_reference(states, min_margin):
    u, c0, C = states
    t, ok = SK.closed_form_upright_batch(u, c0, C, F, T_MIN, T_MAX, min_margin)
    t_np, ok_np = statics.closed_form_upright(u, c0, C, ROBOT, min_margin)
    np.testing.assert_array_equal(ok, ok_np)
    np.testing.assert_allclose(t, t_np, rtol=1e-9, atol=TOL)


def test_batched_tensions_equal_the_reference_on_every_branch(states):
    u, c0, C = states
    t, ok = SK.batched_tensions(u, c0, C, ROBOT)
    t_np, ok_np = statics.batched_tensions(u, c0, C, ROBOT)
    np.testing.assert_array_equal(ok, ok_np)
    np.testing.assert_allclose(t, t_np, rtol=1e-9, atol=TOL)
    assert np.all((t >= T_MIN) & (t <= T_MAX))
    _, by_closed_form = statics.closed_form_upright(u, c0, C, ROBOT)
    # both branches are exercised: the closed form, and the capacity test where it fails
    assert by_closed_form.any() and (~by_closed_form & ok).any()


def test_feasible_closed_form_tensions_hold_the_weight_and_keep_the_bases_upright(states):
    u, c0, C = states
    t, ok = SK.closed_form_upright_batch(u, c0, C, F, T_MIN, T_MAX, 0.0)
    W = np.swapaxes(u, -1, -2)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", W[ok], t[ok]), np.broadcast_to(
        F, (int(ok.sum()), 3)), atol=1e-6)
    moments = c0 + np.sum(C * t.reshape(-1, 4, 1, 2), axis=-1)
    assert np.all(moments[ok] < 0.0)


def test_the_wrapper_takes_any_leading_axes():
    rng = np.random.default_rng(2)
    B, P = random_states(rng, 6)
    cs = cable_state(B.reshape(2, 3, 4, 3), P.reshape(2, 3, 3), ROBOT)
    t, ok = SK.batched_tensions(cs.u, cs.c0, cs.C, ROBOT)
    assert t.shape == (2, 3, 8) and ok.shape == (2, 3)
    t_np, ok_np = statics.batched_tensions(cs.u, cs.c0, cs.C, ROBOT)
    np.testing.assert_allclose(t, t_np, atol=TOL)
    np.testing.assert_array_equal(ok, ok_np)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), side=st.sampled_from([-1.0, 1.0]),
       eps=st.sampled_from([1e-3, 1e-5, 1e-7]))
def test_verdict_at_the_eq7_boundary(seed, side, eps):
    """The end-effector raised to where eq. 7 flips (bisection on the reference's capacity
    margin), then ``eps`` [m] above or below: both paths give the same verdict and tensions."""
    rng = np.random.default_rng(seed)
    B, P = random_states(rng, 1)
    B, P = B[0], P[0]

    def margin(z: float) -> float:
        cs = cable_state(B, np.array([P[0], P[1], z]), ROBOT)
        return float(statics.wrench_capacity_margin(cs.u, cs.c0, cs.C, ROBOT))

    lo, hi = 0.2, 2.5  # the margin changes sign between these heights for the sampled states
    if (margin(lo) > 0.0) == (margin(hi) > 0.0):
        return
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if (margin(mid) > 0.0) == (margin(lo) > 0.0):
            lo = mid
        else:
            hi = mid
    cs = cable_state(B, np.array([P[0], P[1], 0.5 * (lo + hi) + side * eps]), ROBOT)
    t, ok = SK.batched_tensions(cs.u, cs.c0, cs.C, ROBOT)
    t_np, ok_np = statics.batched_tensions(cs.u, cs.c0, cs.C, ROBOT)
    assert bool(ok) == bool(ok_np)
    np.testing.assert_allclose(t, t_np, atol=TOL)


def test_pocs_certificates_are_feasible_tensions_and_never_wrong(states):
    u, c0, C = states
    t, cert = SK.feasible_tensions_pocs_batch(u, c0, C, F, T_MIN, T_MAX)
    W = np.swapaxes(u, -1, -2)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", W[cert], t[cert]),
                               np.broadcast_to(F, (int(cert.sum()), 3)), atol=1e-9)
    assert np.all((t[cert] > T_MIN) & (t[cert] < T_MAX))
    moments = c0 + np.sum(C * t.reshape(-1, 4, 1, 2), axis=-1)
    assert np.all(moments[cert] < 0.0)
    margin = statics.wrench_capacity_margin(u, c0, C, ROBOT)
    assert np.all(margin[cert] > 0.0)
    # it certifies most feasible states the closed form misses (the capacity test is then moot)
    _, by_closed_form = statics.closed_form_upright(u, c0, C, ROBOT)
    missed = ~by_closed_form & (margin > 0.0)
    assert cert[missed].mean() > 0.8
