"""The compiled kernels (:mod:`mcdpr_gym.model.kernels`) against the NumPy reference.

Every kernel is compared with the NumPy function it mirrors on 10⁴ random states and on states
placed on a constraint's boundary (hypothesis); the checker's flags agree on both paths; the
``MCDPR_KERNELS`` switch works; plans on the compiled path pass the independent re-check and equal
the reference path's plans.
"""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import random_states, square_bases
from hypothesis import given, settings
from hypothesis import strategies as st

from mcdpr_gym.config import get_preset
from mcdpr_gym.model import kernels as K
from mcdpr_gym.model.collision import box_cylinder_distance, segment_cylinder_distance
from mcdpr_gym.model.constraints import cable_length_margin, column_clearance_margin
from mcdpr_gym.model.indices import cable_state, performance
from mcdpr_gym.model.kinematics import gamma_k, jacobian
from mcdpr_gym.model.statics import wrench_capacity_margin
from mcdpr_gym.model.tipping import gamma_s
from mcdpr_gym.scenario import scenario_from_seed
from planners.collaborative import plan_scenario
from planners.validity import Checker

_spec = importlib.util.spec_from_file_location(
    "recheck", Path(__file__).parents[1] / "planners" / "recheck.py")
assert _spec is not None and _spec.loader is not None
recheck = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(recheck)

N = 10_000
ROBOT = get_preset("paper").robot
F = -np.asarray(ROBOT.ee_weight, dtype=float)
COM = np.asarray(ROBOT.com_offset, dtype=float)
TOL = 1e-9  # [m], [N], [-]: agreement of kernel and reference values


@pytest.fixture(scope="module")
def states():
    B, P = random_states(np.random.default_rng(14), N)
    return B, P, cable_state(B, P, ROBOT)


def _kernel_state(b, p):
    a, l, u = np.empty((8, 3)), np.empty((8, 3)), np.empty((8, 3))
    length, c0, C = np.empty(8), np.empty((4, 3)), np.empty((4, 3, 2))
    K.cable_state_eq1(b, p, ROBOT.heights, ROBOT.anchors, a, l, length, u)
    K.tipping_coefficients_eq12_13(b, a, u, ROBOT.contacts, COM, ROBOT.base_weight, c0, C)
    return a, l, length, u, c0, C


# --- per-state kernels on 10⁴ random states ----------------------------------------------------
def test_cable_state_and_tipping_coefficients(states):
    B, P, cs = states
    got = [np.stack(parts) for parts in zip(*(_kernel_state(B[n], P[n]) for n in range(N)),
                                            strict=True)]
    for g, ref in zip(got, (cs.a, cs.l, cs.length, cs.u, cs.c0, cs.C), strict=True):
        np.testing.assert_allclose(g, ref, rtol=0, atol=1e-12)


def test_indices_gamma_k_gamma_s(states):
    B, P, cs = states
    gk = np.array([K.gamma_k_eq10_11(cs.u[n]) for n in range(N)])
    gs = np.array([K.gamma_s_eq14(cs.c0[n], cs.C[n], ROBOT.t_min, ROBOT.t_max)
                   for n in range(N)])
    np.testing.assert_allclose(gk, gamma_k(jacobian(cs.u)), rtol=0, atol=TOL)
    np.testing.assert_allclose(gs, gamma_s(cs.c0, cs.C, ROBOT.t_min, ROBOT.t_max), atol=TOL)
    bk, bs = K.performance_batch(B, P, ROBOT.heights, ROBOT.anchors, ROBOT.contacts, COM,
                                 ROBOT.base_weight, ROBOT.t_min, ROBOT.t_max)
    ref = performance(B, P, ROBOT)
    np.testing.assert_allclose(bk + bs, ref[2], rtol=0, atol=TOL)
    one = K.performance_batch(B[:1], P, ROBOT.heights, ROBOT.anchors, ROBOT.contacts, COM,
                              ROBOT.base_weight, ROBOT.t_min, ROBOT.t_max)  # broadcast bases
    np.testing.assert_allclose(one[0] + one[1], performance(B[0], P, ROBOT)[2], atol=TOL)


def _capacity(u, c0, C):
    return np.array([K.capacity_margin_eq7(u[n], c0[n], C[n], ROBOT.t_min, ROBOT.t_max, F)
                     for n in range(len(u))])


