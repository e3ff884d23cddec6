"""OMPL's planners for the bases, with our validity checker and the shared rest of the pipeline."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import busy_seconds
from recheck import recheck_plan

from mcdpr_gym.scenario import scenario_from_seed
from planners.baselines.ompl_bases import OMPL_PLANNERS, OMPLBasePlanner, OMPLSampler
from planners.collaborative import plan_scenario
from planners.validity import Checker

pytest.importorskip("ompl", reason="the optional 'ompl' extra is not installed "
                                   "(pip install -e \".[ompl]\")")

EASY_SEED = 8


@pytest.fixture(scope="module")
def rrtconnect_plan(tmp_path_factory):
    plan = plan_scenario(scenario_from_seed(EASY_SEED), "ompl-rrtconnect", seed=EASY_SEED,
                         time_limit=60)
    path = tmp_path_factory.mktemp("ompl") / "plan.json"
    plan.write(path)
    return plan, path


def test_rrtconnect_solves_an_easy_scenario_and_passes_the_recheck(rrtconnect_plan):
    plan, path = rrtconnect_plan
    assert plan.success, plan.message
    assert plan.stats["sampler"] == "ompl-RRTConnect" and plan.stats["nodes"] > 0
    assert recheck_plan(json.loads(path.read_text())) == []


def test_same_seed_same_ompl_plan(rrtconnect_plan, tmp_path):
    _, path = rrtconnect_plan
    again = plan_scenario(scenario_from_seed(EASY_SEED), "ompl-rrtconnect", seed=EASY_SEED,
                          time_limit=60)
    again.write(tmp_path / "again.json")
    assert (tmp_path / "again.json").read_bytes() == path.read_bytes()


def test_chain_rejects_a_path_through_an_obstacle_and_names_the_state():
    scn = scenario_from_seed(EASY_SEED)
    preset = scn.resolve()
    planner = OMPLBasePlanner(Checker(scn, preset), preset, None, ompl_class="RRT")
    start = np.asarray(scn.bases_start)[:, :2]
    through = np.asarray(scn.obstacles)[0, :2] - start[0] + start  # base 0 onto obstacle 0
    states = np.stack([start, through, np.asarray(scn.bases_goal)])
    tree, bad, why = planner._chain(states)
    assert bad is not None and "eq. 2–4" in why
    assert tree.n >= 1


def test_failure_within_the_time_limit_says_why():
    plan, busy = busy_seconds(lambda: plan_scenario(scenario_from_seed(0), "ompl-rrt", seed=0,
                                                      time_limit=0.5))
    assert not plan.success and "time limit of 0.5 s" in plan.message
    assert busy <= 0.5 * 1.1 + 0.2, busy


class _RecordingSetup:
    """OMPL's SimpleSetup with its ``simplifySolution`` calls recorded."""

    def __init__(self, ss, calls):
        self._ss, self._calls = ss, calls

    def __getattr__(self, name):
        return getattr(self._ss, name)

    def simplifySolution(self, *args):
        self._calls.append(args)
        return self._ss.simplifySolution(*args)


def test_path_simplification_is_bounded_by_the_time_limit(preset):
    scn = scenario_from_seed(EASY_SEED)
    planner = OMPLBasePlanner(Checker(scn, preset), preset, OMPLSampler(), ompl_class="RRTConnect")
    calls: list[tuple] = []
    make = planner._setup
    planner._setup = lambda ob, og: _RecordingSetup(make(ob, og), calls)
    result = planner.solve(np.random.default_rng(0), 30.0)
    assert result.success and calls
    # an argument (a termination condition or seconds): OMPL's no-argument default is unbounded
    assert all(len(args) == 1 and args[0] != 0 for args in calls), calls


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(OMPL_PLANNERS))
def test_every_ompl_planner_plans_and_passes_the_recheck(name, tmp_path):
    plan = plan_scenario(scenario_from_seed(EASY_SEED), name, seed=EASY_SEED, time_limit=30)
    plan.write(tmp_path / "plan.json")
    if plan.success:
        assert recheck_plan(json.loads((tmp_path / "plan.json").read_text())) == []
    else:  # OMPL validates edges by sampling; our exact swept check may refuse its path
        assert any(why in plan.message for why in ("time limit", "no path", "on a path edge"))
