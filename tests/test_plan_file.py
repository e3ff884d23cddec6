"""Plan files are validated on load (issue 18 item 13): the type of every field, finite and
bounded numbers, the scenario block as a scenario file, and (``verify``) the waypoints against
the constraints. ``mcdpr plot`` and ``mcdpr replay`` refuse a bad plan with exit 2 and one line
naming the file, unless ``--no-verify`` (the constraints only; types and numbers always)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mcdpr_gym.cli import main
from mcdpr_gym.config import get_preset
from mcdpr_gym.plan import Plan, plan_problems, read_plan
from mcdpr_gym.scenario import Scenario, scenario_from_seed


def standing_plan() -> dict[str, Any]:
    """A valid plan that stays at the start state of scenario 3 for one second, with the goal
    set to the start (every state satisfies the constraints, since a valid scenario's start
    state does)."""
    doc = scenario_from_seed(3).to_dict()
    doc["bases_goal"] = [b[:2] for b in doc["bases_start"]]
    doc["ee_goal"] = doc["ee_start"]
    scn = Scenario.from_dict(doc)
    bases, ee = np.stack([scn.bases_start] * 2), np.stack([scn.ee_start] * 2)
    t = np.array([0.0, 1.0])
    wp = {"t": t, "bases": bases, "ee": ee, "gamma_k": np.ones(2), "gamma_s": np.ones(2),
          "tensions": np.full((2, 8), 50.0)}
    plan = Plan(planner="adaptive-rrt", scenario=scn, params=get_preset().to_params(),
                success=True, seed=3, waypoints=wp, trajectory={"t": t, "bases": bases, "ee": ee})
    return plan.to_dict()


def _write(tmp_path: Path, doc: Any, name: str = "p.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc, allow_nan=True), encoding="utf-8")
    return path


def _changed(path: tuple, value: Any) -> dict[str, Any]:
    doc = standing_plan()
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return doc


def test_the_standing_plan_is_valid(tmp_path):
    path = _write(tmp_path, standing_plan())
    plan = read_plan(path, verify=True)
    assert plan.success is True and plan_problems(plan) == []


@pytest.mark.parametrize("path,value,needle", [
    (("success",), "false", "success"),
    (("success",), 0, "success"),
    (("planner",), 3, "planner"),
    (("message",), ["x"], "message"),
    (("seed",), "3", "seed"),
    (("stats",), [], "stats"),
    (("stats", "planning_time_s"), "1", "planning_time_s"),
    (("trajectory", "t", 1), float("nan"), "trajectory.t"),
    (("trajectory", "t", 1), float("inf"), "trajectory.t"),
    (("trajectory", "bases", 0, 0, 0), 1e308, "trajectory.bases"),
    (("trajectory", "ee", 1, 2), None, "trajectory.ee"),
    (("trajectory", "ee", 1, 2), "0.8", "trajectory.ee"),
    (("trajectory", "t", 1), 1e4, "trajectory.t"),  # longer than MAX_DURATION_S
    (("waypoints", "tensions", 0, 0), float("-inf"), "waypoints.tensions"),
    (("waypoints", "gamma_k", 0), True, "waypoints.gamma_k"),
    (("waypoints", "ee", 0, 0), 1e308, "waypoints.ee"),
    (("scenario", "obstacles", 0, 2), -1.0, "scenario.obstacles[0]"),
    (("scenario", "obstacles", 0, 3), 0.0, "scenario.obstacles[0]"),
    (("scenario", "arena"), [5.0, 0.0, 0.0, 5.0], "scenario.arena"),
    (("scenario", "bases_start", 0, 0), float("nan"), "scenario.bases_start"),
    (("params", "r_m"), "0.3", "params.r_m"),
    (("params", "t_max"), [1.0, 2.0], "params"),
])
def test_bad_fields_raise_naming_the_file_and_the_field(tmp_path, path, value, needle):
    doc = _changed(path, value)
    with pytest.raises(ValueError) as err:
        Plan.from_dict(doc)
    assert needle in str(err.value), str(err.value)
    file = _write(tmp_path, doc)  # NaN and Infinity are refused as JSON already
    with pytest.raises(ValueError) as err:
        read_plan(file)
    assert str(file) in str(err.value), str(err.value)
    assert needle in str(err.value) or "not a JSON number" in str(err.value), str(err.value)


def _into_obstacle() -> dict[str, Any]:
    """The standing plan with base 0 of waypoint 1 moved onto obstacle 0's centre."""
    doc = standing_plan()
    doc["waypoints"]["bases"][1][0][:2] = doc["scenario"]["obstacles"][0][:2]
    return doc