def test_capacity_margin_eq7(states):
    _, _, cs = states
    for shift in (0.0, 40.0):  # as is, and with tipping made likely (many -inf, empty polygons)
        got = _capacity(cs.u, cs.c0 + shift, cs.C)
        ref = wrench_capacity_margin(cs.u, cs.c0 + shift, cs.C, ROBOT)
        np.testing.assert_array_equal(np.isfinite(got), np.isfinite(ref))
        fin = np.isfinite(ref)
        np.testing.assert_allclose(got[fin], ref[fin], rtol=0, atol=TOL)
        np.testing.assert_array_equal(got > 0.0, ref > 0.0)


def test_cable_length_margin_eq6(states):
    _, _, cs = states
    got = np.array([K.cable_length_margin_eq6(cs.length[n], 0.5, 1.2) for n in range(N)])
    np.testing.assert_array_equal(got, cable_length_margin(cs.length, 0.5, 1.2).min(axis=-1))


def test_segment_and_box_distances_eq5():
    rng = np.random.default_rng(5)
    p0 = rng.uniform([-1, -1, 0], [1, 1, 1.5], (N, 3))
    p1 = rng.uniform([-1, -1, 0], [1, 1, 1.5], (N, 3))
    p1[::7, :2] = p0[::7, :2]  # vertical segments
    p1[1::7, 2] = p0[1::7, 2]  # horizontal segments
    cyl = np.column_stack([rng.uniform(-0.5, 0.5, (N, 2)), rng.uniform(0, 0.4, N),
                           rng.uniform(0, 1.2, N)])
    for cutoff in (np.inf, 0.05):
        got = np.array([K.segment_cylinder_distance_eq5(p0[n], p1[n], cyl[n], 1e-10, cutoff)
                        for n in range(N)])
        ref = segment_cylinder_distance(p0, p1, cyl, cutoff=cutoff)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
    half = np.full(3, 0.05)
    got = np.array([K.box_cylinder_distance_eq5(p0[n], half, cyl[n]) for n in range(N)])
    np.testing.assert_allclose(got, box_cylinder_distance(p0, 0.05, cyl), rtol=0, atol=1e-15)


# --- near-boundary states (hypothesis) ---------------------------------------------------------
unit = st.floats(0.0, 1.0)


@settings(max_examples=300, deadline=None)
@given(unit, unit, unit, st.floats(-1e-7, 1e-7), st.floats(0.05, 0.5))
def test_segment_distance_at_the_cylinder_surface(s, ang, zf, eps, r):
    """A cylinder whose side (and, for ``zf < 0.5``, top rim) passes within ~1e-7 m of a point
    of the segment."""
    p0, p1 = np.array([0.0, 0.0, 0.3]), np.array([1.0, 0.4, 1.5])
    q = p0 + s * (p1 - p0)
    a = 2 * np.pi * ang
    centre = q[:2] + (r + eps) * np.array([np.cos(a), np.sin(a)])
    cyl = np.array([*centre, r, q[2] + (zf - 0.25) * 1e-6 if zf < 0.5 else 2.0])
    got = K.segment_cylinder_distance_eq5(p0, p1, cyl, 1e-10, np.inf)
    ref = float(segment_cylinder_distance(p0, p1, cyl))
    assert abs(got - ref) <= 1e-9


