"""The end-effector DP (planners.ee_search.dp_path) against an exhaustive search, and its step
cost, which keeps the end-effector from zig-zagging between γ maxima."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planners.ee_search import Cells, dp_path


def _objective(cands, idx, weight):
    P = np.array([c.P[i] for c, i in zip(cands, idx, strict=True)])
    g = sum(float(c.gamma[i]) for c, i in zip(cands, idx, strict=True))
    return g - weight * float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1) ** 2)), P


def _brute(cands, weight, max_step):
    best, arg = -np.inf, None
    for idx in itertools.product(*(range(len(c.P)) for c in cands)):
        val, P = _objective(cands, idx, weight)
        if np.all(np.linalg.norm(np.diff(P, axis=0), axis=1) <= max_step) and val > best:
            best, arg = val, idx
    return best, arg


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("weight", [0.0, 5.0, 50.0])
def test_dp_equals_exhaustive_search_on_small_grids(seed, weight):
    rng = np.random.default_rng(seed)
    Q = int(rng.integers(3, 6))
    cands = [Cells(np.array([[0.0, 0.0, 1.0]]), np.array([1.0]))]
    for _ in range(Q - 2):
        k = int(rng.integers(1, 4))
        cands.append(Cells(rng.uniform(-0.3, 0.3, (k, 3)), rng.uniform(0.5, 1.5, k)))
    cands.append(Cells(np.array([[0.1, 0.0, 1.0]]), np.array([1.0])))
    max_step = float(rng.uniform(0.3, 0.8))
    best, arg = _brute(cands, weight, max_step)
    idx = dp_path(cands, cands[0].P[0], cands[-1].P[0], max_step, weight)
    if arg is None:
        assert idx is None
        return
    assert idx is not None
    assert _objective(cands, idx, weight)[0] == pytest.approx(best, abs=1e-12)


def test_the_step_cost_straightens_a_zig_zag():
    # two rows of cells along x: the off-axis row has slightly higher γ at alternate waypoints
    Q = 8
    cands = [Cells(np.array([[0.0, 0.0, 1.0]]), np.array([1.0]))]
    for q in range(1, Q - 1):
        x = 0.1 * q
        side = 0.15 if q % 2 else -0.15
        cands.append(Cells(np.array([[x, 0.0, 1.0], [x, side, 1.0]]), np.array([1.0, 1.05])))
    cands.append(Cells(np.array([[0.1 * (Q - 1), 0.0, 1.0]]), np.array([1.0])))
    zig = dp_path(cands, None, None, 0.5, step_weight=0.0)
    straight = dp_path(cands, None, None, 0.5, step_weight=5.0)
    assert zig is not None and straight is not None
    assert all(i == 1 for i in zig[1:-1])  # γ alone: every off-axis cell, a zig-zag
    assert all(i == 0 for i in straight[1:-1])  # with the step cost: the straight line


def test_a_bad_step_weight_is_refused():
    cands = [Cells(np.zeros((1, 3)), np.ones(1))] * 2
    with pytest.raises(ValueError, match="step_weight"):
        dp_path(cands, None, None, 1.0, step_weight=-1.0)
