"""A batch whose parent process is killed with SIGKILL leaves no process behind: neither its
spawned workers nor multiprocessing's resource tracker (issue 18, item 12)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="reads the process table from /proc")


def _group(pgid: int) -> dict[int, str]:
    """Live processes of process group ``pgid``: ``{pid: command line}`` (zombies left out)."""
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # ended meanwhile
            continue
        fields = stat.rsplit(")", 1)[1].split()  # after "pid (comm)": state, ppid, pgrp, ...
        if int(fields[2]) == pgid and fields[0] != "Z":
            out[int(entry.name)] = cmd
    return out


def _wait_for(predicate, timeout: float, every: float = 0.1) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(every)
    return predicate()


def test_sigkill_of_a_batch_leaves_no_worker_or_resource_tracker(tmp_path):
    # goal-bias-rrt plans for its whole 60 s on these scenarios: the workers are busy when killed
    proc = subprocess.Popen(
        [sys.executable, "-m", "mcdpr_gym.cli", "batch", "--runs", "4", "--planners",
         "goal-bias-rrt", "--first-seed", "5", "--time-limit", "60", "--jobs", "2",
         "--out", str(tmp_path / "out")],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        started = _wait_for(lambda: sum("multiprocessing" in c
                                        for c in _group(proc.pid).values()) >= 3, 120)
        assert started, _group(proc.pid)  # two workers and the resource tracker
        assert any("resource_tracker" in c for c in _group(proc.pid).values())
        os.kill(proc.pid, signal.SIGKILL)  # the parent only, as the OOM killer would
        proc.wait()
        gone = _wait_for(lambda: not _group(proc.pid), 10)
        assert gone, f"left running: {_group(proc.pid)}"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