def _boundary_state(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A state whose eq. 7 margin is within ~1e-9 N of 0: bisection on the end-effector height."""
    B, P = random_states(np.random.default_rng(seed), 1)
    B, P = B[0], P[0]

    def margin(z):
        q = np.array([P[0], P[1], z])
        cs = cable_state(B, q, ROBOT)
        return float(wrench_capacity_margin(cs.u, cs.c0, cs.C, ROBOT))

    lo, hi = 0.5, 1.45  # feasible low, infeasible near the upper exits (when the state allows)
    if not (margin(lo) > 0.0 and margin(hi) <= 0.0):
        return B, P
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if margin(mid) > 0.0 else (lo, mid)
    return B, np.array([P[0], P[1], lo])


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10**6))
def test_capacity_margin_at_its_boundary(seed):
    B, P = _boundary_state(seed)
    _, _, _, u, c0, C = _kernel_state(B, P)
    got = K.capacity_margin_eq7(u, c0, C, ROBOT.t_min, ROBOT.t_max, F)
    cs = cable_state(B, P, ROBOT)
    ref = float(wrench_capacity_margin(cs.u, cs.c0, cs.C, ROBOT))
    assert (np.isinf(got) and np.isinf(ref)) or abs(got - ref) <= TOL
    if abs(ref) > TOL:
        assert (got > 0.0) == (ref > 0.0)


# --- the checker on both paths ------------------------------------------------------------------
@pytest.fixture(scope="module")
def checkers():
    scn = scenario_from_seed(7)
    preset = scn.resolve()
    return Checker(scn, preset, use_kernels=True), Checker(scn, preset, use_kernels=False)


def test_ee_margins_agree_on_both_paths(checkers):
    fast, ref = checkers
    B, P = random_states(np.random.default_rng(3), 2000)
    centre = np.asarray(fast.scenario.obstacles)[0, :2]  # near an obstacle: eq. 5 matters
    B[:, :, :2] += centre - [5.0, 4.0]
    P[:, :2] += centre - [5.0, 4.0]
    for slack in ((0.0, 0.0, 0.0), fast.slack):
        for wrench in (True, False):
            got = fast.ee_margins(B, P, wrench=wrench, slack=slack)
            want = ref.ee_margins(B, P, wrench=wrench, slack=slack)
            np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want))
            fin = np.isfinite(want)
            np.testing.assert_allclose(got[fin], want[fin], rtol=0, atol=TOL)
            np.testing.assert_array_equal(got > 0.0, want > 0.0)
    load = np.random.default_rng(4).normal(0.0, 5.0, (len(P), 4, 3))  # inertial tipping moments
    got, want = fast.ee_margins(B, P, tip_load=load), ref.ee_margins(B, P, tip_load=load)
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want))
    np.testing.assert_allclose(got[np.isfinite(want)], want[np.isfinite(want)], atol=TOL)
    one = square_bases()
    np.testing.assert_allclose(fast.ee_margins(one, P[:50]), ref.ee_margins(one, P[:50]),
                               atol=TOL)
    assert fast.ee_checks == ref.ee_checks


def _near_obstacle_states(checker, seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Random states moved next to the scenario's first obstacle, so that eq. 5 decides some."""
    B, P = random_states(np.random.default_rng(seed), n)
    centre = np.asarray(checker.scenario.obstacles)[0, :2]
    B[:, :, :2] += centre - [5.0, 4.0]
    P[:, :2] += centre - [5.0, 4.0]
    return B, P


def _hugging_a_column(checker, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A square formation and 400 positions around base 0's column, from 5 cm inside to 5 cm
    outside the distance where the cube keeps ``L_c`` from it."""
    one = square_bases()
    r = ROBOT.column_radius + 0.5 * ROBOT.ee_size + checker.preset.constraints.L_c
    ang = np.random.default_rng(seed).uniform(0, 2 * np.pi, 400)
    hug = np.column_stack([one[0, 0] + r * np.cos(ang) + np.linspace(-0.05, 0.05, 400),
                           one[0, 1] + r * np.sin(ang), np.full(400, 0.8)])
    return one, hug


def test_ee_feasible_is_the_sign_of_ee_margins(checkers):
    """The early-exit verdicts equal ``ee_margins > 0`` on both paths: random states, the
    planner's slack, inertial loads, one formation for many positions, and positions hugging a
    base's column (the columns are checked inside the kernel)."""
    fast, ref = checkers
    B, P = _near_obstacle_states(fast, 3, 3000)
    one, hug = _hugging_a_column(fast, 5)
    load = np.random.default_rng(4).normal(0.0, 5.0, (len(P), 4, 3))
    cases = [(B, P, s, None) for s in ((0.0, 0.0, 0.0), fast.slack, (0.1, 0.2, 20.0))]
    cases += [(B, P, fast.slack, load), (one, P[:500], fast.slack, None),
              (one, hug, (0.0, 0.0, 0.0), None), (one, hug, fast.slack, None)]
    seen = set()
    for bases, pos, slack, tip in cases:
        want = ref.ee_margins(bases, pos, slack=slack, tip_load=tip) > 0.0
        np.testing.assert_array_equal(fast.ee_margins(bases, pos, slack=slack, tip_load=tip)
                                      > 0.0, want)
        np.testing.assert_array_equal(fast.ee_feasible(bases, pos, slack=slack, tip_load=tip),
                                      want)
        np.testing.assert_array_equal(ref.ee_feasible(bases, pos, slack=slack, tip_load=tip),
                                      want)
        seen.update(want.tolist())
    assert seen == {True, False}  # both verdicts occur
    assert fast.ee_checks == ref.ee_checks


def test_ee_geometry_is_the_sign_of_the_geometric_margins(checkers):
    """The untimed path's end-effector check (:meth:`planners.validity.Checker.
    ee_geometry_holds`: the columns, eq. 5 and eq. 6) equals ``ee_margins(wrench=False) > 0`` on
    both paths, near an obstacle and hugging a column."""
    fast, ref = checkers
    B, P = _near_obstacle_states(fast, 7, 3000)
    one, hug = _hugging_a_column(fast, 8)
    seen = set()
    for bases, pos in ((B, P), (one, P[:500]), (one, hug)):
        want = ref.ee_margins(bases, pos, wrench=False) > 0.0
        counted = fast.ee_checks, ref.ee_checks
        np.testing.assert_array_equal(fast.ee_geometry_holds(bases, pos), want)
        np.testing.assert_array_equal(ref.ee_geometry_holds(bases, pos), want)
        assert (fast.ee_checks - counted[0], ref.ee_checks - counted[1]) == (len(pos),) * 2
        seen.update(want.tolist())
    assert seen == {True, False}


def test_candidate_gamma_is_gamma_where_the_cheap_tests_pass(checkers):
    """The end-effector search's γ: the reference's γ where a cell passes the columns' clearance
    and eq. 6, ``-inf`` where it fails them (the NumPy path's
    :meth:`~planners.validity.Checker.fails_cheap_tests`); and no cell it rejects is feasible,
    so the search's answer is that of checking every cell."""
    fast, ref = checkers
    B, P = _near_obstacle_states(fast, 6, 3000)
    one, hug = _hugging_a_column(fast, 7)
    heights, anchors, contacts, com, weight, _, t_min, t_max, half = fast._robot_args
    lim = fast.preset.constraints
    counts = np.zeros(2, dtype=int)  # cells rejected, cells kept
    for bases, pos in ((B, P), (one[None], P[:500]), (one[None], hug)):
        for slack in ((0.0, 0.0, 0.0), fast.slack, (0.1, 0.2, 20.0)):
            got = K.candidate_gamma_batch(
                K.arg(bases), K.arg(pos), heights, anchors, contacts, com, weight, t_min, t_max,
                half, float(lim.L_c), float(lim.l_min), float(lim.l_max), K.arg(slack),
                float(ROBOT.column_radius), float(ROBOT.exit_heights[1]))
            full = np.broadcast_to(bases, (len(pos), 4, 3))
            bad = ref.fails_cheap_tests(full, pos, slack)
            np.testing.assert_array_equal(got == -np.inf, bad)
            np.testing.assert_allclose(got[~bad], performance(full, pos, ROBOT)[2][~bad],
                                       rtol=0, atol=TOL)
            assert not ref.ee_feasible(full[bad], pos[bad], slack=slack).any()
            counts += [bad.sum(), (~bad).sum()]
    assert counts.min() > 1000  # both outcomes, many times


def test_column_clearance_eq5(states):
    """The columns' eq. 5 kernel against the reference, on random positions and on positions a
    hair inside and outside a column's clearance."""
    B, P, _ = states
    L_c, half = 0.05, np.full(3, 0.5 * ROBOT.ee_size)
    r = ROBOT.column_radius + 0.5 * ROBOT.ee_size + L_c
    ang = np.random.default_rng(9).uniform(0, 2 * np.pi, len(P))
    eps = np.random.default_rng(10).choice([-1e-9, 1e-9, 0.0, 0.01], len(P))
    hug = np.column_stack([B[:, 1, 0] + (r + eps) * np.cos(ang),
                           B[:, 1, 1] + (r + eps) * np.sin(ang), P[:, 2]])
    for pos in (P, hug):
        want = column_clearance_margin(B, pos, ROBOT, L_c).min(axis=-1)
        got = np.array([K.column_clearance_eq5(B[n], pos[n], half, ROBOT.column_radius,
                                               float(ROBOT.exit_heights[1]), L_c)
                        for n in range(len(pos))])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        assert np.array_equal(got > 0.0, want > 0.0)


def test_eq5_verdict_skipping_far_obstacles_is_the_margins_sign(states):
    """:func:`~mcdpr_gym.model.kernels.cable_obstacle_holds_eq5` skips the obstacles far from
    the box round the cube and the cables; its verdict equals the exact eq. 5 margin's ``>
    slack`` on random states with obstacles placed round that box, some a hair inside and some
    a hair outside the distance where the skipping starts, and some touching the cables."""
    B, P, _ = states
    half, L_c = np.full(3, 0.5 * ROBOT.ee_size), 0.05
    rng = np.random.default_rng(12)
    seen = set()
    for n in range(3000):
        a, _, _, _, _, _ = _kernel_state(B[n], P[n])
        ends = np.vstack([a, P[n] + ROBOT.anchors, P[n] - half, P[n] + half])[:, :2]
        lo, hi = ends.min(axis=0), ends.max(axis=0)
        slack = float(rng.choice([0.0, 0.03, 0.1]))
        obs = []
        for _ in range(3):
            r, h = rng.uniform(0.1, 0.5), rng.uniform(0.3, 2.0)
            side = rng.integers(4)  # beside one of the box's edges, at the skipping distance
            gap = r + L_c + slack + rng.choice([-1e-9, 1e-9, -0.02, 0.02, -0.3])
            x, y = rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1])
            if rng.random() < 0.5:  # level with the point on that edge: the margin ≈ the gap's
                x, y = ends[[np.argmin(ends[:, 0]), np.argmax(ends[:, 0]),
                             np.argmin(ends[:, 1]), np.argmax(ends[:, 1])][side]]
                h = 3.0
            x = lo[0] - gap if side == 0 else hi[0] + gap if side == 1 else x
            y = lo[1] - gap if side == 2 else hi[1] + gap if side == 3 else y
            obs.append([x, y, r, h])
        obstacles = np.array(obs)
        m5 = K.cable_obstacle_margin_eq5(P[n], a, ROBOT.anchors, half, obstacles, L_c, np.inf)
        got = K.cable_obstacle_holds_eq5(P[n], a, ROBOT.anchors, half, obstacles, L_c, slack)
        assert got == (m5 > slack), (n, m5, slack)
        seen.add(got)
    assert seen == {True, False}


