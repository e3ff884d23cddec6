"""Scenario generation, validation and the mcdpr-scenario/1 file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mcdpr_gym.scenario import (
    Scenario,
    load_scenario,
    save_scenario,
    scenario_from_seed,
    scenario_problems,
    validate_scenario,
)


@pytest.mark.parametrize("seed", range(25))
def test_generated_scenarios_are_valid_and_paper_like(seed, preset):
    scn = scenario_from_seed(seed)
    assert scenario_problems(scn) == []
    assert scn.obstacles.shape == (10, 4)
    assert np.all(scn.obstacles[:, 2] == 0.25) and np.all(scn.obstacles[:, 3] == 0.4)
    target = scn.obstacles[scn.target_obstacle]
    assert np.allclose(scn.bases_goal.mean(axis=0), target[:2])
    assert scn.ee_goal[2] - 0.5 * preset.robot.ee_size > target[3] + preset.constraints.L_c
    assert np.allclose(scn.ee_goal[:2], target[:2])


def test_same_seed_same_scenario_and_different_seeds_differ():
    a, b, c = scenario_from_seed(7), scenario_from_seed(7), scenario_from_seed(8)
    assert json.dumps(a.to_dict()) == json.dumps(b.to_dict())
    assert not np.allclose(a.obstacles, c.obstacles)


def test_straight_lines_are_usually_blocked(preset):
    """The field between start and goal is cluttered: most straight base paths hit an obstacle."""
    blocked = 0
    for seed in range(40):
        scn = scenario_from_seed(seed)
        clear = preset.robot.base_radius + scn.obstacles[:, 2]
        for j in range(4):
            s = np.linspace(0, 1, 200)[:, None]
            line = scn.bases_start[j, :2] * (1 - s) + scn.bases_goal[j] * s
            d = np.linalg.norm(line[:, None] - scn.obstacles[:, :2], axis=-1)
            blocked += bool(np.any(d < clear))
    assert blocked / 160 > 0.5


def test_file_round_trip(tmp_path):
    scn = scenario_from_seed(3)
    path = tmp_path / "s.json"
    save_scenario(path, scn)
    doc = json.loads(path.read_text())
    assert doc["schema"] == "mcdpr-scenario/1" and doc["seed"] == 3
    back = load_scenario(path)
    assert json.dumps(back.to_dict()) == json.dumps(scn.to_dict())
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary file left behind


def test_params_override_in_file_is_applied(tmp_path):
    doc = scenario_from_seed(1).to_dict()
    doc["params"] = {"L_c": 0.06}
    path = tmp_path / "s.json"
    path.write_text(json.dumps(doc))
    assert load_scenario(path).resolve().constraints.L_c == 0.06


def _with(**changes):
    doc = scenario_from_seed(2).to_dict()
    doc.update(changes)
    return Scenario.from_dict(doc)


def test_overlapping_obstacles_are_reported():
    doc = scenario_from_seed(2).to_dict()
    doc["obstacles"][1][:2] = [doc["obstacles"][0][0] + 0.1, doc["obstacles"][0][1]]
    with pytest.raises(ValueError, match=r"obstacles 0 and 1 overlap"):
        validate_scenario(Scenario.from_dict(doc))


def test_base_on_an_obstacle_names_base_obstacle_and_equation():
    doc = scenario_from_seed(2).to_dict()
    doc["obstacles"][0][:2] = doc["bases_start"][1][:2]
    doc["obstacles"][0][0] += 0.3
    problems = scenario_problems(Scenario.from_dict(doc))
    assert any(p.startswith("start: base 1 and obstacle 0 breaks eq. 3") for p in problems)


def test_base_outside_arena_is_reported():
    doc = scenario_from_seed(2).to_dict()
    doc["bases_goal"][2] = [20.0, 3.0]
    problems = scenario_problems(Scenario.from_dict(doc))
    assert any("goal: base 2 breaks eq. —" in p and "arena" in p for p in problems)


def test_infeasible_end_effector_is_reported():
    doc = scenario_from_seed(2).to_dict()
    doc["ee_start"][2] = 3.9  # far above the exit points: cables too long / no equilibrium
    problems = scenario_problems(Scenario.from_dict(doc))
    assert any("start: the end-effector position breaks eq. 7" in p for p in problems)


def test_bases_too_close_are_reported():
    doc = scenario_from_seed(2).to_dict()
    doc["bases_start"][1][:2] = [doc["bases_start"][0][0] + 0.2, doc["bases_start"][0][1]]
    problems = scenario_problems(Scenario.from_dict(doc))
    assert any("start: bases 0 and 1 breaks eq. 2" in p for p in problems)


def test_bases_that_overlap_are_reported_where_eq2_allows_them():
    # Table 1: L_m = 0.38 m < 2 r_m = 0.4 m; at 0.39 m eq. 2 holds but the disks intersect
    doc = scenario_from_seed(2).to_dict()
    doc["bases_goal"][1] = [doc["bases_goal"][0][0] + 0.39, doc["bases_goal"][0][1]]
    problems = scenario_problems(Scenario.from_dict(doc))
    assert not any("breaks eq. 2" in p for p in problems)
    assert any(p.startswith("goal: bases 0 and 1 overlap: centres 0.390 m apart") for p in problems)
    doc["bases_goal"][1][0] += 0.02  # 0.41 m: clear of each other
    assert not any("overlap" in p for p in scenario_problems(Scenario.from_dict(doc)))


@pytest.mark.parametrize("changes,message", [
    ({"arena": [0, 0, 10]}, r"scenario\.arena: expected shape \(4,\), got \(3,\)"),
    ({"obstacles": []}, r"scenario\.obstacles: expected at least one row of shape \(Q, 4\)"),
    ({"obstacles": [[1, 2, 3]]}, r"scenario\.obstacles: expected shape \(Q, 4\)"),
    ({"target_obstacle": 10}, r"target_obstacle = 10: expected an integer index in \[0, 9\]"),
    ({"bases_start": [[0, 0, 0]] * 3}, r"bases_start: expected shape \(4, 3\)"),
    ({"ee_start": [1, 2, float("nan")]}, r"ee_start: expected finite"),
    ({"schema": "other/1"}, r"schema = 'other/1'"),
    ({"colour": "red"}, r"unknown field\(s\) colour"),
    ({"params": {"t_min": -1}}, r"t_min = -1\.0"),
    ({"preset": "x"}, r"preset 'x': unknown"),
])
def test_malformed_documents_are_named(changes, message):
    with pytest.raises(ValueError, match=message):
        _with(**changes)


def test_missing_fields_and_bad_files(tmp_path):
    with pytest.raises(ValueError, match="missing field"):
        Scenario.from_dict({"arena": [0, 0, 1, 1]})
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match=r"bad\.json: not valid JSON"):
        load_scenario(bad)
    with pytest.raises(ValueError, match=r"missing\.json: cannot read"):
        load_scenario(tmp_path / "missing.json")


def test_seed_must_be_non_negative_integer():
    with pytest.raises(ValueError, match="seed = -1"):
        scenario_from_seed(-1)
    with pytest.raises(ValueError, match=r"seed = 18446744073709551616: expected an integer in"):
        scenario_from_seed(2**64)  # what a file keeps: 64 bits


@pytest.mark.parametrize("seed", [-5, 2**64])
def test_a_scenario_files_seed_is_within_what_a_file_keeps(seed):
    doc = scenario_from_seed(3).to_dict()
    doc["seed"] = seed
    with pytest.raises(ValueError, match=rf"scenario\.seed = {seed}: expected an integer in "):
        Scenario.from_dict(doc)