def test_verify_finds_a_waypoint_in_an_obstacle_and_an_invalid_scenario(tmp_path):
    file = _write(tmp_path, _into_obstacle())
    read_plan(file)  # the file itself is well formed
    with pytest.raises(ValueError, match=r"p\.json: waypoints\[1\]: base 0 and obstacle 0"):
        read_plan(file, verify=True)
    doc = standing_plan()
    doc["scenario"]["obstacles"][1][:2] = doc["scenario"]["obstacles"][0][:2]  # overlap
    with pytest.raises(ValueError, match=r"p\.json: scenario: obstacles 0 and 1 overlap"):
        read_plan(_write(tmp_path, doc), verify=True)


def test_verify_checks_the_waypoints_tensions_and_their_count(tmp_path):
    doc = standing_plan()
    doc["waypoints"]["tensions"][1][3] = -100.0
    with pytest.raises(ValueError, match=r"waypoints\[1\]\.tensions\[3\] = -100 N: expected "
                                         r"within \[t_min, t_max\] = \[5, 60\] N"):
        read_plan(_write(tmp_path, doc), verify=True)
    doc = standing_plan()
    for key in doc["waypoints"]:
        doc["waypoints"][key] = doc["waypoints"][key][:1]
    with pytest.raises(ValueError, match=r"waypoints: 1 in a successful plan; expected at "
                                         r"least 2"):
        read_plan(_write(tmp_path, doc), verify=True)
    doc["success"] = False  # a failed plan may stop anywhere
    read_plan(_write(tmp_path, doc), verify=True)


def test_verify_checks_the_bases_of_a_successful_plans_trajectory(tmp_path):
    doc = standing_plan()
    doc["trajectory"]["bases"][1][2][:2] = doc["scenario"]["obstacles"][0][:2]
    with pytest.raises(ValueError, match=r"trajectory\[1\] \(t = 1\.00 s\) breaks eq\. 3"):
        read_plan(_write(tmp_path, doc), verify=True)
    doc["success"] = False  # a failed plan's trajectory may be the one that failed
    read_plan(_write(tmp_path, doc), verify=True)


def _run(capsys, *argv: str) -> tuple[int, str]:
    rc = main(list(argv))
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("change", ["success", "inf", "radius", "obstacle"])
def test_plot_and_replay_refuse_a_bad_plan_with_one_line(tmp_path, capsys, monkeypatch,
                                                         change):
    pytest.importorskip("matplotlib")
    import planners.replay

    monkeypatch.setattr(planners.replay, "replay_plan", lambda *a, **k: pytest.fail("replayed"))
    doc = {"success": _changed(("success",), "false"),
           "inf": _changed(("trajectory", "bases", 1, 0, 1), 1e308),
           "radius": _changed(("scenario", "obstacles", 0, 2), -1.0),
           "obstacle": _into_obstacle()}[change]
    file = _write(tmp_path, doc, "bad.json")
    for argv in (("plot", str(file), "--out", str(tmp_path / "figs")),
                 ("replay", str(file), "--quiet", "--backend", "kinematic")):
        rc, err = _run(capsys, *argv)
        lines = err.strip().splitlines()
        assert rc == 2 and len(lines) == 1 and "bad.json" in lines[0], (argv, rc, err)
    assert not list((tmp_path / "figs").glob("*.png"))


class _Replayed:
    termination, sim_time, frames = "success", 1.0, 0

    def summary(self) -> dict[str, float]:
        return dict.fromkeys(("base_max", "base_mean", "ee_max", "ee_mean"), 0.0)


def test_no_verify_plots_and_replays_a_plan_that_breaks_the_constraints(tmp_path, capsys,
                                                                         monkeypatch):
    pytest.importorskip("matplotlib")
    import planners.replay

    seen = []
    monkeypatch.setattr(planners.replay, "replay_plan",
                        lambda plan, **k: seen.append(plan) or _Replayed())
    file = _write(tmp_path, _into_obstacle(), "broken.json")
    rc, err = _run(capsys, "plot", str(file), "--out", str(tmp_path / "figs"), "--no-verify")
    assert rc == 0, err
    assert (tmp_path / "figs" / "top_view.png").stat().st_size > 0
    rc, err = _run(capsys, "replay", str(file), "--quiet", "--backend", "kinematic",
                   "--no-verify")
    assert rc == 0 and len(seen) == 1, err
    # types and numbers are checked even so
    file = _write(tmp_path, _changed(("success",), "false"), "typed.json")
    rc, err = _run(capsys, "plot", str(file), "--out", str(tmp_path / "f2"), "--no-verify")
    assert rc == 2 and "typed.json" in err and "success" in err
