"""Journals of batch runs (issue 18 item 11): lines of the wrong shape or encoding never crash a
resume, and two runs on one output folder do not both run."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from mcdpr_gym.execution import Journal, JournalInUse, journal_lock, run_journaled

GOOD = {"spec": {"seed": 1}, "row": {"seed": 1, "value": 2.0}}


@pytest.mark.parametrize("bad", [b"{}", b"[1, 2]", b'"text"', b'{"spec": {"seed": 2}, "row": "x"}',
                                 b'{"spec": [1], "row": {}}', b"\xff\xfe not utf-8",
                                 b'{"spec": {"seed": 3}}', b"[" * 5000])
def test_a_bad_journal_line_is_skipped_and_named(tmp_path, capsys, bad):
    path = tmp_path / "runs.jsonl"
    path.write_bytes(json.dumps(GOOD).encode() + b"\n" + bad + b"\n")
    book = Journal(path)
    assert book.get({"seed": 1}) == GOOD["row"]
    assert len(book.rows) == 1
    err = capsys.readouterr().err
    assert str(path) in err and "line(s) (2)" in err


def test_a_resume_reruns_the_skipped_runs(tmp_path):
    path = tmp_path / "runs.jsonl"
    path.write_bytes(json.dumps(GOOD).encode() + b'\n{"spec": {"seed": 2}, "row": "x"}\n')
    rows = run_journaled(lambda t: {"seed": t, "value": float(t)}, [1, 2],
                         [{"seed": 1}, {"seed": 2}], lambda i, m: {"seed": i}, journal=path,
                         progress=False, jobs=1)
    assert rows == [GOOD["row"], {"seed": 2, "value": 2.0}]


def test_two_runs_on_one_journal_do_not_both_run(tmp_path):
    path = tmp_path / "runs.jsonl"
    holder = textwrap.dedent(f"""
        import sys, time
        from mcdpr_gym.execution import journal_lock
        with journal_lock({str(path)!r}):
            print("locked", flush=True)
            time.sleep(30)
    """)
    proc = subprocess.Popen([sys.executable, "-c", holder], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        with pytest.raises(JournalInUse, match="in use by another run"):
            run_journaled(lambda t: {"seed": t}, [1], [{"seed": 1}], lambda i, m: {},
                          journal=path, progress=False, jobs=1)
        assert not path.exists()  # nothing ran
    finally:
        proc.kill()
        proc.wait()
    with journal_lock(path):  # released with the process
        pass


def test_a_second_batch_on_the_same_out_exits_2(tmp_path):
    out = tmp_path / "b"
    holder = textwrap.dedent(f"""
        import time
        from mcdpr_gym.execution import journal_lock
        with journal_lock({str(out / "runs.jsonl")!r}):
            print("locked", flush=True)
            time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", holder], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        r = subprocess.run([sys.executable, "-m", "mcdpr_gym.cli", "batch", "--runs", "1",
                            "--planners", "adaptive-rrt", "--out", str(out)],
                           capture_output=True, text=True, timeout=120, check=False)
        assert r.returncode == 2, r.stderr
        assert "in use by another run" in r.stderr and "Traceback" not in r.stderr
        assert not (out / "runs.csv").exists()
    finally:
        proc.kill()
        proc.wait()
