"""Configuration: the paper preset, overrides, and a clear message for every bad value."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from mcdpr_gym.config import (
    PARAM_FIELDS,
    ConstraintConfig,
    PlannerConfig,
    RobotConfig,
    SceneConfig,
    get_preset,
)


def test_paper_preset_has_table_1_values():
    p = get_preset("paper")
    c = p.constraints
    assert (c.L_m, c.beta_max_deg, c.L_c, c.l_min, c.l_max) == (0.38, 90.0, 0.05, 0.5, 4.0)
    assert p.robot.base_radius == 0.2 and p.robot.ee_mass == 0.4
    assert (p.planner.r_c, p.planner.r_gc, p.planner.eta, p.planner.dt) == (0.5, 0.3, 0.2, 0.2)
    assert math.isclose(c.beta_max, math.pi / 2)


def test_params_round_trip_and_override():
    p = get_preset()
    params = p.to_params()
    assert set(params) == set(PARAM_FIELDS)
    assert p.with_params(params).to_params() == params
    q = p.with_params({"t_max": 40.0, "exit_heights": [0.2, 1.2], "L_c": 0.1})
    assert q.robot.t_max == 40.0 and q.robot.exit_heights == (0.2, 1.2)
    assert q.constraints.L_c == 0.1 and p.robot.t_max == 60.0  # the original is untouched


def test_unknown_param_is_named():
    with pytest.raises(ValueError, match=r"params\.speed: unknown parameter"):
        get_preset().with_params({"speed": 1.0})


@pytest.mark.parametrize("params", [[("t_max", 40.0)], "t_max=40", None])
def test_params_that_are_not_a_dict_are_a_value_error(params):
    with pytest.raises(ValueError, match=r"params = \w+: expected a dict"):  # was AttributeError
        get_preset().with_params(params)


def test_unknown_preset_lists_known_ones():
    with pytest.raises(ValueError, match="unknown; expected one of paper"):
        get_preset("nope")


@pytest.mark.parametrize("cls,kwargs,message", [
    (RobotConfig, {"base_radius": -0.1}, r"RobotConfig\.base_radius = -0\.1: expected .*\(0\.0"),
    (RobotConfig, {"base_radius": float("nan")}, r"base_radius = nan: expected a finite"),
    (RobotConfig, {"t_min": 60.0, "t_max": 5.0}, r"t_min = 60\.0, t_max = 5\.0: expected"),
    (RobotConfig, {"t_min": 5.0, "t_max": 5.0}, r"expected 0 <= t_min < t_max"),
    (RobotConfig, {"exit_heights": (1.5, 0.3)}, r"exit_heights = \[1\.5, 0\.3\]: expected 0 < h1"),
    (RobotConfig, {"exit_heights": (0.3,)}, r"exit_heights: expected shape \(2,\)"),
    (RobotConfig, {"ee_mass": 0.0}, r"ee_mass = 0\.0: expected"),
    (RobotConfig, {"ee_size": -1.0}, r"ee_size = -1\.0"),
    (RobotConfig, {"com_offset": (0.5, 0.0, 0.36)}, r"com_offset .* inside the support"),
    (RobotConfig, {"wheel_contacts": ((0.15, 0), (-0.08, -0.16), (-0.08, 0.16))},
     r"counter-clockwise"),
    (RobotConfig, {"ee_anchors": ((0, 0, 0),) * 7}, r"ee_anchors: expected shape \(8, 3\)"),
    (RobotConfig, {"base_mass": "heavy"}, r"base_mass = 'heavy': expected a number"),
    (ConstraintConfig, {"l_min": 4.0, "l_max": 0.5}, r"l_min = 4\.0, l_max = 0\.5"),
    (ConstraintConfig, {"beta_max_deg": 200.0}, r"beta_max_deg = 200\.0: expected .*180"),
    (ConstraintConfig, {"L_c": -0.01}, r"L_c = -0\.01"),
    (PlannerConfig, {"eta": 0.0}, r"PlannerConfig\.eta = 0\.0"),
    (PlannerConfig, {"grid_step": 1e-9}, r"grid_step = 1e-09: expected a value in \[0\.05, inf\]"),
    (PlannerConfig, {"dt": 1000.0}, r"dt = 1000\.0: expected a value in \(0\.0, 2\.0\]"),
    (PlannerConfig, {"goal_bias": 1.5}, r"goal_bias = 1\.5: expected a value in \[0\.0, 1\.0\]"),
    (PlannerConfig, {"partial_steps": 2}, r"partial_steps = 2: expected 0 \(off\) or 1 \(on\)"),
    (PlannerConfig, {"partial_steps": True}, r"partial_steps = True: expected 0 \(off\) or 1"),
    (PlannerConfig, {"partial_steps": 0.5}, r"partial_steps = 0\.5: expected 0 \(off\) or 1"),
    (PlannerConfig, {"restart_after": -1}, r"restart_after = -1: expected an integer number"),
    (PlannerConfig, {"restart_after": 1e4}, r"restart_after = 10000\.0: expected an integer"),
    (PlannerConfig, {"restart_after": True}, r"restart_after = True: expected an integer"),
    (SceneConfig, {"arena": (0, 0, -1, 8)}, r"arena = .* xmin < xmax"),
    (SceneConfig, {"n_obstacles": 0}, r"n_obstacles = 0: expected an integer"),
    (SceneConfig, {"obstacle_radius": float("inf")}, r"obstacle_radius = inf"),
])
def test_bad_values_name_field_and_range(cls, kwargs, message):
    with pytest.raises(ValueError, match=message):
        cls(**kwargs)


def test_configs_are_frozen():
    r = RobotConfig()
    with pytest.raises(AttributeError):
        r.t_max = 1.0  # type: ignore[misc]
    assert replace(r, t_max=70.0).t_max == 70.0


def test_default_anchors_are_cube_corners_on_each_base_side():
    r = RobotConfig()
    b = r.anchors
    assert b.shape == (8, 3) and abs(b).max() == 0.05
    assert (b[0] == [-0.05, -0.05, -0.05]).all() and (b[5] == [0.05, 0.05, 0.05]).all()
    assert (RobotConfig(ee_size=0.0).anchors == 0).all()  # point end-effector
