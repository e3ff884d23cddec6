"""``PlannerConfig.partial_steps`` (docs/planner.md, "Partial steps (option)"): off, the paper's
Algorithm 1 unchanged; on, plans that pass the independent re-check and fewer iterations."""

from __future__ import annotations

import json
import statistics

import numpy as np
import pytest
from recheck import recheck_plan

from mcdpr_gym.config import PRESETS, get_preset
from mcdpr_gym.scenario import scenario_from_seed
from planners.collaborative import PlanOptions, plan_scenario, planning_checker
from planners.registry import make_base_planner
from planners.rrt import BaseRRT
from planners.samplers import AdaptiveSampler
from planners.validity import Checker

PAPER = get_preset("paper")
ON = PAPER.with_params({"partial_steps": 1})


def test_partial_steps_are_off_in_every_preset():
    assert all(p.planner.partial_steps == 0 for p in PRESETS.values())
    assert PAPER.to_params()["partial_steps"] == 0


@pytest.mark.parametrize("use_kernels", [True, False])
def test_off_is_the_search_of_algorithm_1(use_kernels):
    """The default search of seed 2 as before the option existed (numbers measured on the
    commit before it, on both loops); the option on changes it."""
    out = []
    for preset in (PAPER, ON):
        chk = Checker(scenario_from_seed(2), preset, use_kernels=use_kernels)
        res = BaseRRT(chk, preset, AdaptiveSampler(), max_iterations=1500).solve(
            np.random.default_rng(2), 600.0)
        out.append((res.success, res.iterations, res.tree.n, chk.collision_checks,
                    chk.ee_checks))
    assert out[0] == (True, 801, 52, 1602, 769)
    assert out[1] != out[0]


def _search_iterations(seed: int, preset) -> int:
    """RRT iterations of the first search of a plan of paper seed ``seed`` (the cap where none
    is found in it)."""
    scn = scenario_from_seed(seed)
    chk = planning_checker(scn, preset, PlanOptions())
    rrt = make_base_planner("adaptive-rrt", chk, chk.preset, None)
    rrt.max_iterations = 20_000
    return rrt.solve(np.random.default_rng(seed), 600.0).iterations


def test_partial_steps_reduce_the_median_iterations_on_paper_seeds():
    seeds = range(100000, 100005)
    off = statistics.median(_search_iterations(s, PAPER) for s in seeds)
    on = statistics.median(_search_iterations(s, ON) for s in seeds)
    assert on < off, (on, off)


@pytest.mark.parametrize("seed", [8, 2, pytest.param(100001, marks=pytest.mark.slow)])
def test_plans_with_partial_steps_pass_the_independent_recheck(seed, tmp_path):
    plan = plan_scenario(scenario_from_seed(seed), "adaptive-rrt", seed=seed, time_limit=60,
                         preset=ON)
    assert plan.success, (seed, plan.message)
    assert plan.params["partial_steps"] == 1
    path = tmp_path / "plan.json"
    plan.write(path)
    problems = recheck_plan(json.loads(path.read_text()))
    assert problems == [], (seed, problems[:5])
