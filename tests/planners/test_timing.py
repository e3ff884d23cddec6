"""Plans timed within the robot's motion limits (planners.timing, issue 13)."""

from __future__ import annotations

import importlib.util
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mcdpr_gym.config import MOTION_LIMIT_BOUNDS, RobotConfig, get_preset
from mcdpr_gym.envs.backends import axle_offset
from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.model.tipping import inertial_tipping_moments, tipping_moments
from mcdpr_gym.scenario import scenario_from_seed
from planners.collaborative import plan_scenario
from planners.timing import limit_violations, timed_trajectory

_spec = importlib.util.spec_from_file_location("recheck", Path(__file__).with_name("recheck.py"))
assert _spec is not None and _spec.loader is not None
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)

SEEDS = (3, 5, 8)  # fixed scenarios; at least two of the three must be solved


@pytest.fixture(scope="module")
def plans():
    return {seed: plan_scenario(scenario_from_seed(seed), "adaptive-rrt", seed=0,
                                time_limit=30.0) for seed in SEEDS}


def test_successful_plans_stay_within_every_limit_by_the_independent_recheck(plans, tmp_path):
    solved = [p for p in plans.values() if p.success]
    assert len(solved) >= 2, [p.message for p in plans.values()]
    for plan in solved:
        path = tmp_path / "plan.json"
        plan.write(path)
        doc = json.loads(path.read_text())
        for key in R.LIMIT_KEYS:  # the limits it was timed with are in the file
            assert doc["params"][key] == getattr(get_preset("paper").robot, key)
        assert R.recheck_plan(doc) == []


def test_the_recheck_catches_a_plan_timed_for_a_faster_robot(plans, tmp_path):
    plan = next(p for p in plans.values() if p.success)
    path = tmp_path / "plan.json"
    plan.write(path)
    doc = json.loads(path.read_text())
    for key, msg in (("max_base_accel", "acceleration"), ("max_turn_rate", "turn rate"),
                     ("max_cable_speed", "rate"), ("max_ee_speed", "speed")):
        tight = json.loads(json.dumps(doc))
        tight["params"][key] = 0.3 * doc["params"][key]
        errs = R.recheck_plan(tight)
        assert any(msg in e and f"params.{key}" in e for e in errs), (key, errs[:3])


def test_plans_start_and_end_at_rest_and_pass_their_waypoints(plans):
    for plan in (p for p in plans.values() if p.success):
        tr, way = plan.trajectory, plan.waypoints
        assert tr["t"][0] == 0.0
        for k in (0, -1):
            assert np.all(np.abs(np.asarray(tr["wheel_speeds"])[k]) < 1e-9)
        assert np.all(np.diff(way["t"]) > 0) and way["t"][-1] == pytest.approx(tr["t"][-1])


def test_tighter_limits_take_longer_and_still_pass(tmp_path):
    scn = scenario_from_seed(3)
    preset = scn.resolve()
    slow = preset.with_params({"max_base_speed": 0.2, "max_base_accel": 0.15,
                               "max_turn_rate": 0.75, "max_ee_speed": 0.2,
                               "max_cable_speed": 0.25})
    fast_plan = plan_scenario(scn, seed=0, time_limit=30.0, preset=preset)
    slow_plan = plan_scenario(scn, seed=0, time_limit=30.0, preset=slow)
    assert fast_plan.success and slow_plan.success, (fast_plan.message, slow_plan.message)
    assert slow_plan.duration > 1.3 * fast_plan.duration
    slow_plan.write(tmp_path / "slow.json")
    assert R.recheck_file(tmp_path / "slow.json") == []


@pytest.mark.parametrize("name", sorted(MOTION_LIMIT_BOUNDS))
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf, 1e3, "0.3", True])
def test_bad_limits_name_the_field(name, value):
    with pytest.raises(ValueError, match=f"RobotConfig.{name}"):
        RobotConfig(**{name: value})


def test_limits_within_the_sanity_bounds_are_accepted():
    for name, bound in MOTION_LIMIT_BOUNDS.items():
        assert getattr(RobotConfig(**{name: bound}), name) == bound


def test_the_timed_trajectory_respects_its_own_limits_and_the_nonholonomic_axle():
    robot = get_preset("paper").robot
    t_way = np.arange(6) * 0.2
    xy = np.stack([np.linspace(0.0, 1.0, 6), 0.3 * np.sin(np.linspace(0.0, 3.0, 6))], axis=1)
    bases = np.stack([xy + [2.0 * j, 0.0] for j in range(4)], axis=1)
    ee = np.column_stack([np.linspace(3.0, 3.5, 6), np.full(6, 4.0), np.full(6, 0.8)])
    theta0 = np.array([0.0, 1.0, -1.0, 2.5])  # headings off the direction of travel
    tr = timed_trajectory(t_way, bases, ee, theta0, robot, 0.02)
    assert limit_violations(tr, robot) == {}
    np.testing.assert_allclose(tr.bases[0, :, 2], theta0)
    np.testing.assert_allclose(tr.bases[-1, :, :2], bases[-1], atol=1e-12)
    # the axle (d behind the column) moves along the heading only: no sideways velocity
    d = axle_offset(robot)
    th = tr.bases[..., 2]
    h, n = np.stack([np.cos(th), np.sin(th)], -1), np.stack([-np.sin(th), np.cos(th)], -1)
    axle_vel = tr.base_vel - d * tr.turn_rate[..., None] * n
    assert np.abs(np.sum(axle_vel * n, axis=-1)).max() < 1e-3
    assert np.sum(axle_vel * h, axis=-1).max() > 0.1  # and it does move
    # faster limits, shorter motion; slower, longer
    quick = replace(robot, max_base_speed=0.8, max_base_accel=0.6, max_turn_rate=3.0,
                    max_turn_accel=6.0, max_wheel_speed=24.0, max_ee_speed=0.8,
                    max_ee_accel=1.0, max_cable_speed=1.0)
    assert timed_trajectory(t_way, bases, ee, theta0, quick, 0.02).t[-1] < tr.t[-1]


