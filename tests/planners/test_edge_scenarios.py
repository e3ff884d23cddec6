"""Hand-made scenarios a new user wrote (a trial, 2026-12-21): every base already at its goal,
and a goal state that is the start state."""

from __future__ import annotations

import time

import numpy as np

from mcdpr_gym.scenario import Scenario, headings_towards, scenario_from_seed, scenario_problems
from planners.collaborative import AT_GOAL_MESSAGE, plan_scenario


def _at_rest(seed: int = 3, headings=None, ee=None) -> Scenario:
    """Scenario ``seed`` with every base's goal at its start (and the end-effector's too)."""
    doc = scenario_from_seed(seed).to_dict()
    start = np.asarray(doc["bases_start"], dtype=float)
    if headings is not None:
        start[:, 2] = headings
    ee = doc["ee_start"] if ee is None else ee
    return Scenario.from_dict({**doc, "bases_start": start.tolist(),
                               "bases_goal": start[:, :2].tolist(), "ee_start": ee,
                               "ee_goal": ee})


def test_bases_already_at_their_goals_fail_at_once_saying_why():
    """The base search could never add a vertex (every base has arrived at the root): it ran
    its 200 000 iterations and blamed the budget."""
    t0 = time.perf_counter()
    plan = plan_scenario(_at_rest(), "adaptive-rrt", seed=0, time_limit=30.0)
    assert time.perf_counter() - t0 < 5.0
    assert not plan.success and plan.message == AT_GOAL_MESSAGE
    assert plan.stats["iterations"] == 0


def test_a_goal_equal_to_a_valid_start_is_valid():
    """The goal headings came from atan2(0, 0) = 0 for a base that does not move, so the same
    state was valid as the start and broke eq. 7 as the goal; a base at rest keeps its heading."""
    scn = _at_rest(headings=[0.906, -1.808, -2.324, -2.353], ee=[1.25, 3.37, 1.3])
    assert scenario_problems(scn) == []
    start = np.asarray(scn.bases_start)
    moved = start[:, :2] + np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    got = headings_towards(start[:, :2], moved, keep=start[:, 2])
    np.testing.assert_allclose(got, [0.0, -1.808, -2.324, -2.353])
    np.testing.assert_allclose(headings_towards(start[:, :2], moved), [0.0, 0.0, 0.0, 0.0])
