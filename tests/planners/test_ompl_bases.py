"""OMPL's planners for the bases, with our validity checker and the shared rest of the pipeline."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import busy_seconds
from recheck import recheck_plan

from mcdpr_gym.scenario import Scenario, scenario_from_seed, scenario_problems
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


def open_field(seed: int) -> Scenario:
    """Paper scenario ``seed`` with only its target obstacle: the bases' way is open."""
    block = scenario_from_seed(seed).block()
    block["obstacles"] = [block["obstacles"][block["target_obstacle"]]]
    block["target_obstacle"], block["seed"] = 0, seed
    scn = Scenario.from_dict(block)
    assert not scenario_problems(scn, scn.resolve())
    return scn


def test_optimising_planners_stop_at_their_first_solution():
    """RRT* improves its path until its objective is satisfied, not at a first solution: without
    a cost threshold it spent the whole time limit and left none for the lazy check."""
    plan, busy = busy_seconds(lambda: plan_scenario(open_field(2), "ompl-rrtstar", seed=2,
                                                      time_limit=60))
    assert plan.success, plan.message
    assert busy < 30, busy  # about 2 s


# The fixed set: scenarios 8, 2, 20 as open fields, 30 s per run. Measured on a loaded 2-core
# machine: RRT 3/3, KPIECE1 3/3, RRT* 2/3, BIT* 3/3, RRTConnect 3/3, each in 1-7 s. On the full
# scenarios (10 obstacles) 8, 2, 20, 21 only RRTConnect solves any within 30 s (2/4), which the
# fixture above requires of scenario 8; the others none (docs/baselines.md).
OPEN_SEEDS = (8, 2, 20)
REQUIRED_OPEN = {"ompl-rrt": 2, "ompl-rrtconnect": 2, "ompl-rrtstar": 1, "ompl-bitstar": 2,
                 "ompl-kpiece": 2}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(OMPL_PLANNERS))
def test_every_ompl_planner_solves_its_share_and_passes_the_recheck(name, tmp_path):
    solved = 0
    for seed in OPEN_SEEDS:
        plan = plan_scenario(open_field(seed), name, seed=seed, time_limit=30)
        plan.write(tmp_path / "plan.json")
        if plan.success:
            assert recheck_plan(json.loads((tmp_path / "plan.json").read_text())) == [], seed
            solved += 1
        else:  # OMPL validates edges by sampling; our exact swept check may refuse its path
            assert any(why in plan.message for why in ("time limit", "no path", "on a path edge"))
    assert solved >= REQUIRED_OPEN[name], f"{name}: {solved}/{len(OPEN_SEEDS)} solved"