def test_inertial_tipping_term_against_first_principles():
    """A base at the origin, heading +x, pulled backwards by its lower cable (horizontal), and
    accelerating forward: about its rear edge (driven wheels, x = −0.08 m) the moment is
    ``−W · 0.08 + T h_1 + m_b a h_g``, which is zero at ``a* = (W · 0.08 − T h_1) / (m_b h_g)``."""
    robot = get_preset("paper").robot
    h1, hg = robot.exit_heights[0], robot.com_offset[2]
    lever = -robot.contacts[1, 0]  # COM to rear edge [m]
    bases = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 3.0, 0.0], [0.0, 3.0, 0.0]])
    b00 = robot.anchors[0]
    P = np.array([-1.0, 0.0, h1]) - b00  # anchor B_00 one metre straight behind A_00
    cs = cable_state(bases, P, robot)
    np.testing.assert_allclose(cs.u[0], [1.0, 0.0, 0.0], atol=1e-12)  # from B to A
    T = 20.0
    t = np.zeros(8)
    t[0] = T
    rear = 1  # edge C_2 → C_3 (left wheel to right wheel)
    a_star = (robot.base_weight * lever - T * h1) / (robot.base_mass * hg)
    for a in (0.0, 0.5 * a_star, a_star, 1.5 * a_star):
        acc = np.zeros((4, 2))
        acc[0, 0] = a
        m = tipping_moments(cs.c0 + inertial_tipping_moments(bases, acc, robot), cs.C, t)
        expected = -robot.base_weight * lever + T * h1 + robot.base_mass * a * hg
        assert m[0, rear] == pytest.approx(expected, abs=1e-9)
    acc = np.zeros((4, 2))
    acc[0, 0] = a_star
    m = tipping_moments(cs.c0 + inertial_tipping_moments(bases, acc, robot), cs.C, t)
    assert m[0, rear] == pytest.approx(0.0, abs=1e-9)  # on the verge of tipping backwards
    # braking (a < 0) unloads the rear edge and loads the front ones
    acc[0, 0] = -a_star
    load = inertial_tipping_moments(bases, acc, robot)
    assert load[0, rear] < 0.0 and load[0, 0] > 0.0 and load[0, 2] > 0.0


def test_the_cube_keeps_clear_of_the_robots_own_columns(plans, tmp_path):
    from mcdpr_gym.model.constraints import column_clearance_margin
    from planners.validity import Checker

    plan = next(p for p in plans.values() if p.success)
    robot = get_preset("paper").robot
    bases = np.asarray(plan.waypoints["bases"])[1]
    # hand computation: cube centre 0.2 m from base 0's column axis, at mid height
    P = np.r_[bases[0, :2] + [0.2, 0.0], 0.9]
    m = column_clearance_margin(bases, P, robot, 0.05)
    assert m[0] == pytest.approx(0.2 - 0.05 - robot.column_radius - 0.05, abs=1e-12)
    # the checker refuses a cube at a column, and the independent re-check finds it
    checker = Checker(plan.scenario, plan.scenario.resolve())
    at_column = np.r_[bases[0, :2], 0.9]
    assert checker.ee_margins(bases, at_column)[0] < 0.0
    path = tmp_path / "plan.json"
    plan.write(path)
    doc = json.loads(path.read_text())
    k = len(doc["trajectory"]["t"]) // 2
    b0 = doc["trajectory"]["bases"][k][0]
    doc["trajectory"]["ee"][k] = [b0[0] + 0.03, b0[1], 0.9]
    assert any("column of base 0" in e for e in R.recheck_plan(doc))


def test_trailer_heading_kernel_equals_the_numpy_rk4(monkeypatch):
    """The compiled heading ODE gives the NumPy loop's headings bit for bit, on random paths
    (including sharp ones that swing the headings round)."""
    from planners.smoothing import fit_base_path
    from planners.timing import TrailerHeadings

    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 20.0, 9)
    for _ in range(6):
        xy = np.cumsum(rng.normal(scale=rng.choice([0.05, 1.0, 3.0]), size=(9, 4, 2)), axis=0)
        splines = [fit_base_path(t, xy[:, j]) for j in range(4)]
        theta0 = rng.uniform(-np.pi, np.pi, 4)
        monkeypatch.setenv("MCDPR_KERNELS", "numba")
        fast = TrailerHeadings(splines, theta0, 0.15, 0.0, 20.0).theta
        monkeypatch.setenv("MCDPR_KERNELS", "numpy")
        ref = TrailerHeadings(splines, theta0, 0.15, 0.0, 20.0).theta
        assert fast.tobytes() == ref.tobytes()
        assert np.ptp(ref) > 0.1  # the headings moved
