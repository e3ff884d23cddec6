"""The adaptive sampler (paper Algorithm 2, docs/planner.md) on its own: the statistics of its
draws from a seeded generator, for hand-made tree statistics."""

from __future__ import annotations

import numpy as np
import pytest

from planners.samplers import AdaptiveSampler, GoalBiasSampler, SamplingContext, in_circle

GOAL = np.array([[7.0, 3.0], [8.0, 3.0], [8.0, 4.0], [7.0, 4.0]])
LOWER, UPPER = np.array([0.2, 0.2]), np.array([9.8, 7.8])
R_GC = 0.3
N = 4000  # draws per statistic; binomial tolerances below are ≥ 4.5 standard deviations


def _context(fails, tries=10, extended=True, positions=None, active_from=0, parent=None):
    """A tree of ``len(fails)`` vertices; ``fails (V, 4)`` failures of ``tries`` per base."""
    fails = np.asarray(fails, dtype=int)
    V = len(fails)
    if positions is None:
        positions = np.repeat(GOAL[None] - [0.1, 0.0], V, axis=0)  # near the goals
    return SamplingContext(
        goal=GOAL, lower=LOWER, upper=UPPER, r_gc=R_GC,
        parent=V - 1 if parent is None else parent, positions=np.asarray(positions, float),
        goal_extended=np.broadcast_to(np.asarray(extended, dtype=bool), (V, 4)).copy(),
        tries=np.full((V, 4), tries), fails=fails, active_from=active_from)


def _draws(ctx, n=N, seed=0):
    rng = np.random.default_rng(seed)
    sampler = AdaptiveSampler()
    return np.array([sampler.sample(rng, ctx) for _ in range(n)])  # (n, 4, 2)


def test_a_base_whose_goal_was_not_tried_steps_to_it_greedily():
    ctx = _context([[9, 9, 9, 9]], extended=[[False, True, False, True]])
    M = _draws(ctx, 200)
    assert np.array_equal(M[:, 0], np.broadcast_to(GOAL[0], (200, 2)))
    assert np.array_equal(M[:, 2], np.broadcast_to(GOAL[2], (200, 2)))
    assert len(np.unique(M[:, 1], axis=0)) == 200  # the tried ones are drawn


@pytest.mark.parametrize("rate", [0.0, 0.3, 0.7, 1.0])
def test_uniform_draws_come_with_the_parents_failure_rate(rate):
    fails = np.full((1, 4), round(10 * rate))
    fails[0, 3] = 0  # base 3 never failed: always its goal circle
    M = _draws(_context(fails))
    dist = np.linalg.norm(M - GOAL, axis=-1)  # (N, 4)
    outside = (dist > R_GC + 1e-12).mean(axis=0)
    # a uniform draw lands in the circle with probability π r² / |W_m| ≈ 0.4 %
    p_out = rate * (1.0 - np.pi * R_GC**2 / np.prod(UPPER - LOWER))
    tol = 4.5 * np.sqrt(max(p_out * (1 - p_out), 1e-4) / N) + 1e-12
    assert np.all(np.abs(outside[:3] - p_out) <= tol), (outside, p_out)
    assert outside[3] == 0.0


def test_uniform_draws_cover_the_workspace():
    M = _draws(_context(np.full((1, 4), 10)))  # failure rate 1: all uniform
    flat = M.reshape(-1, 2)
    assert np.all(flat >= LOWER) and np.all(flat <= UPPER)
    np.testing.assert_allclose(flat.mean(axis=0), 0.5 * (LOWER + UPPER), atol=0.1)
    # uniform on an interval: variance (b − a)² / 12
    np.testing.assert_allclose(flat.var(axis=0), (UPPER - LOWER) ** 2 / 12, rtol=0.05)


def test_goal_circle_draws_are_uniform_in_the_disc():
    M = _draws(_context(np.zeros((1, 4), dtype=int)))  # never failed: all in the circle
    r = np.linalg.norm(M - GOAL, axis=-1).ravel()
    assert r.max() <= R_GC + 1e-12
    # uniform in a disc: P(r ≤ R/2) = 1/4, E[r] = 2R/3
    assert abs((r <= R_GC / 2).mean() - 0.25) < 4.5 * np.sqrt(0.25 * 0.75 / r.size)
    assert abs(r.mean() - 2 * R_GC / 3) < 0.01
    angle = np.arctan2(*(M - GOAL).reshape(-1, 2).T[::-1])
    assert np.histogram(angle, bins=8, range=(-np.pi, np.pi))[0].min() > 0.8 * r.size / 8


def test_goal_circle_widens_to_the_worst_active_vertex():
    # vertex 0: out of Nearest's range (active_from = 1) and worst of all; vertex 1: the worst
    # active one for base 0, 2 m from its goal; vertex 2: the parent, which never failed
    pos = np.repeat(GOAL[None], 3, axis=0).copy()
    pos[0, 0] = GOAL[0] - [5.0, 0.0]
    pos[1, 0] = GOAL[0] - [2.0, 0.0]
    pos[1, 1] = GOAL[1] - [0.1, 0.0]  # worst for base 1 too, but within r_gc: stays r_gc
    fails = np.array([[10, 10, 0, 0], [6, 6, 0, 0], [0, 0, 0, 0]])
    ctx = _context(fails, positions=pos, active_from=1)
    r = np.linalg.norm(_draws(ctx) - GOAL, axis=-1)
    assert 1.9 < r[:, 0].max() <= 2.0 + 1e-12  # widened to the worst active vertex
    assert abs(r[:, 0].mean() - 2 * 2.0 / 3) < 0.03
    for j in (1, 2, 3):  # within r_gc or no failures: the Table 1 radius
        assert 0.29 < r[:, j].max() <= R_GC + 1e-12


def test_draws_are_clipped_to_the_workspace_and_reproducible():
    goal_at_wall = _context(np.zeros((1, 4), dtype=int))
    goal_at_wall.goal = GOAL.copy()
    goal_at_wall.goal[0] = [0.2, 0.2]  # a corner of W_m: a quarter of the circle is inside
    M = _draws(goal_at_wall, 500)
    assert np.all(M >= LOWER) and np.all(M <= UPPER)
    again = _draws(goal_at_wall, 500)
    assert np.array_equal(M, again)  # same seed, same draws
    assert not np.array_equal(M, _draws(goal_at_wall, 500, seed=1))


def test_goal_bias_draws_the_goal_with_its_probability():
    rng = np.random.default_rng(0)
    ctx = _context(np.zeros((1, 4), dtype=int))
    hits = np.mean([np.array_equal(GoalBiasSampler(p=0.5).sample(rng, ctx), GOAL)
                    for _ in range(N)])
    assert abs(hits - 0.5) < 4.5 * np.sqrt(0.25 / N)


def test_in_circle_stays_in_its_disc():
    rng = np.random.default_rng(5)
    pts = np.array([in_circle(rng, np.array([1.0, 2.0]), 0.5) for _ in range(2000)])
    assert np.linalg.norm(pts - [1.0, 2.0], axis=-1).max() <= 0.5