def test_one_poses_levers_give_the_tipping_coefficients_of_every_cell(states):
    """The pose's part of eq. 12–13 (:func:`~mcdpr_gym.model.kernels.pose_levers_eq12_13`),
    computed once, times each cell's cable directions gives the NumPy reference's coefficients
    (:func:`mcdpr_gym.model.tipping.tipping_coefficients`) for every cell at that pose: what the
    end-effector search's reuse of the levers relies on."""
    B, P, _ = states
    rng = np.random.default_rng(13)
    for n in range(50):
        a, c0, Kv, C = np.empty((8, 3)), np.empty((4, 3)), np.empty((4, 3, 2, 3)), np.empty(
            (4, 3, 2))
        K.pose_levers_eq12_13(B[n], ROBOT.heights, ROBOT.contacts, COM, ROBOT.base_weight, a,
                              c0, Kv)
        cells = P[n] + rng.normal(0.0, 0.3, (20, 3))
        ref = cable_state(np.broadcast_to(B[n], (20, 4, 3)), cells, ROBOT)
        for i in range(20):
            K.tipping_contract_eq12_13(Kv, ref.u[i], C)
            np.testing.assert_allclose(C, ref.C[i], rtol=0, atol=TOL)
            np.testing.assert_allclose(c0, ref.c0[i], rtol=0, atol=TOL)
        np.testing.assert_array_equal(a, ref.a[0])


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10**6), st.floats(-1e-9, 1e-9))
def test_ee_feasible_at_the_eq7_boundary(seed, eps):
    """Positions within ~1e-9 N of eq. 7's boundary, with the eq. 7 slack moved across it."""
    scn = scenario_from_seed(7)
    fast = Checker(scn, scn.resolve(), use_kernels=True)
    B, P = _boundary_state(seed)
    for slack in ((0.0, 0.0, eps), (0.0, 0.0, 0.0)):
        want = fast.ee_margins(B, P[None], slack=slack) > 0.0
        np.testing.assert_array_equal(fast.ee_feasible(B, P[None], slack=slack), want)


