"""The mcdpr command line, run as a user would: a subprocess, exit codes, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def mcdpr(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mcdpr_gym.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=120)


def test_help_lists_commands():
    r = mcdpr("--help")
    assert r.returncode == 0 and "info" in r.stdout and "scenario" in r.stdout


def test_info_prints_robot_scenario_and_gamma():
    r = mcdpr("info", "--preset", "paper")
    assert r.returncode == 0, r.stderr
    for text in ("t_max", "obstacle 9", "γ = γ_k + γ_s", "eq. 7"):
        assert text in r.stdout


def test_scenario_writes_a_valid_file(tmp_path):
    out = tmp_path / "s.json"
    r = mcdpr("scenario", "--seed", "4", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["seed"] == 4
    assert mcdpr("scenario", "--check", str(out)).returncode == 0


@pytest.mark.parametrize("args,needle", [
    (("info", "--preset", "nope"), "preset 'nope'"),
    (("info", "--seed", "abc"), "invalid int value"),
    (("scenario", "--seed", "-3", "--out", "x.json"), "seed = -3"),
    (("scenario", "--check", "missing.json"), "missing.json: cannot read"),
    (("scenario",), "give --out FILE"),
    (("frobnicate",), "invalid choice"),
])
def test_user_errors_exit_2_with_one_line(tmp_path, args, needle):
    r = mcdpr(*args, cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr


def test_bad_scenario_file_exits_2(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"schema": "mcdpr-scenario/1", "arena": [0, 0, 1, 1]}))
    r = mcdpr("scenario", "--check", str(bad))
    assert r.returncode == 2 and "missing field" in r.stderr
