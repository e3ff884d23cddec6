"""Route walks (``BaseRRT.routes``): a proposed route followed with Algorithm 1's own checked
steps before the search (docs/planner.md, "Route walks")."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from agents.sampler_data import oracle_pool, search_checker
from mcdpr_gym.config import get_preset
from mcdpr_gym.scenario import scenario_from_seed
from planners.rrt import BaseRRT
from planners.rrt_kernels import segments_clear
from planners.samplers import AdaptiveSampler
from planners.validity import Checker
from planners.visibility import base_paths, segments_clear_reference, visibility_route

PRESET = get_preset("paper")
FIELDS = ("pos", "direction", "heading", "parent", "cost", "arrived", "goal_extended", "tries",
          "fails", "ee")


def _search(seed: int, routes, use_kernels: bool = True, max_iterations: int = 20_000):
    chk = Checker(scenario_from_seed(seed), PRESET, use_kernels=use_kernels)
    rrt = BaseRRT(chk, PRESET, AdaptiveSampler(), max_iterations=max_iterations)
    rrt.routes = routes
    return rrt.solve(np.random.default_rng(seed), 600.0), chk


def _record(res, chk) -> tuple:
    t = res.tree
    return (res.success, res.message, res.iterations, tuple(res.path), t.n,
            *(getattr(t, f)[: t.n].tobytes() for f in FIELDS), chk.collision_checks,
            chk.ee_checks)


@pytest.mark.parametrize("seed", [1, 4])
def test_compiled_walk_equals_the_python_walk_byte_for_byte(seed: int) -> None:
    """The visibility route and a straight start → goal line (which runs into obstacles, so
    that the walk fails and skips), then the search, on both paths."""
    chk = Checker(scenario_from_seed(seed), PRESET)
    start = np.asarray(chk.scenario.bases_start)[:, :2]
    goal = np.asarray(chk.scenario.bases_goal, dtype=float)
    line = start + np.linspace(0.0, 1.0, 25)[:, None, None] * (goal - start)
    routes = [line, visibility_route(chk)]
    out = [_record(*_search(seed, routes, use)) for use in (True, False)]
    assert out[0] == out[1]
    assert out[0][4] > 10


def test_no_route_is_the_plain_search_byte_for_byte() -> None:
    assert _record(*_search(2, None)) == _record(*_search(2, []))


def test_a_walked_solved_path_reaches_the_goal_with_valid_steps() -> None:
    """The oracle's route (a solved path of the same scene, resampled) is walked to the goal
    without a search; every edge of the result passes the move and turn checks and every
    vertex keeps its witness feasible (eq. 5–7), checked here anew."""
    seed = 100
    route = oracle_pool(seed, "paper")
    chk = search_checker(seed, "paper")
    rrt = BaseRRT(chk, chk.preset, AdaptiveSampler(), max_iterations=20_000)
    rrt.routes = [route]
    res = rrt.solve(np.random.default_rng(seed), 600.0)
    assert res.success and res.iterations < 4 * len(route)  # no search after the walk
    tree, path = res.tree, res.path
    assert np.allclose(tree.pos[path[-1]], chk.scenario.bases_goal)
    check = search_checker(seed, "paper")
    for a, b in itertools.pairwise(path):
        M0, M1 = tree.pos[a], tree.pos[b]
        assert np.all(np.linalg.norm(M1 - M0, axis=-1) <= chk.preset.planner.eta + 1e-9)
        assert not check.move_violations(M0, M1).any()
        assert not check.turn_violations(tree.direction[a], M0, M1).any()
        final = b == path[-1]
        slack = (0.0, 0.0, 0.0) if final else check.slack
        bases = np.column_stack([M1, tree.heading[b]])
        assert check.ee_feasible(bases, tree.ee[b][None], slack=slack)[0]


def test_the_walk_counts_against_the_work_budget() -> None:
    chk = Checker(scenario_from_seed(5), PRESET)
    res, _ = _search(5, [visibility_route(chk)], max_iterations=7)
    assert not res.success and res.iterations == 7


@pytest.mark.parametrize("bad", [np.zeros((5, 4, 3)), np.full((5, 4, 2), np.nan)])
def test_a_malformed_route_is_a_value_error(bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match="routes"):
        _search(0, [bad])


def test_compiled_visibility_graph_equals_numpy() -> None:
    """The compiled edge test of the visibility graph against the NumPy one, on the scene's
    ring nodes and on points near the grown disks."""
    rng = np.random.default_rng(0)
    for seed in range(5):
        chk = Checker(scenario_from_seed(seed), PRESET)
        centres, clear = chk._obs_xy, chk._clear
        near = centres[rng.integers(len(centres), size=60)]
        ang = rng.uniform(0, 2 * np.pi, 60)
        r = clear[rng.integers(len(clear), size=60)] + rng.normal(0, 0.02, 60)
        pts = np.vstack([rng.uniform(chk.lower, chk.upper, (60, 2)),
                         near + r[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])])
        got = segments_clear(pts, np.ascontiguousarray(centres), np.ascontiguousarray(clear))
        assert np.array_equal(got, segments_clear_reference(pts, pts, centres, clear))
        assert 0 < got.mean() < 1
        assert len(base_paths(chk)) == 4
