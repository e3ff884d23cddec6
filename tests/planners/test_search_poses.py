"""The end-effector search checks its cells at the poses the timed trajectory passes.

The bases' headings follow the trailer model of :mod:`planners.timing` (the column ahead of the
axle), not the spline's tangent: on paper scenarios the two differ by 3–9° at the median
waypoint and by up to 93°, and eq. 7 depends on the heading (tipping). A cell chosen at the
tangent headings then broke eq. 7 on the driven trajectory, and the attempt was lost
(docs/planner.md, "Search poses").
"""

from __future__ import annotations

import numpy as np

import planners.collaborative as collaborative
from mcdpr_gym.config import get_preset
from mcdpr_gym.scenario import scenario_from_seed
from planners.timing import path_poses, timed_trajectory


def _zigzag() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A short path of four bases that turn (knot times [s], columns [m], start headings)."""
    rng = np.random.default_rng(5)
    start = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    steps = rng.uniform(-0.15, 0.15, size=(12, 4, 2)) + np.array([0.06, 0.03])
    xy = np.concatenate([start[None], start[None] + np.cumsum(steps, axis=0)])
    return np.arange(len(xy)) * 0.2, xy, np.array([0.3, -0.2, 1.0, 2.5])


def test_path_poses_are_the_timed_trajectorys_poses():
    t, xy, theta0 = _zigzag()
    robot = get_preset("paper").robot
    traj = timed_trajectory(t, xy, np.tile([1.0, 1.0, 0.5], (len(t), 1)), theta0, robot, 0.1)
    poses = path_poses(t, xy, theta0, robot, traj.s)
    np.testing.assert_allclose(poses, traj.bases, atol=1e-9)
    at_knots = path_poses(t, xy, theta0, robot, t)
    np.testing.assert_allclose(at_knots[..., :2], xy, atol=1e-9)
    np.testing.assert_allclose(at_knots[..., 2], traj.waypoint_theta, atol=1e-9)
    tangent = np.arctan2(*np.diff(xy, axis=0)[..., ::-1].transpose(2, 0, 1))
    assert np.abs(np.angle(np.exp(1j * (at_knots[1:, :, 2] - tangent)))).max() > 0.05


def test_search_poses_are_the_plans_waypoint_poses(monkeypatch):
    searched = []

    def spy(checker, bases, options, **kwargs):
        searched.append(bases.copy())
        return ee_path(checker, bases, options, **kwargs)

    ee_path = collaborative.ee_path
    monkeypatch.setattr(collaborative, "ee_path", spy)
    plan = collaborative.plan_scenario(scenario_from_seed(1), seed=1, time_limit=60,
                                       max_iterations=100_000)
    assert plan.success, plan.message
    assert plan.stats["repair_rounds"] == 0  # the last attempt's knots are its search's
    np.testing.assert_allclose(searched[-1], plan.waypoints["bases"], atol=1e-9)


def test_the_knots_the_repair_inserts_get_cells_at_the_new_paths_poses(monkeypatch):
    t, xy, theta0 = _zigzag()
    scn = scenario_from_seed(1)
    preset = collaborative.with_margins(scn.resolve(), collaborative.PlanOptions())
    checker = collaborative.planning_checker(scn, preset, collaborative.PlanOptions())
    ee = np.tile([1.0, 1.0, 0.5], (len(t), 1))
    seg = np.array([2, 7, 8])
    _, new_xy = collaborative.insert_midpoints(t, xy, seg)
    new_t, new_ee = collaborative.insert_midpoints(t, ee, seg)
    asked = []

    def spy(checker, bases, p, step, around=None):
        asked.append((bases.copy(), around.copy()))
        return p

    monkeypatch.setattr(collaborative, "near_point", spy)
    collaborative._replace_inserted_ee(checker, new_t, new_xy, new_ee, seg, theta0)
    knots = np.array([3, 9, 11])  # the midpoints of segments 2, 7 and 8 in the new path
    np.testing.assert_allclose(new_xy[knots], 0.5 * (xy[seg] + xy[seg + 1]), atol=1e-12)
    robot, dt = get_preset("paper").robot, new_t[1] - new_t[0]
    poses = path_poses(new_t, new_xy, theta0, robot, new_t[knots])
    np.testing.assert_allclose(np.array([b for b, _ in asked]), poses, atol=1e-9)  # in order
    # and half a segment to either side: the repair is for what happens between the knots
    half = path_poses(new_t, new_xy, theta0, robot,
                      (new_t[knots][:, None] + np.array([-0.5, 0.0, 0.5]) * dt).ravel())
    np.testing.assert_allclose(np.array([a for _, a in asked]),
                               half.reshape(3, 3, 4, 3)[:, [0, 2]], atol=1e-9)