def test_early_exit_margins_are_exact_above_their_stop(states):
    """``*_until`` kernels: the exact margin whenever it is above ``stop``, else a value ≤
    ``stop``; so ``> stop`` is decided exactly (random states, stops around each margin)."""
    B, P, _ = states
    obstacles = np.array([[5.0, 4.0, 0.3, 1.5], [3.0, 6.0, 0.5, 0.8], [7.0, 2.0, 0.2, 2.0]])
    half, L_c = np.full(3, 0.5 * ROBOT.ee_size), 0.05
    rng = np.random.default_rng(8)
    for n in range(500):
        a, _, _, u, c0, C = _kernel_state(B[n], P[n])
        exact = K.capacity_margin_eq7(u, c0, C, ROBOT.t_min, ROBOT.t_max, F)
        m5 = K.cable_obstacle_margin_eq5(P[n], a, ROBOT.anchors, half, obstacles, L_c, 1.0)
        for stop in (-np.inf, 0.0, *(rng.normal(0.0, 10.0, 3))):
            got = K.capacity_margin_until_eq7(u, c0, C, ROBOT.t_min, ROBOT.t_max, F, stop)
            assert (got == exact) if exact > stop else (got <= stop)
        for stop in (-np.inf, 0.0, *(rng.normal(0.3, 0.5, 3))):
            got = K.cable_obstacle_margin_until_eq5(P[n], a, ROBOT.anchors, half, obstacles,
                                                    L_c, 1.0, stop)
            assert (got == m5) if m5 > stop else (got <= stop)


