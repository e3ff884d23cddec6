"""Batch runs as a Planner Arena database (the SQLite schema of OMPL's benchmark tools).

`Planner Arena <https://plannerarena.org>`_ (``pip install plannerarena``) plots OMPL benchmark
databases; this writes our batch rows in the same schema, so our planners appear next to any
other OMPL benchmark: one experiment (the batch), one ``plannerConfigs`` row per planner, one
``runs`` row per (planner, seed). Run properties use OMPL's names where one exists (``time``,
``solved``, ``status``, ``solution_length``, ``graph_states``) and ours otherwise
(``wall_time``, ``gamma_avg``, ``collision_checks``, ``iterations``, ``waypoints``,
``duration``, ``seed``). ``time`` is CPU time [s]; lengths in metres.

The database is written to a temporary file and moved into place, so a crash never leaves half
a database; an existing file is replaced.
"""

from __future__ import annotations

import contextlib
import datetime
import math
import os
import platform
import re
import shutil
import sqlite3
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mcdpr_gym.io import atomic_target

STATUS = ("Unknown status", "Invalid start", "Invalid goal", "Unrecognized goal type", "Timeout",
          "Approximate solution", "Exact solution", "Crash", "Abort", "Infeasible")
UNKNOWN, TIMEOUT, EXACT, CRASH = 0, 4, 6, 7  # indices into STATUS

RUN_COLUMNS = (  # (column, type, row key); solved and status are derived
    ("time", "REAL", "planning_time_s"),
    ("wall_time", "REAL", "wall_time_s"),
    ("solution_length", "REAL", "path_length"),
    ("graph_states", "INTEGER", "nodes"),
    ("collision_checks", "INTEGER", "collision_checks"),
    ("iterations", "INTEGER", "iterations"),
    ("waypoints", "INTEGER", "waypoints"),
    ("gamma_avg", "REAL", "gamma_avg"),
    ("duration", "REAL", "duration_s"),
    ("seed", "INTEGER", "seed"),
)

SCHEMA = (
    "CREATE TABLE experiments (id INTEGER PRIMARY KEY AUTOINCREMENT, name VARCHAR(512), "
    "totaltime REAL, timelimit REAL, memorylimit REAL, runcount INTEGER, version VARCHAR(128), "
    "hostname VARCHAR(1024), cpuinfo TEXT, date DATETIME, seed INTEGER, setup TEXT)",
    "CREATE TABLE plannerConfigs (id INTEGER PRIMARY KEY AUTOINCREMENT, "
    "name VARCHAR(512) NOT NULL, settings TEXT)",
    "CREATE TABLE enums (name VARCHAR(512), value INTEGER, description TEXT, "
    "PRIMARY KEY (name, value))",
    "CREATE TABLE runs (id INTEGER PRIMARY KEY AUTOINCREMENT, experimentid INTEGER, "
    "plannerid INTEGER, solved BOOLEAN, status ENUM, "
    + ", ".join(f"{c} {t}" for c, t, _ in RUN_COLUMNS)
    + ", FOREIGN KEY(experimentid) REFERENCES experiments(id) ON DELETE CASCADE, "
    "FOREIGN KEY(plannerid) REFERENCES plannerConfigs(id) ON DELETE CASCADE)",
    "CREATE TABLE progress (runid INTEGER, time REAL, PRIMARY KEY (runid, time), "
    "FOREIGN KEY (runid) REFERENCES runs(id) ON DELETE CASCADE)",
)


def _value(x: Any) -> Any:
    """A row value as SQLite stores it: NaN and missing values become NULL."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return None
    return x


def run_status(row: dict[str, Any]) -> int:
    """OMPL status index of a run: exact solution; timeout when its message names the time
    limit; crash when it is an exception's (``SomeError: …``); unknown otherwise."""
    if row.get("success"):
        return EXACT
    message = str(row.get("message") or "")
    if "time limit" in message:
        return TIMEOUT
    return CRASH if re.match(r"^\w+(Error|Exception): ", message) else UNKNOWN


def write_arena_db(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str], *,
                   experiment: str, time_limit: float, version: str = "mcdpr-gym") -> Path:
    """Write batch ``rows`` (the dicts of :mod:`planners.batch`) as a Planner Arena database.
    A device or a pipe (``/dev/null``), which SQLite cannot open as a database, gets the bytes
    of one built in a temporary folder."""
    path = Path(path)
    with atomic_target(path) as target:
        if target.is_file():
            _fill_db(target, rows, experiment, time_limit, version)
        else:
            with tempfile.TemporaryDirectory() as folder:
                db = Path(folder) / "arena.db"
                _fill_db(db, rows, experiment, time_limit, version)
                with open(db, "rb") as src, open(target, "wb") as dst:
                    shutil.copyfileobj(src, dst)
    return path


def _fill_db(path: Path, rows: Sequence[dict[str, Any]], experiment: str, time_limit: float,
             version: str) -> None:
    """Create the OMPL benchmark schema in the new database file ``path`` and insert ``rows``."""
    planners = list(dict.fromkeys(r["planner"] for r in rows))
    n_runs = max((sum(r["planner"] == p for r in rows) for p in planners), default=0)
    total = sum(_value(r.get("wall_time_s")) or 0.0 for r in rows)
    with contextlib.closing(sqlite3.connect(path)) as conn:
        for statement in SCHEMA:
            conn.execute(statement)
        conn.executemany("INSERT INTO enums VALUES (?, ?, ?)",
                         [("status", k, s) for k, s in enumerate(STATUS)])
        conn.execute("INSERT INTO experiments VALUES (NULL, ?, ?, ?, 0, ?, ?, ?, ?, ?, 0, ?)",
                     (experiment, total, time_limit, n_runs, version, platform.node(),
                      platform.processor() or platform.machine(),
                      datetime.datetime.now().isoformat(timespec="seconds"),
                      "paper-style scenarios, seeds as in the runs' seed column"))
        ids = {}
        for p in planners:
            cur = conn.execute("INSERT INTO plannerConfigs VALUES (NULL, ?, '')",
                               (f"geometric_{p}",))
            ids[p] = cur.lastrowid
        cols = ", ".join(["experimentid", "plannerid", "solved", "status"]
                         + [c for c, _, _ in RUN_COLUMNS])
        marks = ", ".join("?" * (4 + len(RUN_COLUMNS)))
        conn.executemany(f"INSERT INTO runs ({cols}) VALUES ({marks})", [
            (1, ids[r["planner"]], int(bool(r["success"])), run_status(r))
            + tuple(_value(r.get(key)) for _, _, key in RUN_COLUMNS) for r in rows])
        conn.commit()
