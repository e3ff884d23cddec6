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


def test_no_help_shows_a_default_twice_or_a_default_of_none(capsys):
    """Every subcommand's ``--help``: no "(default: None)" / "(default: False)", and no flag
    with two "(default: …)" (``mcdpr dagger`` had both)."""
    import re

    from mcdpr_gym.cli import build_parser

    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    for name, sub in commands.items():
        text = re.sub(r"\s+", " ", sub.format_help())
        assert "(default: None)" not in text and "(default: False)" not in text, name
        for flag in re.split(r" (?=--[a-z])", text):
            assert flag.count("(default:") <= 1, (name, flag[:120])
        for action in sub._actions:  # every option explained (train --seed had no help at all)
            assert action.help, (name, action.option_strings or action.dest)


def test_info_prints_robot_scenario_and_gamma():
    r = mcdpr("info", "--preset", "paper")
    assert r.returncode == 0, r.stderr
    for text in ("t_max", "obstacle 9", "γ = γ_k + γ_s", "eq. 7"):
        assert text in r.stdout
    params = r.stdout.split("parameters")[1].split("\n\n")[0].splitlines()[1:]
    starts = {len(line) - len(line.split(maxsplit=1)[1]) for line in params}
    assert len(params) > 30 and len(starts) == 1, starts  # the values in one column


def test_scenario_writes_a_valid_file(tmp_path):
    out = tmp_path / "s.json"
    r = mcdpr("scenario", "--seed", "4", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["seed"] == 4
    assert mcdpr("scenario", "--check", str(out)).returncode == 0


@pytest.mark.parametrize("args,needle", [
    (("info", "--preset", "nope"), "preset 'nope'"),
    (("info", "--seed", "abc"), "invalid int value"),
    (("scenario", "--seed", "-3", "--out", "x.json"), "--seed = -3"),  # the flag, by name
    (("info", "--seed", "-1"), "--seed = -1"),
    (("info", "--seed", str(2**64)), "expected an integer in [0, 2^64 - 1]"),  # as plan's bound
    (("scenario", "--seed", str(10**30), "--out", "x.json"), "--seed = 1" + "0" * 30),
    (("scenario", "--check", "missing.json"), "missing.json: cannot read"),
    (("scenario",), "give --out FILE"),
    (("scenario", "--check", "s.json", "--out", "t.json"), "--out would be ignored"),
    (("scenario", "--check", "s.json", "--seed", "0", "--preset", "paper"),
     "--seed, --preset would be ignored"),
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


# -- --out checked before any work (issue 18, item 8) -------------------------------------------

def _bad_outs(tmp_path):
    (tmp_path / "a_file").write_text("")
    (tmp_path / "a_dir").mkdir()
    return {"an existing folder": (tmp_path / "a_dir", "is a folder"),
            "a file used as a folder": (tmp_path / "a_file" / "x.json", "not a folder")}


def test_plan_checks_out_before_planning(tmp_path, monkeypatch, capsys):
    import planners.collaborative
    from mcdpr_gym.cli import main

    def never(*args, **kwargs):
        raise AssertionError("planned before checking --out")

    monkeypatch.setattr(planners.collaborative, "plan_scenario", never)
    for case, (out, needle) in _bad_outs(tmp_path).items():
        assert main(["plan", "--seed", "0", "--out", str(out)]) == 2, case
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0] and "--out" in err[0], (case, err)


def test_scenario_and_plot_check_out_first(tmp_path, capsys):
    from mcdpr_gym.cli import main

    for case, (out, needle) in _bad_outs(tmp_path).items():
        assert main(["scenario", "--seed", "0", "--out", str(out)]) == 2, case
        assert needle in capsys.readouterr().err, case
    plan = tmp_path / "missing-plan.json"  # --out is checked before the plan is read
    assert main(["plot", str(plan), "--out", str(tmp_path / "a_file")]) == 2
    assert "--out" in capsys.readouterr().err
    deep = tmp_path / "new" / "dirs" / "s.json"  # a missing parent is made
    assert main(["scenario", "--seed", "0", "--out", str(deep)]) == 0 and deep.is_file()


# -- bad input files: exit 2 with one line naming the file (issue 18, items 14-17) --------------

def _scenario_with(tmp_path, name, change):
    from mcdpr_gym.scenario import scenario_from_seed

    doc = scenario_from_seed(1).to_dict()
    change(doc)
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def test_bad_scenario_files_exit_2_naming_the_file(tmp_path, capsys):
    from mcdpr_gym.cli import main

    def obstacles(n):
        return lambda d: d.update(obstacles=[[0.1 * k, 0.0, 0.01, 0.4] for k in range(n)])

    cases = {
        "string.json": (lambda d: d["arena"].__setitem__(2, "10.0"), "not strings"),
        "bool.json": (lambda d: d["ee_start"].__setitem__(2, True), "not strings or booleans"),
        "huge.json": (lambda d: d["ee_start"].__setitem__(2, 1e308), "within"),
        "bigint.json": (lambda d: d["params"].update(r_m=10**400), "params.r_m"),
        "preset.json": (lambda d: d.update(preset=["paper"]), "preset"),
        "many.json": (obstacles(600), "at most 500"),
    }
    for name, (change, needle) in cases.items():
        path = _scenario_with(tmp_path, name, change)
        assert main(["scenario", "--check", str(path)]) == 2, name
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and name in err[0] and needle in err[0], (name, err)
    raw = {"deep.json": b"[" * 100_000, "latin1.json": b'{"arena": "\xe9"}',
           "nan.json": b'{"arena": NaN}',
           # a plan file (accepted for its scenario) without one: were tracebacks
           "plan_noscn.json": b'{"schema": "mcdpr-plan/1"}',
           "plan_scnlist.json": b'{"schema": "mcdpr-plan/1", "scenario": [1]}',
           "plan_params.json": b'{"schema": "mcdpr-plan/1", "scenario": {}, "params": [1]}'}
    for name, data in raw.items():
        (tmp_path / name).write_bytes(data)
        assert main(["scenario", "--check", str(tmp_path / name)]) == 2, name
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and name in err[0], (name, err)
    assert main(["scenario", "--check", "/dev/zero"]) == 2  # bounded read, no MemoryError
    assert "/dev/zero: larger than the limit" in capsys.readouterr().err


def test_a_reader_that_leaves_early_ends_the_command_quietly():
    """``mcdpr info | head -1``: the pipe's reader is gone before the output is written; the
    command stops with exit 1 and no BrokenPipeError traceback on stderr."""
    import os

    read, write = os.pipe()
    os.close(read)  # the reader has left before the first line
    try:
        r = subprocess.run([sys.executable, "-m", "mcdpr_gym.cli", "info", "--preset", "paper"],
                           stdout=write, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
