"""`.ci/run` must fail when any of its steps fails, an install included.

The script runs against fake ``python3``, ``python`` and ``pip`` commands on ``PATH`` that log every
call; ``pip install torch…`` fails. The script must exit non-zero and never reach pytest.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

CI = Path(__file__).resolve().parents[1] / ".ci" / "run"

FAKE = """#!/usr/bin/env bash
echo "$(basename "$0") $*" >> "$CI_LOG"
if [ "$(basename "$0")" = python3 ] && [ "$1 $2" = "-m venv" ]; then
  mkdir -p "$3/bin" && : > "$3/bin/activate"
fi
case " $(basename "$0") $* " in *" $FAIL_ON "*) exit 1 ;; esac
exit 0
"""


def _run_ci(tmp_path: Path, fail_on: str) -> tuple[int, str]:
    repo = tmp_path / "repo"
    (repo / ".ci").mkdir(parents=True)
    shutil.copy(CI, repo / ".ci" / "run")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name in ("python3", "python", "pip", "ruff", "mypy"):
        path = bin_dir / name
        path.write_text(FAKE)
        path.chmod(path.stat().st_mode | stat.S_IEXEC)
    log = tmp_path / "calls.log"
    env = {"PATH": f"{bin_dir}:/usr/bin:/bin", "CI_LOG": str(log), "FAIL_ON": fail_on,
           "HOME": os.environ.get("HOME", str(tmp_path))}
    proc = subprocess.run(["bash", str(repo / ".ci" / "run")], env=env, capture_output=True,
                          text=True, timeout=60, check=False)
    return proc.returncode, log.read_text() if log.exists() else ""


@pytest.mark.parametrize("fail_on", ["torch==2.13.0", "-e", "check", "mypy"])
def test_ci_stops_when_a_step_fails(tmp_path, fail_on):
    rc, calls = _run_ci(tmp_path, fail_on)
    assert rc != 0, calls
    assert "-m pytest" not in calls, calls


def test_ci_runs_the_tests_when_every_step_passes(tmp_path):
    rc, calls = _run_ci(tmp_path, fail_on="no-such-argument")
    assert rc == 0, calls
    assert "python -m pytest" in calls
    assert "mypy" in calls and "ruff check ." in calls