def test_move_and_turn_flags_agree_on_both_paths(checkers):
    fast, ref = checkers
    rng = np.random.default_rng(11)
    obs = np.asarray(fast.scenario.obstacles)
    for _ in range(200):
        M0 = np.asarray(fast.scenario.bases_start)[:, :2] + rng.normal(0, 1.0, (4, 2))
        M1 = M0 + rng.normal(0, 0.3, (50, 4, 2))
        # put one base's move right at an obstacle's clearance (eq. 3 boundary)
        q = rng.integers(len(obs))
        j = rng.integers(4)
        M1[0, j] = obs[q, :2] + (fast._clear[q] + rng.uniform(-1e-9, 1e-9)) * np.array([1, 0])
        np.testing.assert_array_equal(fast.move_violations(M0, M1), ref.move_violations(M0, M1))
        np.testing.assert_array_equal(fast.move_violations(M0, M1[3]),
                                      ref.move_violations(M0, M1[3]))
        d_prev = rng.normal(0, 1, (4, 2))
        d_prev /= np.linalg.norm(d_prev, axis=-1, keepdims=True)
        d_prev[rng.integers(4)] = 0.0
        np.testing.assert_array_equal(fast.turn_violations(d_prev, M0, M1),
                                      ref.turn_violations(d_prev, M0, M1))
    assert fast.collision_checks == ref.collision_checks


# --- the switch and whole plans -----------------------------------------------------------------
def test_environment_switch(monkeypatch):
    scn = scenario_from_seed(0)
    monkeypatch.setenv("MCDPR_KERNELS", "numpy")
    assert not K.enabled() and not Checker(scn, scn.resolve()).use_kernels
    monkeypatch.setenv("MCDPR_KERNELS", "numba")
    assert K.enabled() and Checker(scn, scn.resolve()).use_kernels
    monkeypatch.delenv("MCDPR_KERNELS")
    assert Checker(scn, scn.resolve()).use_kernels


def _plan_bytes(seed: int, tmp_path: Path, kernels: str, monkeypatch) -> tuple[bytes, dict]:
    monkeypatch.setenv("MCDPR_KERNELS", kernels)
    plan = plan_scenario(scenario_from_seed(seed), "adaptive-rrt", seed=seed, time_limit=60.0)
    path = tmp_path / f"{kernels}-{seed}.json"
    plan.write(path)
    return path.read_bytes(), json.loads(path.read_text())


def _recheck_seeds(seeds, tmp_path, monkeypatch, compare: bool) -> None:
    for seed in seeds:
        fast, doc = _plan_bytes(seed, tmp_path, "numba", monkeypatch)
        assert doc["success"], (seed, doc["message"])
        assert recheck.recheck_plan(doc) == [], seed
        if compare:
            ref, _ = _plan_bytes(seed, tmp_path, "numpy", monkeypatch)
            assert fast == ref, f"seed {seed}: plan files differ between the two paths"


