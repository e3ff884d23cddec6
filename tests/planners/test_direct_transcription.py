"""The Direct Transcription baseline (CasADi/IPOPT): a re-checked plan, failures with reasons."""

from __future__ import annotations

import json

import numpy as np
import pytest
from recheck import recheck_plan

from mcdpr_gym.scenario import scenario_from_seed
from planners.baselines.direct_transcription import _Constraints, _headings
from planners.collaborative import plan_scenario

pytest.importorskip("casadi", reason="the optional 'baselines' extra (casadi) is not installed "
                                     "(pip install -e \".[baselines]\")")


@pytest.mark.parametrize("seed", [1, 2])
def test_direct_transcription_plans_an_easy_scenario_that_passes_the_recheck(tmp_path, seed):
    """Scenario 8 with two planner seeds. The NLP is local: its answer follows its warm start,
    the RRT's path. With planner seed 8 (this test's seed until the RRT's edge room changed that
    path) IPOPT now ends without a plan (bases with no feasible end-effector at one waypoint at
    0.02 m of room, no convergence in 120 s at 0.005 m); seeds 1 and 2 plan it at 0, 0.005 and
    0.02 m (measured when the room came in)."""
    plan = plan_scenario(scenario_from_seed(8), "direct-transcription", seed=seed,
                         time_limit=120)
    assert plan.success, plan.message
    assert plan.stats["sampler"] == "direct-transcription"
    plan.write(tmp_path / "plan.json")
    assert recheck_plan(json.loads((tmp_path / "plan.json").read_text())) == []


def test_constraint_bounds_broadcast_and_headings_follow_travel():
    import casadi as ca

    x = ca.SX.sym("x", 3)
    g = _Constraints()
    g.bounded(0.0, x, [1.0, 2.0, 3.0])
    g.eq(x[0], 5.0)
    g.geq(x[1], -1.0)
    assert g.lo == [0.0, 0.0, 0.0, 5.0, -1.0] and g.hi[:4] == [1.0, 2.0, 3.0, 5.0]
    assert g.hi[4] == np.inf
    M = np.zeros((3, 4, 2))
    M[1, 0] = [1.0, 0.0]
    M[2, 0] = [1.0, 1.0]
    h = _headings(M, np.full(4, 0.3))
    assert np.allclose(h[:, 0], [0.3, 0.0, np.pi / 2]) and np.allclose(h[:, 1:], 0.3)


@pytest.mark.slow
def test_straight_line_guess_also_reaches_the_goal_on_an_easy_scenario():
    from planners.baselines.direct_transcription import DirectTranscriptionPlanner, DTSampler
    from planners.validity import Checker

    scn = scenario_from_seed(8)
    preset = scn.resolve()
    planner = DirectTranscriptionPlanner(Checker(scn, preset), preset, DTSampler(),
                                         guess="straight")
    res = planner.solve(np.random.default_rng(0), 120.0)
    assert res.success, res.message
    final = res.tree.pos[res.path[-1]]
    assert np.allclose(final, scn.bases_goal)
