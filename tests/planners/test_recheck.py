"""Tests of the independent plan re-checker (``tests/planners/recheck.py``).

Synthetic ``mcdpr-plan/1`` documents built by hand (no package imports): the paper preset's
parameters hard-coded, a square formation of side 1.4 m with the bases facing its centre and the
end-effector 0.8 m high, obstacles far away. The unchanged plan must pass; each mutation must be
reported with the right equation number.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import math
from pathlib import Path

import pytest
from scipy.optimize import minimize

_spec = importlib.util.spec_from_file_location("recheck", Path(__file__).with_name("recheck.py"))
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)

SIGNS = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
HALF = 0.05
PARAMS = {
    "L_m": 0.38, "r_m": 0.2, "beta_max_deg": 90.0, "L_c": 0.05, "l_min": 0.5, "l_max": 4.0,
    "t_min": 5.0, "t_max": 60.0, "exit_heights": [0.3, 1.5], "ee_size": 0.1, "ee_mass": 0.4,
    "ee_anchors": [[sx * HALF, sy * HALF, sz * HALF] for sx, sy in SIGNS for sz in (-1, 1)],
    "base_mass": 40.0, "com_offset": [0.0, 0.0, 0.36],
    "wheel_contacts": [[0.15, 0.0], [-0.08, 0.16], [-0.08, -0.16]], "gravity": 9.81,
    "eta": 0.2, "r_c": 0.5, "r_gc": 0.3, "dt": 0.2,
}
ARENA = [0.0, 0.0, 10.0, 8.0]
FAR = [[1.0, 1.0, 0.25, 0.4], [9.0, 7.0, 0.25, 0.4]]
STRAIGHT = [(4.6, 4.0), (4.8, 4.0), (5.0, 4.0)]


def formation(cx: float, cy: float, side: float = 1.4) -> list[list[float]]:
    """Base poses of a square formation, every base facing the centre."""
    return [[cx + 0.5 * side * sx, cy + 0.5 * side * sy, math.atan2(-sy, -sx)]
            for sx, sy in SIGNS]


def quintic(tau: float) -> float:
    """Rest-to-rest profile: 0 → 1 with zero velocity and acceleration at both ends."""
    return tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


def make_plan(centres=STRAIGHT, z: float = 0.8, obstacles=FAR, dt: float = 0.2,
              h: float = 0.05, profile=quintic) -> dict:
    """A plan moving the formation through ``centres`` (one waypoint each, every ``dt``);
    trajectory: a rest-to-rest quintic per segment sampled every ``h``."""
    way = {"t": [], "bases": [], "ee": [], "gamma_k": [], "gamma_s": [], "tensions": []}
    for k, (cx, cy) in enumerate(centres):
        way["t"].append(k * dt)
        way["bases"].append(formation(cx, cy))
        way["ee"].append([cx, cy, z])
        way["gamma_k"].append(0.5)
        way["gamma_s"].append(0.5)
        way["tensions"].append([10.0] * 8)
    traj = {"t": [], "bases": [], "ee": []}
    n_sub = round(dt / h)
    for k in range(len(centres) - 1):
        (x0, y0), (x1, y1) = centres[k], centres[k + 1]
        for m in range(n_sub):
            s = profile(m / n_sub)
            cx, cy = x0 + s * (x1 - x0), y0 + s * (y1 - y0)
            traj["t"].append(k * dt + m * h)
            traj["bases"].append(formation(cx, cy))
            traj["ee"].append([cx, cy, z])
    cx, cy = centres[-1]
    traj["t"].append((len(centres) - 1) * dt)
    traj["bases"].append(formation(cx, cy))
    traj["ee"].append([cx, cy, z])
    scenario = {
        "arena": ARENA, "obstacles": copy.deepcopy(obstacles), "target_obstacle": 0,
        "bases_start": formation(*centres[0]), "bases_goal": [b[:2] for b in formation(
            *centres[-1])],
        "ee_start": [*centres[0], z], "ee_goal": [*centres[-1], z],
    }
    return {"schema": "mcdpr-plan/1", "planner": "hand-made", "seed": 0, "success": True,
            "message": "", "scenario": scenario, "params": copy.deepcopy(PARAMS),
            "waypoints": way, "trajectory": traj, "stats": {}}


def has(msgs: list[str], *parts: str) -> bool:
    return any(all(p in m for p in parts) for m in msgs)


def state(bases=None, P=(5.0, 4.0, 0.8), obstacles=FAR, params=PARAMS) -> list[str]:
    return R.check_state(params, ARENA, obstacles, bases or formation(5.0, 4.0), P)


# --- the unchanged plan ------------------------------------------------------------------------
def test_good_plan_has_no_violation(tmp_path):
    doc = make_plan()
    assert R.recheck_plan(doc) == []
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(doc))
    assert R.recheck_file(path) == []
    assert state() == []


def test_eq7_margin_oracle():
    margin = R.tension_margin(PARAMS, formation(5.0, 4.0), (5.0, 4.0, 0.8))
    assert margin > 5.0  # clearly positive (≈ 15.5 N for this geometry)
    assert R.tension_margin(PARAMS, formation(5.0, 4.0), (5.0, 4.0, 0.05)) <= 1e-9
    assert has(state(P=(5.0, 4.0, 0.05)), "eq. 7 infeasible")


# --- mutations, one constraint at a time -------------------------------------------------------
def test_obstacle_under_a_cable_is_eq5():
    # lower cable 0 of the final pose runs from (4.3, 3.3, 0.3) to (4.95, 3.95, 0.75), about
    # 0.48 m high where it crosses the rim of a 0.1 m radius, 0.45 m high obstacle at its middle
    msgs = R.recheck_plan(make_plan(obstacles=[*FAR, [4.625, 3.625, 0.1, 0.45]]))
    hits = [m for m in msgs if m.startswith("waypoints[2] t=0.40 s: eq. 5 cable 0 – obstacle 2")]
    assert len(hits) == 1
    d = float(hits[0].split("distance ")[1].split(" m")[0])
    assert 0.0 < d < 0.05
    assert has(msgs, "trajectory[8] t=0.40 s: eq. 5 cable 0 – obstacle 2")
    assert all(" eq. 5 cable 0 – obstacle 2 " in m for m in msgs)


def test_obstacle_under_the_end_effector_is_eq5():
    msgs = state(obstacles=[*FAR, [5.0, 4.0, 0.02, 0.72]])  # cube bottom at 0.75
    assert msgs == ["eq. 5 end-effector – obstacle 2 distance 0.030 m <= L_c 0.05"]


def test_obstacle_next_to_a_base_is_eq3():
    msgs = state(obstacles=[*FAR, [4.3, 3.0, 0.2, 0.4]])  # 0.3 m from base 0 < 0.2 + 0.2
    assert has(msgs, "eq. 3 base 0 – obstacle 2 distance 0.300 m")


def test_bases_too_close_are_eq2():
    bases = formation(5.0, 4.0)
    bases[1][:2] = [bases[0][0] + 0.3, bases[0][1]]
    assert has(state(bases), "eq. 2 bases 0 and 1 distance 0.300 m <= L_m 0.38")
    doc = make_plan()
    b = doc["trajectory"]["bases"][5]
    b[1][:2] = [b[0][0] + 0.3, b[0][1]]
    msgs = R.recheck_plan(doc)
    assert has(msgs, "trajectory[5] t=0.25 s: eq. 2 bases 0 and 1")
    assert not has(msgs, "waypoints[")


def test_high_end_effector_is_eq6_or_eq7():
    msgs = R.recheck_plan(make_plan(z=3.9))
    assert has(msgs, "eq. 7 infeasible: no tensions")  # every cable pulls down
    assert all(" eq. 7 " in m or " eq. 6 " in m for m in msgs)


def test_long_cables_are_eq6():
    msgs = state(formation(5.0, 4.0, side=6.0))
    assert has(msgs, "eq. 6 cable 0 length")
    assert has(msgs, "eq. 6 cable 1 length")


def test_heavy_end_effector_is_eq7():
    doc = make_plan()
    doc["params"]["ee_mass"] = 50.0
    msgs = R.recheck_plan(doc)
    assert len(msgs) == 3 + 9  # every waypoint and every sample
    assert all("eq. 7 infeasible: no tensions in [5, 60] N" in m for m in msgs)


def test_tipping_is_eq7():
    params = dict(PARAMS, base_mass=3.0)  # light bases: the cables pull them over
    msgs = state(params=params)
    assert has(msgs, "eq. 7 infeasible", "tips a base")


def test_sharp_turn_is_eq4():
    turn = (4.8 + 0.2 * math.cos(math.radians(120)), 4.0 + 0.2 * math.sin(math.radians(120)))
    msgs = R.recheck_plan(make_plan([(4.6, 4.0), (4.8, 4.0), turn]))
    assert [m for m in msgs if "eq. 4" in m] == [
        f"waypoints[1] t=0.20 s: eq. 4 base {j} turns 120.0° >= beta_max 90° "
        "(segment 0→1 to 1→2, skipping rests)" for j in range(4)]
    # a rest in between does not hide the turn: compared with the last direction of travel
    msgs = R.recheck_plan(make_plan([(4.6, 4.0), (4.8, 4.0), (4.8, 4.0), turn]))
    assert sum("eq. 4" in m for m in msgs) == 4
    assert has(msgs, "waypoints[2] t=0.40 s: eq. 4 base 0 turns 120.0°")
    turn60 = (4.8 + 0.2 * math.cos(math.radians(60)), 4.0 + 0.2 * math.sin(math.radians(60)))
    assert R.recheck_plan(make_plan([(4.6, 4.0), (4.8, 4.0), turn60])) == []


def test_base_outside_the_arena():
    msgs = R.recheck_plan(make_plan([(0.8, 4.0), (0.85, 4.0)]))  # base 0 at x = 0.1 < r_m
    assert has(msgs, "waypoints[0] t=0.00 s: arena: base 0 at (0.100, 3.300)")
    assert not has(msgs, "base 1 at")
    bases = formation(5.0, 4.0)
    bases[0][0] = 0.2  # touching the wall is allowed
    bases[2][1] = 7.8
    assert not has(state(bases), "arena")


# --- structure ---------------------------------------------------------------------------------
def test_structure_problems():
    doc = make_plan()
    doc["trajectory"]["t"][3] = doc["trajectory"]["t"][2]
    assert has(R.recheck_plan(doc), "trajectory.t: not strictly increasing at [3]")
    doc = make_plan()
    doc["waypoints"]["ee"].pop()
    msgs = R.recheck_plan(doc)
    assert has(msgs, "waypoints.ee: 2 rows, expected 3")
    doc = make_plan()
    doc["trajectory"]["bases"][2][1] = [1.0, 2.0]
    assert has(R.recheck_plan(doc), "trajectory.bases[2]: expected a row of shape (4, 3)")
    doc = make_plan()
    del doc["params"]["t_max"]
    assert R.recheck_plan(doc) == ["params: missing t_max"]
    doc = make_plan()
    doc["schema"] = "mcdpr-plan/0"
    doc["success"] = False
    msgs = R.recheck_plan(doc)
    assert has(msgs, "schema 'mcdpr-plan/0'") and has(msgs, "success is False")


def test_start_and_goal():
    doc = make_plan()
    doc["scenario"]["bases_start"][2][0] += 1e-3
    doc["scenario"]["ee_goal"][2] += 1e-3
    msgs = R.recheck_plan(doc)
    assert has(msgs, "trajectory start: base 2")
    assert has(msgs, "trajectory end: end-effector 0.001 m")
    doc = make_plan()
    doc["scenario"]["ee_goal"] = None
    doc["scenario"]["bases_goal"][0][1] += 1e-7  # within the 1e-6 m tolerance
    assert R.recheck_plan(doc) == []


def test_rest_at_both_ends():
    msgs = R.recheck_plan(make_plan(profile=lambda tau: tau))  # piecewise linear: 1 m/s
    for who in ("base 0", "base 3", "end-effector"):
        assert has(msgs, f"trajectory start: {who} not at rest: end speed ≈ 1.000 m/s")
        assert has(msgs, f"trajectory end: {who} not at rest")
    # one long rest-to-rest quintic, finely sampled
    doc = make_plan([(4.6, 4.0), (5.0, 4.0)], dt=2.0, h=0.05)
    assert R.recheck_plan(doc) == []
    # the last interval shorter than the others
    doc = make_plan()
    cx = 4.8 + 0.2 * quintic(0.9)
    traj = doc["trajectory"]
    traj["t"][-2], traj["bases"][-2], traj["ee"][-2] = 0.38, formation(cx, 4.0), [cx, 4.0, 0.8]
    assert R.recheck_plan(doc) == []


# --- geometry against brute force --------------------------------------------------------------
@pytest.mark.parametrize("a, b, cyl", [
    ((0.0, 0.0, 1.0), (2.0, 0.0, 0.2), (1.0, 0.3, 0.2, 0.5)),  # passes over the top edge
    ((0.0, -1.0, 0.3), (0.0, 1.0, 0.3), (0.4, 0.0, 0.25, 1.0)),  # beside the mantle
    ((-1.0, 0.0, -0.5), (1.0, 0.0, -0.2), (0.0, 0.0, 0.3, 0.4)),  # below the bottom
    ((0.0, 0.0, 0.1), (1.0, 1.0, 0.3), (0.5, 0.5, 0.1, 0.4)),  # through it
])
def test_segment_cylinder_distance_brute_force(a, b, cyl):
    n = 20001
    brute = min(R.point_cylinder_distance(R._lerp(a, b, k / (n - 1)), cyl) for k in range(n))
    d = R.segment_cylinder_distance(a, b, cyl)
    assert d <= brute + 1e-12
    assert d == pytest.approx(brute, abs=1e-4)
    assert R.segment_cylinder_lower_bound(a, b, cyl) <= d + 1e-12


@pytest.mark.parametrize("P, cyl", [
    ((0.0, 0.0, 1.0), (0.3, 0.2, 0.1, 0.6)),  # above, off to the side
    ((0.0, 0.0, 0.3), (0.5, 0.0, 0.2, 0.6)),  # beside the mantle
    ((0.0, 0.0, 0.3), (0.35, 0.35, 0.2, 0.6)),  # corner towards the mantle
])
def test_box_cylinder_distance_against_minimize(P, cyl):
    lo = [p - HALF for p in P]
    hi = [p + HALF for p in P]
    res = minimize(lambda x: R.point_cylinder_distance(x, cyl), x0=P, method="Powell",
                   bounds=list(zip(lo, hi, strict=True)), options={"xtol": 1e-10, "ftol": 1e-12})
    assert R.box_cylinder_distance(lo, hi, cyl) == pytest.approx(res.fun, abs=1e-6)
