"""The Iterative Algorithm baseline: pre-defined moves, traversal, and a re-checked plan."""

from __future__ import annotations

import json

import numpy as np
from recheck import recheck_plan

from mcdpr_gym.config import get_preset
from mcdpr_gym.scenario import scenario_from_seed
from planners.baselines.iterative import MOVE_ANGLES, base_options, combinations
from planners.collaborative import plan_scenario


def test_base_options_stay_step_and_snap_onto_the_goal():
    M = np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 5.0], [0.0, 5.0]])
    goal = M + np.array([[1.0, 0.0], [0.15, 0.0], [0.0, 0.0], [0.0, 2.0]])
    arrived = np.array([False, False, True, False])
    opts = base_options(M, goal, arrived, eta=0.2)
    assert len(opts[0]) == len(MOVE_ANGLES) + 1  # stay + one per angle
    assert np.allclose(np.linalg.norm(opts[0][1:] - M[0], axis=-1), 0.2)
    assert any(np.array_equal(o, goal[1]) for o in opts[1])  # within η: onto the goal
    assert len(opts[2]) == 1 and np.array_equal(opts[2][0], M[2])  # arrived: stays
    cand = combinations(opts)
    assert cand.shape == (np.prod([len(o) for o in opts]), 4, 2)


def test_iterative_plans_an_easy_scenario_that_passes_the_recheck(tmp_path):
    # the paper's constraints (its Table 2): with the robust margins of the default preset
    # (17 N·m from tipping) the Iterative Algorithm finds no plan for seed 8 in 60 s
    plan = plan_scenario(scenario_from_seed(8), "iterative", seed=8, time_limit=60,
                         preset=get_preset("paper-exact"))
    assert plan.success, plan.message
    assert plan.stats["sampler"] == "iterative"
    plan.write(tmp_path / "plan.json")
    assert recheck_plan(json.loads((tmp_path / "plan.json").read_text())) == []


def test_iterative_fails_within_the_time_limit_with_a_reason():
    plan = plan_scenario(scenario_from_seed(1), "iterative", seed=1, time_limit=1.0)
    assert not plan.success
    assert "time limit of 1 s" in plan.message and "backtracks" in plan.message
