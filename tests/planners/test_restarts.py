"""``PlannerConfig.restart_after`` (docs/planner.md, "Restarts"): a base search whose tree adds
no vertex in that many iterations starts a new tree; 0 is the paper's one tree."""

from __future__ import annotations

import json

import numpy as np
import pytest
from recheck import recheck_plan

from mcdpr_gym.config import PRESETS, get_preset
from mcdpr_gym.scenario import scenario_from_seed
from planners.collaborative import PlanOptions, plan_scenario, planning_checker
from planners.registry import make_base_planner

PAPER = get_preset("paper")
ONE_TREE = PAPER.with_params({"restart_after": 0})
STALLED = 60980  # paper seed whose first tree stalls: 98 vertices after 100 000 iterations


def _search(seed: int, preset, use_kernels: bool, max_iterations: int):
    """The first base search of a plan of paper seed ``seed`` with ``preset``: its result and
    checker."""
    scn = scenario_from_seed(seed)
    chk = planning_checker(scn, preset, PlanOptions())
    chk.use_kernels = use_kernels
    rrt = make_base_planner("adaptive-rrt", chk, chk.preset, None)
    rrt.max_iterations = max_iterations
    return rrt.solve(np.random.default_rng(seed), 600.0), chk


def test_restarts_are_on_in_the_paper_preset_and_off_in_paper_exact():
    assert PAPER.planner.restart_after == 10_000
    assert PRESETS["paper-exact"].planner.restart_after == 0
    assert PAPER.to_params()["restart_after"] == 10_000


def test_a_stalled_tree_is_given_up_for_a_new_one():
    """Seed 60980: one tree never arrives in 100 000 iterations; with restarts the search
    arrives, on the second tree or later."""
    one, _ = _search(STALLED, ONE_TREE, True, 100_000)
    assert not one.success and one.restarts == 0 and one.tree.n < 200
    res, _ = _search(STALLED, PAPER, True, 100_000)
    assert res.success, res.message
    assert res.restarts >= 1
    assert res.nodes > res.tree.n  # the trees given up count in the vertices built
    assert res.iterations < 100_000


@pytest.mark.parametrize("seed", [STALLED, 60090, 2])
def test_both_loops_restart_alike(seed):
    """The compiled loop and the Python reference give the same searches, restarts included
    (a short ``restart_after`` so that they happen)."""
    preset = PAPER.with_params({"restart_after": 2000})
    out = []
    for use_kernels in (True, False):
        res, chk = _search(seed, preset, use_kernels, 30_000)
        out.append((res.success, res.iterations, res.restarts, res.nodes, res.tree.n,
                    res.message, chk.collision_checks, chk.ee_checks,
                    res.tree.pos[: res.tree.n].tobytes()))
    assert out[0] == out[1]
    if seed != 2:
        assert out[0][2] >= 1  # the case restarts


def test_a_search_that_never_stalls_is_unchanged():
    """Seed 2's search adds a vertex at least every 2000 iterations: restarts after 10 000
    leave it byte for byte as with one tree."""
    plans = [plan_scenario(scenario_from_seed(2), seed=2, max_iterations=100_000,
                           time_limit=600, preset=p) for p in (PAPER, ONE_TREE)]
    assert plans[0].stats["restarts"] == 0
    docs = [json.dumps(p.to_dict(), sort_keys=True) for p in plans]
    assert docs[0].replace("\"restart_after\": 10000", "\"restart_after\": 0") == docs[1]


def test_restarts_are_counted_in_the_stats_and_the_failure_message():
    plan = plan_scenario(scenario_from_seed(60090), seed=60090, max_iterations=30_000,
                         time_limit=600, preset=PAPER.with_params({"restart_after": 2000}))
    assert not plan.success
    assert plan.stats["restarts"] >= 1
    assert plan.stats["nodes"] > 100  # the trees given up count
    assert "restart" in plan.message and "2000 iterations" in plan.message, plan.message


def test_a_plan_after_a_restart_passes_the_independent_recheck(tmp_path):
    plan = plan_scenario(scenario_from_seed(STALLED), seed=STALLED, max_iterations=100_000,
                         time_limit=600)
    assert plan.success, plan.message
    assert plan.stats["restarts"] >= 1
    path = tmp_path / "plan.json"
    plan.write(path)
    problems = recheck_plan(json.loads(path.read_text()))
    assert problems == [], problems[:5]


def test_mcdpr_plan_takes_restart_after_and_prints_the_restarts(tmp_path, capsys):
    from mcdpr_gym.cli import main

    common = ["plan", "--seed", str(STALLED), "--max-iterations", "100000", "--time-limit", "600"]
    assert main([*common, "--restart-after", "0", "--out", str(tmp_path / "one.json")]) == 1
    one = json.loads((tmp_path / "one.json").read_text())
    assert one["params"]["restart_after"] == 0 and one["stats"]["restarts"] == 0
    capsys.readouterr()
    assert main([*common, "--out", str(tmp_path / "new.json")]) == 0
    assert "1 restart" in capsys.readouterr().out
    assert json.loads((tmp_path / "new.json").read_text())["stats"]["restarts"] == 1
