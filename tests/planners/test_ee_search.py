"""The end-effector search's lazy order (paper Algorithm 4 with ``k`` candidates).

:func:`planners.ee_search.best_feasible_many` must give the cells that checking every cell one
by one, in decreasing γ, at the waypoint's pose and at the poses around it, would give: the
compiled search (:func:`mcdpr_gym.model.kernels.best_feasible_alg4`) checks them so, the NumPy
reference in growing batches. Both count the checks of the one-by-one search.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import planners.collaborative as collaborative
from mcdpr_gym.model.indices import performance
from planners import ee_search
from planners.validity import Checker


@pytest.fixture(scope="module")
def search_inputs():
    """The checker, waypoint poses ``(Q, 4, 3)`` and poses around them ``(Q, 3, 4, 3)`` of the
    end-effector search of a real plan (scenario seed 3)."""
    from mcdpr_gym.scenario import scenario_from_seed

    seen = []
    real = collaborative.ee_path

    def spy(checker, bases, options, witness=None, around=None, deadline=None):
        seen.append((checker, bases.copy(), around.copy()))
        return real(checker, bases, options, witness=witness, around=around,
                    deadline=deadline)

    collaborative.ee_path = spy
    try:
        plan = collaborative.plan_scenario(scenario_from_seed(3), seed=3, time_limit=60.0)
    finally:
        collaborative.ee_path = real
    assert plan.success and seen
    return seen[-1]


def _one_by_one(checker: Checker, bases, cells, k, around, slack):
    """Reference: every cell with γ > 0 in decreasing γ, ``ee_margins > 0`` at the waypoint and
    at each pose around it, until ``k`` pass; and the checks that takes (the cells that fail
    the cheap tests at the waypoint, never feasible, are not checked)."""
    out, checks = [], 0
    for q, P in enumerate(cells):
        full = np.broadcast_to(bases[q], (len(P), 4, 3))
        g = performance(full, P, checker.preset.robot)[2]
        cheap_fail = checker.fails_cheap_tests(full, P, slack)
        found = []
        for i in np.argsort(-g, kind="stable"):
            if not g[i] > 0.0 or len(found) == k:
                break
            if cheap_fail[i]:
                assert not checker.ee_margins(full[i][None], P[i][None], slack=slack)[0] > 0.0
                continue
            poses = [bases[q]] + ([] if around is None else list(around[q]))
            ok = True
            for b in poses:
                checks += 1
                if not checker.ee_margins(b[None], P[i][None], slack=slack)[0] > 0.0:
                    ok = False
                    break
            if ok:
                found.append(P[i])
        out.append(np.array(found).reshape(-1, 3))
    return out, checks


@pytest.mark.parametrize("k, with_around", [(1, False), (6, True)])
def test_the_lazy_search_gives_the_cells_of_checking_one_by_one(search_inputs, k, with_around):
    checker, bases, around = search_inputs
    Q = 20  # waypoints spread along the plan: more than one compiled call (16 per call)
    pick = np.linspace(1, len(bases) - 2, Q).astype(int)
    B, near = bases[pick], around[pick] if with_around else None
    z = ee_search.z_range(checker)
    cells = [ee_search.grid(b, 2 * checker.preset.planner.grid_step, *z) for b in B]
    ref = dataclasses.replace(checker, use_kernels=False, ee_checks=0, collision_checks=0)
    want, want_checks = _one_by_one(ref, B, cells, k, near, checker.slack)
    assert Q > ee_search.WAYPOINT_CHUNK
    assert sum(len(w) for w in want) >= Q  # cells found: the comparison is not empty
    assert want_checks > 3 * sum(len(w) for w in want)  # and many were rejected first
    for use_kernels in (True, False):
        chk = dataclasses.replace(checker, use_kernels=use_kernels, ee_checks=0,
                                  collision_checks=0)
        got = ee_search.best_feasible_many(chk, B, cells, k=k, around=near)
        assert got is not None
        for q in range(Q):
            np.testing.assert_array_equal(got[q].P, want[q], err_msg=f"waypoint {q}")
        assert chk.ee_checks == want_checks, use_kernels


@pytest.mark.parametrize("k", [0, -1, 1.5])
def test_a_search_for_no_cells_is_refused(search_inputs, k):
    checker, bases, _ = search_inputs
    cells = [ee_search.grid(bases[1], 0.2, *ee_search.z_range(checker))]
    for use_kernels in (True, False):
        chk = dataclasses.replace(checker, use_kernels=use_kernels)
        with pytest.raises(ValueError, match="k = "):
            ee_search.best_feasible_many(chk, bases[1:2], cells, k=k)


def _start_checker():
    """The planning checker of scenario seed 1 and its start poses ``(4, 3)``."""
    from mcdpr_gym.scenario import scenario_from_seed

    scn = scenario_from_seed(1)
    options = collaborative.PlanOptions()
    checker = collaborative.planning_checker(
        scn, collaborative.with_margins(scn.resolve(), options), options)
    return checker, np.asarray(scn.bases_start, dtype=float)


def test_near_point_looks_wider_for_a_cell_feasible_around_the_knot():
    checker, B = _start_checker()
    step = checker.preset.planner.grid_step
    beside = B.copy()
    beside[2, 0] -= 0.2  # a pose beside the knot's: base 2 0.2 m back
    p = np.array([B[1, 0], B[1, 1], 0.9])  # on base 1's column: nothing near is feasible

    def feasible(bases, P):
        return checker.ee_feasible(np.broadcast_to(bases, (len(P), 4, 3)), P,
                                   slack=checker.slack)

    grid = np.stack(np.meshgrid(*[np.linspace(-step, step, 5)] * 3, indexing="ij"), -1)
    assert not feasible(B, p + grid.reshape(-1, 3)).any()
    q = ee_search.near_point(checker, B, p, step, around=beside[None])
    assert feasible(B, q[None])[0] and feasible(beside, q[None])[0]
    reach = step * np.arange(-ee_search.NEAR_REACH, ee_search.NEAR_REACH + 1)
    wide = p + np.stack(np.meshgrid(reach, reach, reach, indexing="ij"), -1).reshape(-1, 3)
    wide = ee_search._in_z(wide, *ee_search.z_range(checker))
    at_knot = feasible(B, wide)
    both = at_knot & feasible(beside, wide)
    dist = np.linalg.norm(wide - p, axis=1)
    assert np.linalg.norm(q - p) == pytest.approx(dist[both].min())  # the nearest of the wide grid
    assert dist[both].min() > dist[at_knot].min() + 0.05  # the pose beside decided it
    # without poses around, only the small window is searched (as before the wider one)
    np.testing.assert_array_equal(ee_search.near_point(checker, B, p, step), p)
    # nothing feasible within reach (base 0's corner of the formation): p itself
    corner = np.array([B[0, 0], B[0, 1], 0.9])
    np.testing.assert_array_equal(ee_search.near_point(checker, B, corner, step,
                                                       around=beside[None]), corner)
