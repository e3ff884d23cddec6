"""``mcdpr demos`` and ``mcdpr benchmark`` on a folder whose journal another run holds: exit 2
with one line on stderr, as ``mcdpr batch`` (tests/test_journal.py), and nothing run."""

from __future__ import annotations

import subprocess
import sys

import pytest

from mcdpr_gym.execution import journal_lock


def _mcdpr(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mcdpr_gym.cli", *args], capture_output=True,
                          text=True, timeout=300, check=False)


def _one_line_exit_2(r: subprocess.CompletedProcess[str]) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    return lines[0]


def test_benchmark_on_a_folder_in_use_exits_2(tmp_path):
    out = tmp_path / "bench"
    with journal_lock(out / "episodes.jsonl"):  # flock: a second open file conflicts
        line = _one_line_exit_2(_mcdpr("benchmark", "--agents", "zero", "--episodes", "1",
                                       "--max-episode-steps", "5", "--jobs", "1", "--quiet",
                                       "--out", str(out)))
    assert "in use by another run" in line and str(out) in line
    assert not (out / "episodes.jsonl").exists() and not (out / "table.md").exists()


def test_demos_on_a_work_folder_in_use_exits_2(tmp_path, monkeypatch):
    pytest.importorskip("minari", reason="the learn extra is not installed")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    work = tmp_path / "work"
    with journal_lock(work / "demos.jsonl"):
        line = _one_line_exit_2(_mcdpr("demos", "--episodes", "1", "--time-limit", "1",
                                       "--jobs", "1", "--quiet", "--out", "mcdpr/test/lock-v0",
                                       "--work", str(work)))
    assert "in use by another run" in line and str(work) in line
    assert not (work / "demos.jsonl").exists()
    assert not (tmp_path / "datasets" / "mcdpr" / "test" / "lock-v0").exists()
