"""Batch runs as a Planner Arena (OMPL benchmark) database."""

from __future__ import annotations

import math
import sqlite3
import subprocess
import sys

from planners.arena import EXACT, STATUS, TIMEOUT, UNKNOWN, run_status, write_arena_db
from planners.batch import COLUMNS, rows_to_csv


def _row(planner, seed, success, message="", t=0.5):
    row = dict.fromkeys(COLUMNS)
    row.update({"planner": planner, "seed": seed, "success": success, "planning_time_s": t,
                "wall_time_s": t, "gamma_avg": 1.2 if success else math.nan,
                "path_length": 30.0 if success else math.nan, "nodes": 50,
                "collision_checks": 1000, "iterations": 800, "waypoints": 40 if success else 0,
                "duration_s": 8.0 if success else math.nan, "message": message})
    return row


ROWS = [_row("adaptive-rrt", 0, True), _row("adaptive-rrt", 1, False,
                                            "no plan within the time limit of 10 s (...)"),
        _row("goal-bias-rrt", 0, True, t=2.0), _row("goal-bias-rrt", 1, False, "stuck")]


def test_status_of_a_run():
    assert [run_status(r) for r in ROWS] == [EXACT, TIMEOUT, EXACT, UNKNOWN]
    assert STATUS[run_status({"success": False, "message": "KeyError: 'x'"})] == "Crash"


def test_database_has_the_ompl_schema_and_every_run(tmp_path):
    db = write_arena_db(ROWS, tmp_path / "b.db", experiment="test", time_limit=10.0)
    conn = sqlite3.connect(db)
    tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    assert {"experiments", "plannerConfigs", "enums", "runs", "progress"} <= tables
    exp = conn.execute("SELECT name, timelimit, runcount FROM experiments").fetchall()
    assert exp == [("test", 10.0, 2)]
    names = [r[0] for r in conn.execute("SELECT name FROM plannerConfigs ORDER BY id")]
    assert names == ["geometric_adaptive-rrt", "geometric_goal-bias-rrt"]
    runs = conn.execute("SELECT plannerid, solved, status, time, solution_length, seed "
                        "FROM runs ORDER BY id").fetchall()
    assert runs == [(1, 1, EXACT, 0.5, 30.0, 0), (1, 0, TIMEOUT, 0.5, None, 1),
                    (2, 1, EXACT, 2.0, 30.0, 0), (2, 0, UNKNOWN, 0.5, None, 1)]
    enum = conn.execute("SELECT description FROM enums WHERE name='status' ORDER BY value")
    assert [r[0] for r in enum] == list(STATUS)
    assert not list(tmp_path.glob(".*.tmp"))  # the temporary file was moved into place


def _mcdpr(*args):
    return subprocess.run([sys.executable, "-m", "mcdpr_gym.cli", *args], capture_output=True,
                          text=True, timeout=120)


def test_arena_command_converts_runs_csv_and_rejects_bad_files(tmp_path):
    csv_path = tmp_path / "runs.csv"
    csv_path.write_text(rows_to_csv(ROWS), encoding="utf-8")
    r = _mcdpr("arena", str(csv_path), "--out", str(tmp_path / "a.db"))
    assert r.returncode == 0, r.stderr
    assert sqlite3.connect(tmp_path / "a.db").execute("SELECT COUNT(*) FROM runs").fetchone() \
        == (4,)
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n", encoding="utf-8")
    for path in (bad, tmp_path / "missing.csv"):
        r = _mcdpr("arena", str(path), "--out", str(tmp_path / "x.db"))
        assert r.returncode == 2 and str(path) in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not (tmp_path / "x.db").exists()


def test_arena_command_refuses_a_huge_or_malformed_runs_csv(tmp_path, capsys):
    """A cell of an integer column beyond the integers, a field past csv's limit and a file
    past the size limit (as /dev/zero would be) are bad input: one line, exit 2."""
    from mcdpr_gym.cli import main
    from mcdpr_gym.io import MAX_JSON_BYTES

    good = rows_to_csv(ROWS)
    files = {"inf.csv": good.replace(",50,", ",inf,", 1),
             "long.csv": good + '"' + "x" * 200_000 + "\n",
             "huge.csv": good + "x" * MAX_JSON_BYTES}
    for name, text in files.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
        rc = main(["arena", str(tmp_path / name), "--out", str(tmp_path / "a.db")])
        err = capsys.readouterr().err
        assert rc == 2 and len(err.strip().splitlines()) == 1, (name, err)
        assert name in err and "Traceback" not in err
    assert not (tmp_path / "a.db").exists()


def test_database_to_a_device_or_a_pipe(tmp_path):
    """``--out /dev/null`` or a pipe (documented as accepted): the database's bytes are written
    there, not SQLite's disk I/O error."""
    import os
    import threading

    write_arena_db(ROWS, os.devnull, experiment="test", time_limit=10.0)
    fifo = tmp_path / "pipe.db"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    write_arena_db(ROWS, fifo, experiment="test", time_limit=10.0)
    reader.join(timeout=30)
    (tmp_path / "copy.db").write_bytes(got[0])
    conn = sqlite3.connect(tmp_path / "copy.db")
    assert conn.execute("SELECT COUNT(*) FROM runs").fetchone() == (4,)
