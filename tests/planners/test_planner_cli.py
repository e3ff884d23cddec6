"""``mcdpr plan``, ``plot`` and ``batch`` run as a user would, and the batch aggregation.

The planner takes seconds per plan and may find none in a short budget, so the tests use small
time limits and check exit codes and files, never the success of a real plan.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import time

import pytest

from mcdpr_gym.execution import THREAD_VARS, single_threaded_children
from planners.batch import (
    COLUMNS,
    RunSpec,
    common_success_ratios,
    pair_ratios,
    parse_row,
    rows_to_csv,
    run_batch,
    run_one,
    summarize,
    table_markdown,
)

PLAN_SEED = 28  # an easy scenario: the default planner solves it in under a second when idle


def mcdpr(*args, cwd=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "mcdpr_gym.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=timeout)


def one_line_error(r) -> str:
    """The single stderr line of an exit-2 run."""
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


@pytest.fixture(scope="module")
def plan_run(tmp_path_factory):
    """One real plan of an easy scenario (under a second when idle) with a generous budget:
    (completed process, path of the plan file). It must succeed."""
    out = tmp_path_factory.mktemp("plan") / "plan.json"
    return mcdpr("plan", "--seed", str(PLAN_SEED), "--time-limit", "30", "--out", str(out)), out


@pytest.fixture(scope="module")
def scenario_doc(tmp_path_factory):
    """The seed-1 scenario as written by ``mcdpr scenario``, as a dict."""
    path = tmp_path_factory.mktemp("scn") / "f.json"
    r = mcdpr("scenario", "--seed", "1", "--out", str(path))
    assert r.returncode == 0, r.stderr
    return json.loads(path.read_text())


# -- mcdpr plan ---------------------------------------------------------------------------

def test_help_lists_the_planner_commands():
    r = mcdpr("--help")
    assert r.returncode == 0
    for name in ("plan", "plot", "batch"):
        assert name in r.stdout


def test_plan_writes_a_plan_file_and_exit_code_matches_success(plan_run):
    r, out = plan_run
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    assert doc["schema"] == "mcdpr-plan/1" and doc["planner"] == "adaptive-rrt"
    assert doc["seed"] == PLAN_SEED
    assert (r.returncode == 1) == (doc["success"] is False)
    assert "planning time" in r.stdout and str(out) in r.stdout
    if r.returncode == 1:
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and doc["message"] and "Traceback" not in r.stderr


def test_tiny_time_limit_exits_1_quickly_with_the_reason(tmp_path):
    out = tmp_path / "p.json"
    t0 = time.perf_counter()
    r = mcdpr("plan", "--seed", "2", "--time-limit", "0.05", "--planner", "goal-bias-rrt",
              "--ee-mode", "greedy", "--record-time", "--out", str(out))
    assert time.perf_counter() - t0 < 10.0  # process start-up (imports) included
    assert r.returncode == 1, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "time limit" in lines[0]
    doc = json.loads(out.read_text())
    assert doc["success"] is False and "time limit" in doc["message"]
    assert doc["stats"]["planning_time_s"] <= 0.05 * 1.1 + 0.05  # --record-time; the limit held


def test_list_planners():
    r = mcdpr("plan", "--list-planners")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    names = [line.split()[0] for line in lines]
    assert {"adaptive-rrt", "goal-bias-rrt"} <= set(names)
    assert all(len(line.split()) > 1 for line in lines)  # each with a description


@pytest.mark.parametrize("args,needle", [
    (("plan", "--planner", "nope", "--out", "p.json"), "adaptive-rrt"),
    (("plan", "--time-limit", "-1", "--out", "p.json"), "--time-limit"),
    (("plan", "--time-limit", "0", "--out", "p.json"), "--time-limit"),
    (("plan", "--seed", "-1", "--out", "p.json"), "--seed"),
    (("plan", "--seed", str(2**70), "--out", "p.json"), "--seed"),  # beyond the plan file's
    (("plan", "--preset", "nope", "--out", "p.json"), "preset 'nope'"),
    (("plan", "--scenario", "missing.json", "--out", "p.json"), "missing.json: cannot read"),
    (("plan", "--time-limit", "1"), "--out"),
    (("plan", "--tip-margin", "-1", "--out", "p.json"), "--tip-margin"),
    (("plan", "--tip-margin", "nan", "--out", "p.json"), "--tip-margin"),
    (("plan", "--clearance", "0.6", "--out", "p.json"), "--clearance"),
    (("plan", "--restart-after", "-1", "--out", "p.json"), "--restart-after"),
    (("plan", "--restart-after", "2.5", "--out", "p.json"), "--restart-after"),
    (("plan", "--max-iterations", str(2**63), "--out", "p.json"), "--max-iterations"),
    (("plan", "--out", "p.json/"), "ends with '/'"),
    (("plot", "missing.json", "--out", "figs"), "missing.json: cannot read"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, args, needle):
    line = one_line_error(mcdpr(*args, cwd=tmp_path))
    assert needle in line
    assert not (tmp_path / "p.json").exists()


def test_unknown_planner_lists_the_names(tmp_path):
    line = one_line_error(mcdpr("plan", "--planner", "nope", "--out", "p.json", cwd=tmp_path))
    assert "'nope'" in line and "adaptive-rrt" in line and "goal-bias-rrt" in line


def test_scenario_with_a_broken_field_exits_2(tmp_path, scenario_doc):
    bad = tmp_path / "broken.json"
    bad.write_text(json.dumps({**scenario_doc, "bases_start": "oops"}))
    line = one_line_error(mcdpr("plan", "--scenario", str(bad), "--out", "p.json",
                                cwd=tmp_path))
    assert "broken.json" in line and "bases_start" in line


def test_scenario_with_a_base_on_an_obstacle_exits_2(tmp_path, scenario_doc):
    doc = json.loads(json.dumps(scenario_doc))
    q = 1 if doc["target_obstacle"] == 0 else 0
    doc["obstacles"][q][:2] = doc["bases_start"][0][:2]  # obstacle q right under base 0
    bad = tmp_path / "on_obstacle.json"
    bad.write_text(json.dumps(doc))
    line = one_line_error(mcdpr("plan", "--scenario", str(bad), "--out", "p.json",
                                cwd=tmp_path))
    assert "on_obstacle.json" in line and f"base 0 and obstacle {q}" in line
    assert "eq. 3" in line


# -- mcdpr plot ---------------------------------------------------------------------------

def test_plot_writes_the_top_view_of_any_plan(tmp_path, plan_run):
    _, plan = plan_run
    out = tmp_path / "figs"
    r = mcdpr("plot", str(plan), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "top_view.png").stat().st_size > 0
    assert str(out / "top_view.png") in r.stdout


def test_plot_of_an_invalid_plan_exits_2(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"schema": "mcdpr-plan/1"}))
    line = one_line_error(mcdpr("plot", str(bad), "--out", str(tmp_path / "f")))
    assert "bad.json" in line and "missing field" in line


def _failed_attempt(tmp_path, plan_run):
    """The plan file made a failed plan whose waypoints break eq. 5 (as a failed attempt's
    may: a trial's tall-obstacle scenario)."""
    _, plan = plan_run
    doc = json.loads(plan.read_text())
    doc["success"], doc["message"] = False, "smoothing: dense trajectory breaks eq. 5"
    mid = len(doc["waypoints"]["ee"]) // 2
    ob = doc["scenario"]["obstacles"][0]
    doc["waypoints"]["ee"][mid] = [ob[0], ob[1], 0.3]  # the cube inside an obstacle
    path = tmp_path / "failed.json"
    path.write_text(json.dumps(doc))
    return path


def test_replay_of_a_failed_plan_says_it_failed_not_which_waypoint_breaks(tmp_path, plan_run):
    """It said "waypoints[k]: ... breaks eq. 5", as if the file were corrupt."""
    line = one_line_error(mcdpr("replay", str(_failed_attempt(tmp_path, plan_run))))
    assert "not a successful plan (success = false)" in line


def test_plot_draws_a_failed_plan_and_says_its_waypoints_are_unchecked(tmp_path, plan_run):
    out = tmp_path / "figs"
    r = mcdpr("plot", str(_failed_attempt(tmp_path, plan_run)), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "is a failed plan" in r.stderr and (out / "top_view.png").stat().st_size > 0


def test_the_summary_of_a_failed_plan_labels_the_failed_attempt_s_figures(tmp_path, plan_run):
    """A failed plan printed its last attempt's duration and γ as if they were a plan's."""
    from mcdpr_gym.plan import read_plan
    from planners.cli import plan_summary

    lines = plan_summary(read_plan(_failed_attempt(tmp_path, plan_run)), 1.0, "x.json")
    for key in ("waypoints", "duration", "path length", "average γ"):
        (line,) = [row for row in lines if row.strip().startswith(key)]
        assert line.endswith("(the last failed attempt's)"), line
    _, plan = plan_run
    assert not any("failed attempt" in row for row in plan_summary(read_plan(plan), 1.0, "x"))


# -- mcdpr batch --------------------------------------------------------------------------

def test_batch_writes_runs_in_order_and_the_table(tmp_path):
    out = tmp_path / "batch"
    r = mcdpr("batch", "--runs", "2", "--planners", "adaptive-rrt,goal-bias-rrt",
              "--time-limit", "1", "--jobs", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    with open(out / "runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(row["planner"], row["seed"]) for row in rows] == [  # seed-major
        ("adaptive-rrt", "0"), ("goal-bias-rrt", "0"), ("adaptive-rrt", "1"),
        ("goal-bias-rrt", "1")]
    assert len((out / "runs.jsonl").read_text().splitlines()) == 4  # the resume journal
    assert set(COLUMNS) <= set(rows[0])
    for row in rows:
        assert row["success"] in ("true", "false")
        assert float(row["planning_time_s"]) > 0 and float(row["wall_time_s"]) > 0
        assert int(row["restarts"]) >= 0
    table = (out / "table.md").read_text()
    assert "| adaptive-rrt |" in table and "| goal-bias-rrt |" in table
    assert "Settings: preset paper, no work budget (else the preset's)." in table
    assert "adaptive-rrt / goal-bias-rrt" in table and "Machine:" in table
    assert not list(out.glob(".*.tmp"))


@pytest.mark.parametrize("args,needle", [
    (("--runs", "0", "--planners", "adaptive-rrt"), "--runs"),
    (("--runs", "2", "--first-seed", str(2**64 - 1), "--planners", "adaptive-rrt"),
     "--first-seed + --runs - 1"),
    (("--runs", "10000000000", "--planners", "adaptive-rrt"), "--runs"),  # not 10¹⁰ specs
    (("--runs", "1", "--planners", "adaptive-rrt,nope"), "'nope'"),
    (("--runs", "1", "--planners", "adaptive-rrt,adaptive-rrt"), "more than once"),
    (("--runs", "1", "--planners", "adaptive-rrt", "--jobs", "0"), "--jobs"),
    (("--runs", "1", "--planners", "adaptive-rrt", "--time-limit", "-1"), "--time-limit"),
    (("--runs", "1", "--planners", "adaptive-rrt", "--tip-margin", "-2"), "--tip-margin"),
    (("--runs", "1", "--planners", "adaptive-rrt", "--clearance", "inf"), "--clearance"),
    (("--runs", "1", "--planners", "adaptive-rrt", "--restart-after", str(10**10)),
     "--restart-after"),
])
def test_batch_bad_input_exits_2(tmp_path, args, needle):
    line = one_line_error(mcdpr("batch", *args, "--out", str(tmp_path / "b")))
    assert needle in line
    assert not (tmp_path / "b").exists()


@pytest.mark.parametrize("flags,needle", [
    (("--chunk-size", "0"), "--chunk-size"),
    (("--ray-address", "auto"), "--ray-address: only with --backend ray"),
    (("--backend", "ray", "--ray-address", "auto"), "--ray-address auto: Ray did not start"),
])
def test_bad_execution_flags_exit_2_with_one_line(tmp_path, flags, needle):
    if "ray" in flags:
        pytest.importorskip("ray", reason="the ray extra is not installed")
    line = one_line_error(mcdpr("batch", "--runs", "1", "--planners", "adaptive-rrt", *flags,
                                "--out", str(tmp_path / "b"), "--time-limit", "1"))
    assert needle in line


def test_batch_output_locations_are_checked_before_running(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x", encoding="utf-8")
    line = one_line_error(mcdpr("batch", "--runs", "1", "--planners", "adaptive-rrt",
                                "--out", str(blocker)))
    assert "--out" in line and "not a folder" in line
    line = one_line_error(mcdpr("batch", "--runs", "1", "--planners", "adaptive-rrt",
                                "--out", str(tmp_path / "b"), "--arena-db", str(tmp_path)))
    assert "--arena-db" in line and "is a folder" in line
    assert not (tmp_path / "b" / "runs.csv").exists()
    (tmp_path / "c" / "table.md").mkdir(parents=True)  # was a traceback after every run
    line = one_line_error(mcdpr("batch", "--runs", "1", "--planners", "adaptive-rrt",
                                "--out", str(tmp_path / "c")))
    assert "table.md: is a folder" in line and not (tmp_path / "c" / "runs.jsonl").exists()


def test_plot_refuses_a_folder_in_a_figure_s_place_before_drawing(tmp_path):
    (tmp_path / "figs" / "top_view.png").mkdir(parents=True)  # was a traceback
    line = one_line_error(mcdpr("plot", "missing.json", "--out", str(tmp_path / "figs")))
    assert "top_view.png: is a folder" in line


def test_a_raising_run_is_recorded_as_failed():
    row = run_one(RunSpec("no-such-planner", 0, 1.0))
    assert row["success"] is False and "no-such-planner" in row["message"]
    assert math.isnan(row["planning_time_s"])
    rows = run_batch([RunSpec("x", 0, 1.0), RunSpec("y", 0, 1.0)], jobs=1, progress=False)
    assert [r["planner"] for r in rows] == ["x", "y"]
    assert all(not r["success"] and "ValueError" in r["message"] for r in rows)


def test_workers_get_one_thread_and_the_environment_is_restored(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "8")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    with single_threaded_children():
        assert all(os.environ[name] == "1" for name in THREAD_VARS)
    assert os.environ["OMP_NUM_THREADS"] == "8" and "MKL_NUM_THREADS" not in os.environ


# -- aggregation --------------------------------------------------------------------------

def _row(planner, seed, success, t, gamma=float("nan"), length=float("nan"), nodes=10,
         checks=100):
    return {"planner": planner, "seed": seed, "success": success, "planning_time_s": t,
            "wall_time_s": t, "gamma_avg": gamma, "path_length": length, "nodes": nodes,
            "collision_checks": checks, "iterations": nodes, "waypoints": 0,
            "duration_s": float("nan"), "message": ""}


HAND_ROWS = [
    _row("a", 0, True, 1.0, gamma=1.2, length=10.0, nodes=10, checks=100),
    _row("a", 1, True, 2.0, gamma=1.4, length=14.0, nodes=20, checks=200),
    _row("a", 2, False, 6.0, nodes=30, checks=600),
    _row("b", 0, True, 4.0, gamma=1.0, length=12.0, nodes=40, checks=400),
    _row("b", 1, False, 8.0, nodes=50, checks=500),
    _row("b", 2, False, 10.0, nodes=60, checks=600),
]


def test_summarize_hand_made_rows():
    a, b = summarize(HAND_ROWS, ["a", "b"])
    assert (a.planner, a.runs, a.successes) == ("a", 3, 2)
    assert a.time_mean == pytest.approx(3.0) and a.time_median == pytest.approx(2.0)
    assert a.success_rate == pytest.approx(200 / 3)
    assert a.gamma_avg == pytest.approx(1.3)  # successful runs only
    assert a.path_length == pytest.approx(12.0)
    assert a.nodes == pytest.approx(20.0) and a.collision_checks == pytest.approx(300.0)
    assert b.time_mean == pytest.approx(22 / 3) and b.time_median == pytest.approx(8.0)
    assert b.success_rate == pytest.approx(100 / 3) and b.gamma_avg == pytest.approx(1.0)
    assert [s.planner for s in summarize(HAND_ROWS, ["b", "a"])] == ["b", "a"]


def test_pair_ratios_and_table():
    summaries = summarize(HAND_ROWS, ["a", "b"])
    (r,) = pair_ratios(summaries)
    assert (r.a, r.b) == ("a", "b")
    assert r.time_mean == pytest.approx(3.0 / (22 / 3))
    assert r.time_median == pytest.approx(2.0 / 8.0)
    assert r.gamma == pytest.approx(1.3)
    table = table_markdown(summaries, [r], "Machine: test")
    assert "| a | 3.000 | 2.000 | 66.7 | 1.300 | 12.00 | 20.0 | 300 |" in table
    assert "| a / b | 0.409 | 0.250 | 1.300 |" in table
    assert table.rstrip().endswith("Machine: test")


def test_common_success_ratios_use_only_seeds_both_solved():
    rows = HAND_ROWS + [_row("b", 1, True, 8.0, gamma=2.0, length=7.0)]  # b solves seed 1 too
    (c,) = common_success_ratios(rows, "a", ["b"])
    # a solved seeds 0 and 1, b seeds 0 and 1 (the second row of b for seed 1 wins)
    assert (c.a, c.b, c.scenarios) == ("a", "b", 2)
    assert c.time_mean == pytest.approx(1.5 / 6.0)
    assert c.gamma == pytest.approx(1.3 / 1.5) and c.path_length == pytest.approx(12.0 / 9.5)
    (none,) = common_success_ratios(HAND_ROWS, "a", ["c"])
    assert none.scenarios == 0 and math.isnan(none.time_mean)
    table = table_markdown(summarize(rows, ["a", "b"]), [], common=[c])
    assert "| a / b | 2 | 0.250 | 0.867 | 1.263 |" in table


def test_no_successes_give_nan_and_ratios_stay_defined():
    rows = [_row("a", 0, False, 1.0), _row("b", 0, False, 0.0)]
    a, b = summarize(rows)
    assert a.success_rate == 0.0 and math.isnan(a.gamma_avg) and math.isnan(a.path_length)
    (r,) = pair_ratios([a, b])
    assert math.isnan(r.time_mean) and math.isnan(r.gamma)  # divide by 0, NaN γ
    assert "n/a" in table_markdown([a, b], [r])
    assert len(pair_ratios(summarize(HAND_ROWS + [_row("c", 0, True, 1.0, gamma=1.0)]))) == 3


def test_csv_round_trip():
    text = rows_to_csv(HAND_ROWS)
    back = [parse_row(raw) for raw in csv.DictReader(text.splitlines())]
    assert [r["planner"] for r in back] == [r["planner"] for r in HAND_ROWS]
    assert back[0]["success"] is True and back[2]["success"] is False
    assert math.isnan(back[2]["gamma_avg"]) and back[1]["nodes"] == 20
    a = summarize(back, ["a", "b"])[0]
    assert a.gamma_avg == pytest.approx(1.3) and a.time_median == pytest.approx(2.0)


def test_batch_journal_resumes_without_running_recorded_runs_again(tmp_path):
    journal = tmp_path / "runs.jsonl"
    specs = [RunSpec("no-such-planner", s, 1.0) for s in range(3)]
    first = run_batch(specs[:2], jobs=1, progress=False, journal=journal)
    with open(journal, "a", encoding="utf-8") as fh:
        fh.write('{"spec": {"planner": "no-such-pl')  # a run killed while writing its line
    calls = []
    import planners.batch as batch_module

    real = batch_module.run_one
    batch_module.run_one = lambda spec: calls.append(spec) or real(spec)
    try:
        rows = run_batch(specs, jobs=1, progress=False, journal=journal)
    finally:
        batch_module.run_one = real
    assert calls == [specs[2]]  # only the missing run
    assert [r["seed"] for r in rows] == [0, 1, 2]
    assert rows[:2] == first or all(
        a["message"] == b["message"] for a, b in zip(rows[:2], first, strict=True))


def test_margins_reach_the_plan_file_and_the_batch(tmp_path):
    # a work budget makes the run independent of the machine's load (solved in 1898 iterations)
    r = mcdpr("plan", "--seed", str(PLAN_SEED), "--tip-margin", "3.5", "--clearance", "0",
              "--max-iterations", "30000", "--time-limit", "300", "--out", "p.json",
              cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "p.json").read_text())
    assert doc["success"] is True
    assert doc["params"]["tip_margin"] == 3.5 and doc["params"]["clearance"] == 0.0
    from planners.batch import RunSpec, run_one
    row = run_one(RunSpec("adaptive-rrt", 3, 1e-3, tip_margin=3.5, clearance=0.0))
    assert row["success"] is False  # too little time, but it ran with the margins
    assert RunSpec("adaptive-rrt", 3, 10, tip_margin=3).key()["tip_margin"] == 3.0
    assert "tip_margin" not in RunSpec("adaptive-rrt", 3, 10).key()  # old journals still match


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_disk_is_one_line_and_exit_2(tmp_path):
    """A write that fails for want of room (``/dev/full``: every write is ENOSPC) is one line
    naming the problem, not a traceback."""
    line = one_line_error(mcdpr("scenario", "--seed", "3", "--out", "/dev/full"))
    assert "cannot write" in line and "No space left on device" in line


def test_plan_refuses_to_write_over_its_scenario_file(tmp_path):
    src = tmp_path / "s.json"
    assert mcdpr("scenario", "--seed", "3", "--out", str(src)).returncode == 0
    before = src.read_bytes()
    line = one_line_error(mcdpr("plan", "--scenario", str(src), "--out", str(src)))
    assert "is the input file" in line
    assert src.read_bytes() == before


def test_replay_refuses_a_frame_interval_its_video_cannot_hold(tmp_path, plan_run):
    line = one_line_error(mcdpr("replay", str(plan_run[1]), "--every", "6554", "--video",
                                str(tmp_path / "v.gif")))
    assert "--every = 6554" in line
    assert not (tmp_path / "v.gif").exists()


@pytest.mark.parametrize("args", [
    ("plan", "--scenario", "bad.json", "--out", "new/deeper/p.json"),
    ("plan", "--seed", "2", "--tip-margin", "-1", "--out", "new/deeper/p.json"),
    ("plot", "bad.json", "--out", "new/deeper"),
])
def test_bad_input_leaves_no_output_folder_behind(tmp_path, args):
    (tmp_path / "bad.json").write_text("{")
    one_line_error(mcdpr(*args, cwd=tmp_path))
    assert not (tmp_path / "new").exists()
