"""Route walks (``BaseRRT.routes``): a proposed route followed with Algorithm 1's own checked
steps before the search (docs/planner.md, "Route walks")."""

from __future__ import annotations

import functools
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
    assert out[0] != _record(*_search(seed, None))  # the routes were walked


def test_compiled_walk_resumes_chunks_and_full_trees_as_the_python_walk(monkeypatch) -> None:
    """``walk_route`` returning after every step (``CHUNK = 1``) into a tree that is full after
    every second vertex gives the Python walk's tree: the resume paths keep their state."""
    import planners.rrt as rrt_module
    import planners.rrt_kernels as rrt_kernels

    seed = 4
    chk = Checker(scenario_from_seed(seed), PRESET)
    routes = [visibility_route(chk)]
    want = _record(*_search(seed, routes, False, max_iterations=60))
    monkeypatch.setattr(rrt_kernels, "CHUNK", 1)
    monkeypatch.setattr(rrt_module, "Tree", functools.partial(rrt_module.Tree, capacity=2))
    got = _record(*_search(seed, routes, True, max_iterations=60))
    assert got == want and want[4] > 20


def test_no_route_is_the_plain_search_byte_for_byte() -> None:
    """``None``, no route and an empty route (a learned route whose every point was
    rejected) give the same search, on both paths."""
    empty = [np.zeros((0, 4, 2))]
    for use in (True, False):
        want = _record(*_search(2, None, use))
        assert _record(*_search(2, [], use)) == want == _record(*_search(2, empty, use))


def test_bases_at_their_goals_are_no_walked_success() -> None:
    """Without a walk the search is Algorithm 1's even when the start is the goal (which
    ``plan_scenario`` refuses before searching): no early success."""
    d = scenario_from_seed(3).to_dict()
    d["bases_goal"] = [p[:2] for p in d["bases_start"]]
    scn = type(scenario_from_seed(3)).from_dict(d)
    for use in (True, False):
        chk = Checker(scn, PRESET, use_kernels=use)
        rrt = BaseRRT(chk, PRESET, AdaptiveSampler(), max_iterations=30)
        rrt.routes = [np.zeros((0, 4, 2))]
        res = rrt.solve(np.random.default_rng(3), 600.0)
        assert not res.success and res.iterations == 30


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
    assert res.success and res.iterations < 4 * len(route)
    tree, path = res.tree, res.path
    assert tree.n == len(path)  # a chain: no search after the walk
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


@pytest.mark.parametrize("use_kernels", [True, False])
def test_the_walk_counts_against_the_work_budget(use_kernels: bool) -> None:
    """Seven iterations, all of them walk steps: a chain of at most seven new vertices and
    no search step."""
    chk = Checker(scenario_from_seed(5), PRESET)
    res, _ = _search(5, [visibility_route(chk)], use_kernels, max_iterations=7)
    assert not res.success and res.iterations == 7
    t = res.tree
    assert 1 < t.n <= 8 and np.array_equal(t.parent[1: t.n], np.arange(t.n - 1))


@pytest.mark.parametrize(("bad", "match"), [
    ([np.zeros((5, 4, 3))], r"routes\[0\]: expected shape \(N, 4, 2\)"),
    ([np.zeros((2, 4, 2)), np.full((5, 4, 2), np.nan)], r"routes\[1\]: .*finite"),
    ([[[[0.0, 1.0]] * 4, [[0.0]] * 4]], r"routes\[0\]: expected an \(N, 4, 2\) array"),
    (["abc"], r"routes\[0\]: expected an \(N, 4, 2\) array"),
    (np.zeros((3, 4, 2)), r"routes\[0\]: expected shape"),
    (3.0, r"routes: expected a sequence"),
])
def test_a_malformed_route_is_a_value_error(bad, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _search(0, bad)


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
