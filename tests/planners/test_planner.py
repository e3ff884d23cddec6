"""The collaborative planner end to end: success, independent re-check, determinism, limits."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from conftest import busy_seconds
from recheck import recheck_plan

from mcdpr_gym.config import get_preset
from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.plan import plan_params, plan_problems, read_plan
from mcdpr_gym.scenario import Scenario, scenario_from_seed
from planners.collaborative import PLANNERS, PlanOptions, clearance_preset, plan_scenario

EASY_SEEDS = (8, 2)  # seconds each on this machine; more seeds run in the slow suite


@pytest.fixture(scope="module")
def easy_plans(tmp_path_factory):
    out = {}
    for seed in EASY_SEEDS:
        plan = plan_scenario(scenario_from_seed(seed), "adaptive-rrt", seed=seed, time_limit=30)
        path = tmp_path_factory.mktemp("plans") / f"plan_{seed}.json"
        plan.write(path)
        out[seed] = (plan, path)
    return out


def test_easy_scenarios_are_solved_and_pass_the_independent_recheck(easy_plans):
    for seed, (plan, path) in easy_plans.items():
        assert plan.success, (seed, plan.message)
        problems = recheck_plan(json.loads(path.read_text()))
        assert problems == [], (seed, problems[:5])


def test_trajectory_starts_and_ends_at_rest_at_start_and_goal(easy_plans):
    for plan, _ in easy_plans.values():
        tr, scn = plan.trajectory, plan.scenario
        assert np.allclose(tr["bases"][0, :, :2], scn.bases_start[:, :2], atol=1e-9)
        assert np.allclose(tr["bases"][-1, :, :2], scn.bases_goal, atol=1e-9)
        assert np.allclose(tr["ee"][0], scn.ee_start) and np.allclose(tr["ee"][-1], scn.ee_goal)
        # v = a = 0 at both ends is checked on the splines in test_smoothing.py and on the
        # sampled trajectory by the independent re-check (recheck.py, "at rest" test)
        assert np.allclose(tr["wheel_speeds"][[0, -1]], 0.0, atol=1e-6)


def test_waypoint_headings_are_the_trajectorys_at_the_waypoint_times(easy_plans):
    # the trajectory's heading at a waypoint's time, linearly interpolated between its 0.1 s
    # samples (error ~1e-3 rad); the nearest later sample lags by up to a sample (~0.1 rad)
    for seed, (plan, _) in easy_plans.items():
        w, tr = plan.waypoints, plan.trajectory
        th = np.unwrap(tr["bases"][..., 2], axis=0)
        at = np.stack([np.interp(w["t"], tr["t"], th[:, j]) for j in range(4)], axis=1)
        gap = np.angle(np.exp(1j * (w["bases"][..., 2] - at)))
        assert np.abs(gap).max() < 0.01, seed


def test_waypoint_tensions_keep_the_tip_margin_and_hold_the_end_effector(easy_plans):
    for seed, (plan, _) in easy_plans.items():
        w, robot = plan.waypoints, plan_params(plan.scenario, plan.params).robot
        cs = cable_state(w["bases"], w["ee"], robot)
        t = w["tensions"]
        moments = cs.c0 + np.einsum("qjnk,qjk->qjn", cs.C, t.reshape(-1, 4, 2))
        assert moments.max() <= -plan.params["tip_margin"] + 1e-6, seed
        wrench = np.einsum("qcx,qc->qx", cs.u, t) + robot.ee_weight  # the cables and gravity
        assert np.abs(wrench).max() < 1e-6, seed
        assert t.min() >= robot.t_min - 1e-9 and t.max() <= robot.t_max + 1e-9


def test_arrived_bases_stay_at_their_goal(easy_plans):
    for plan, _ in easy_plans.values():
        b, goal = plan.waypoints["bases"][..., :2], plan.scenario.bases_goal
        for j in range(4):
            at = np.flatnonzero(np.linalg.norm(b[:, j] - goal[j], axis=-1) < 1e-12)
            assert at.size and np.all(np.diff(at) == 1) and at[-1] == len(b) - 1


def test_plan_file_round_trip(easy_plans):
    for plan, path in easy_plans.values():
        back = read_plan(path)
        assert back.success == plan.success and back.planner == "adaptive-rrt"
        assert np.array_equal(back.trajectory["bases"], plan.trajectory["bases"])
        assert back.stats["nodes"] == plan.stats["nodes"]


def test_same_seed_same_file_byte_for_byte(tmp_path):
    scn = scenario_from_seed(8)
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    plan_scenario(scn, "adaptive-rrt", seed=3, time_limit=30).write(a)
    plan_scenario(scn, "adaptive-rrt", seed=3, time_limit=30).write(b)
    assert a.read_bytes() == b.read_bytes()
    c = tmp_path / "c.json"
    plan_scenario(scn, "adaptive-rrt", seed=4, time_limit=30).write(c)
    assert c.read_bytes() != a.read_bytes()


@pytest.mark.parametrize("limit", [0.3, 2.0])
def test_time_limit_is_respected(limit):
    scn = scenario_from_seed(5)  # a hard one: takes longer than these limits
    plan, busy = busy_seconds(lambda: plan_scenario(scn, "goal-bias-rrt", seed=0,
                                                      time_limit=limit))
    assert busy <= limit * 1.1 + 0.05, busy
    if not plan.success:
        assert "time limit" in plan.message


# (scenario, seed) runs of goal-bias-rrt that a work budget of 30000 RRT iterations makes
# independent of the machine's load; measured: all three solved (516, 14108, 15317 iterations)
GOAL_BIAS_RUNS = ((8, 0), (28, 0), (21, 2))


def test_goal_bias_variant_and_greedy_end_effector_share_the_pipeline():
    solved = 0
    for scn, seed in GOAL_BIAS_RUNS:
        plan = plan_scenario(scenario_from_seed(scn), "goal-bias-rrt", seed=seed,
                             time_limit=300, max_iterations=30000,
                             options=PlanOptions(ee_mode="greedy"))
        assert plan.stats["sampler"] == "goal-bias"
        if plan.success:
            assert recheck_plan(plan.to_dict()) == [], (scn, seed)
            solved += 1
    assert solved >= 2, f"{solved}/{len(GOAL_BIAS_RUNS)} solved"  # slack for changes of the RRT


def test_bad_input_raises_value_error():
    scn = scenario_from_seed(8)
    with pytest.raises(ValueError, match="planner 'rrt-x': unknown; expected one of"):
        plan_scenario(scn, "rrt-x")
    with pytest.raises(ValueError, match="time_limit"):
        plan_scenario(scn, time_limit=0)
    with pytest.raises(ValueError, match="ee_mode"):
        PlanOptions(ee_mode="best")
    assert {"adaptive-rrt", "goal-bias-rrt", "ompl-rrtconnect"} <= set(PLANNERS)
    with pytest.raises(ValueError, match="takes no custom sampler"):
        plan_scenario(scn, "ompl-rrt", sampler=object())


@pytest.mark.parametrize("kwargs,field", [
    ({"seed": "a"}, "seed = 'a'"), ({"seed": -1}, "seed = -1"), ({"seed": 1.5}, "seed = 1.5"),
    ({"time_limit": "5"}, "time_limit = '5'"), ({"max_iterations": 0}, "max_iterations = 0"),
    ({"max_iterations": 2.5}, "max_iterations = 2.5"),
    ({"seed": 2**64}, f"seed = {2**64}"),  # a plan file keeps 64 bits
])
def test_bad_arguments_of_plan_scenario_name_the_field(kwargs, field):
    """Each was a TypeError, numpy's unnamed "expected non-negative integer", or accepted (a
    work budget of 0 or 2.5 iterations) instead of a ValueError naming the argument."""
    with pytest.raises(ValueError, match=re.escape(field)):
        plan_scenario(scenario_from_seed(8), **{"time_limit": 1.0, **kwargs})


def test_the_largest_seed_gives_a_plan_file_that_reads_back(tmp_path):
    """The seed range of plan_scenario is the plan file's: 2^70 was planned and written, and
    the file then refused by read_plan (mcdpr plot)."""
    from mcdpr_gym.plan import MAX_SEED

    plan = plan_scenario(scenario_from_seed(8), seed=MAX_SEED, time_limit=1e-3)
    plan.write(tmp_path / "p.json")
    assert read_plan(tmp_path / "p.json").seed == MAX_SEED


def test_a_scenario_that_is_none_or_a_dp_without_candidates_is_a_value_error():
    """An AttributeError before; a DP with no candidate cell per waypoint planned on and
    could never succeed."""
    for bad in (None, 3, "scenario.json"):
        with pytest.raises(ValueError, match=r"scenario = .*: expected a Scenario"):
            plan_scenario(bad, time_limit=1.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="ee_candidates = 0"):
        PlanOptions(ee_candidates=0)


# Scenarios 20-29 at 30 s each: required share solved. Measured on a loaded 2-core machine:
# adaptive-rrt 9/10, goal-bias-rrt 4/10 (the paper's point: adaptive sampling solves more).
SHARE_SEEDS = range(20, 30)
REQUIRED_SOLVED = {"adaptive-rrt": 7, "goal-bias-rrt": 2}


@pytest.mark.slow
@pytest.mark.parametrize("planner", sorted(REQUIRED_SOLVED))
def test_a_stated_share_of_scenarios_is_solved_and_rechecks(planner):
    solved = 0
    for seed in SHARE_SEEDS:
        plan = plan_scenario(scenario_from_seed(seed), planner, seed=seed, time_limit=30)
        if plan.success:
            assert recheck_plan(plan.to_dict()) == [], seed
            solved += 1
        else:
            assert plan.message
    assert solved >= REQUIRED_SOLVED[planner], f"{planner}: {solved}/{len(SHARE_SEEDS)} solved"


def test_a_waypoint_without_a_cell_keeping_all_slack_gets_one_with_half():
    """Seed 61019's first tree has a waypoint (40) where no end-effector cell keeps the whole
    slack at the smoothed headings: with the fallback (half the eq. 5–6 slack there) the first
    attempt succeeds and the plan passes the independent re-check; without it, that attempt
    fails."""
    scn = scenario_from_seed(61019)
    plan = plan_scenario(scn, seed=61019, time_limit=60.0, max_iterations=100_000)
    assert plan.success and plan.stats["attempts"] == 1
    assert recheck_plan(plan.to_dict()) == []
    strict = plan_scenario(scn, seed=61019, time_limit=60.0, max_iterations=100_000,
                           options=PlanOptions(fallback_slack=1.0))
    assert strict.stats["attempts"] > 1
    assert strict.stats["failed_attempts"][0].startswith("end-effector: no feasible")
    with pytest.raises(ValueError, match="fallback_slack"):
        PlanOptions(fallback_slack=1.5)


def test_the_clearance_never_lets_the_bases_overlap_and_the_exact_preset_keeps_eq2():
    # a start pair 0.405 m apart leaves no room for any share of the 0.03 m clearance; the
    # search then keeps the bases' contact distance 2 r_m = 0.40 m, not the paper's 0.38 m
    scn = scenario_from_seed(2)
    doc = scn.to_dict()
    doc["bases_start"][1][:2] = [doc["bases_start"][0][0] + 0.405, doc["bases_start"][0][1]]
    tight = Scenario.from_dict(doc)
    paper, exact = get_preset("paper"), get_preset("paper-exact")
    used = clearance_preset(tight, paper)
    assert used.constraints.L_m == pytest.approx(0.40)
    assert used.robot.base_radius == pytest.approx(paper.robot.base_radius)
    assert clearance_preset(tight, exact).constraints.L_m == pytest.approx(0.38)
    roomy = clearance_preset(scn, paper)  # the generated scenario: the whole clearance
    assert roomy.constraints.L_m == pytest.approx(0.38 + 2 * 0.03)
    assert roomy.robot.base_radius == pytest.approx(0.2 + 0.03)


def test_the_plan_records_the_clearance_and_separation_it_used(easy_plans):
    for plan, _ in easy_plans.values():
        assert plan.stats["clearance_used"] == pytest.approx(plan.params["clearance"])
        assert plan.stats["base_separation_used"] == pytest.approx(
            plan.params["L_m"] + 2 * plan.params["clearance"])


def _tampered(path, change):
    doc = json.loads(path.read_text())
    change(doc["trajectory"], doc["scenario"])
    out = path.with_name("tampered.json")
    out.write_text(json.dumps(doc))
    return out


def _faster(tr, scn):
    tr["t"] = [t / 5 for t in tr["t"]]


def _ee_into_obstacle(tr, scn):
    mid = len(tr["t"]) // 2
    x, y, _, h = scn["obstacles"][scn["target_obstacle"]]
    tr["ee"][mid] = [x, y, 0.5 * h]


def _sideways(tr, scn):
    for row in tr["bases"]:
        row[0][2] += np.pi / 2


def _truncated(tr, scn):
    half = len(tr["t"]) // 2
    for key in tr:
        tr[key] = tr[key][:half]


@pytest.mark.parametrize("change,needle", [
    (_faster, r"max_base_speed = 0\.4 exceeded by"),
    (_ee_into_obstacle, r"breaks eq\. 5"),
    (_sideways, r"base 0's axle moves sideways"),
    (_truncated, r"goal bases .* from the scenario's"),
])
def test_verify_finds_a_trajectory_too_fast_in_an_obstacle_sideways_or_short(easy_plans,
                                                                           change, needle):
    _, path = easy_plans[2]
    assert plan_problems(read_plan(path)) == []  # the plan itself passes every check
    problems = plan_problems(read_plan(_tampered(path, change)))
    assert any(re.search(needle, p) for p in problems), problems