def test_compiled_plans_pass_the_recheck_and_equal_the_reference(tmp_path, monkeypatch):
    _recheck_seeds((1, 2, 3), tmp_path, monkeypatch, compare=True)


@pytest.mark.slow
def test_compiled_plans_pass_the_recheck_20_seeds(tmp_path, monkeypatch):
    _recheck_seeds(range(100, 120), tmp_path, monkeypatch, compare=False)


def test_caches_of_all_kernel_modules_are_dropped_when_any_source_changes(tmp_path, monkeypatch):
    """numba checks a cached kernel against its own module only; a caller would keep a changed
    callee's old code. refresh_caches drops the caches of every kernel module together."""
    from numba.core.caching import UserProvidedCacheLocator

    a, b = tmp_path / "a_kernels.py", tmp_path / "b_kernels.py"
    a.write_text("x = 1\n")
    b.write_text("y = 1\n")
    pyc = tmp_path / "__pycache__"
    pyc.mkdir()

    def cached() -> list[str]:
        for name in ("a_kernels.f-3.py311.nbi", "a_kernels.f-3.py311.1.nbc",
                     "b_kernels.g-9.py311.nbi", "other.h-1.py311.nbi"):
            (pyc / name).write_text("")
        return sorted(p.name for p in pyc.iterdir() if p.suffix in (".nbi", ".nbc"))

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    cached()
    assert K.refresh_caches((a, b))  # no stamp yet: dropped
    assert sorted(p.name for p in pyc.glob("*.nb?")) == ["other.h-1.py311.nbi"]
    cached()
    assert not K.refresh_caches((a, b))  # unchanged sources: kept
    assert len(list(pyc.glob("*.nb?"))) == 4
    b.write_text("y = 2\n")  # a callee changes: the caller's cache goes too
    assert K.refresh_caches((a, b))
    assert sorted(p.name for p in pyc.glob("*.nb?")) == ["other.h-1.py311.nbi"]
    # with NUMBA_CACHE_DIR, the folder is numba's own choice for the file
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    want = tmp_path / "cache" / UserProvidedCacheLocator.get_suitable_cache_subpath(str(a))
    assert K._cache_folder(a, str(tmp_path / "cache")) == want


def test_the_planners_import_loads_only_the_drivers_it_plans_with():
    """``import planners.validity`` loads the drivers of the collaborative planner; the margins
    driver, the dearest to compile and called while planning only by the iterative baseline,
    loads when that planner is prepared (before its clock starts), not for a first ``mcdpr
    plan``."""
    code = ("import planners.validity; from mcdpr_gym.model import kernels as K; "
            "from planners.registry import prepare_planner; "
            "n = lambda f: len(f.signatures); "
            "print(n(K.ee_feasible_batch), n(K.best_feasible_alg4), n(K.ee_margins_batch)); "
            "prepare_planner('adaptive-rrt'); print(n(K.ee_margins_batch)); "
            "prepare_planner('iterative'); print(n(K.ee_margins_batch))")
    assert _run_compiled(code).split("\n")[:3] == ["1 1 0", "0", "1"]


def test_a_first_plan_compiles_no_kernel():
    """After ``import planners.rrt`` (which loads the planner's drivers), planning and
    shortcutting a scenario adds no specialisation to any kernel: none compiles or loads inside
    a plan's time."""
    code = ("import numba, planners.rrt, planners.validity; "
            "from mcdpr_gym.model import kernels as K; from planners import rrt_kernels as R; "
            "from planners.collaborative import plan_scenario; "
            "from mcdpr_gym.scenario import scenario_from_seed; "
            "d = lambda: {m.__name__ + '.' + k: len(v.signatures) for m in (K, R) "
            "for k, v in vars(m).items() if isinstance(v, numba.core.registry.CPUDispatcher)}; "
            "before = d(); p = plan_scenario(scenario_from_seed(7), seed=7, time_limit=60, "
            "max_iterations=100000); after = d(); "
            "print(p.success, p.stats['path_repair_rounds'] > 0, "
            "sorted(k for k in after if after[k] != before[k]))")
    assert _run_compiled(code).strip() == "True True []"


def _run_compiled(code: str) -> str:
    """The standard output of ``python -c code`` in a fresh interpreter on the kernels."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=900, env={**os.environ, "MCDPR_KERNELS": "numba"})
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout
