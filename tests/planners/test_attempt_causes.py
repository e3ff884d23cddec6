"""scripts/attempt_causes.py: failed attempts counted by cause, bad seeds a clear error."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "attempt_causes", Path(__file__).parents[2] / "scripts" / "attempt_causes.py")
assert _spec is not None and _spec.loader is not None
attempt_causes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(attempt_causes)


def test_causes_drop_times_and_indices_so_alike_failures_count_together():
    broke = "smoothing: dense trajectory breaks base_obstacle (eq. 3)"
    a = attempt_causes.cause(broke + " at t = 19.00 s")
    b = attempt_causes.cause(broke + " at t = 7.30 s")
    assert a == b == broke
    c = attempt_causes.cause("end-effector: no feasible end-effector cell at waypoint 26 "
                             "(eq. 5–7)")
    assert c == "end-effector: no feasible end-effector cell (eq. 5–7)"
    assert attempt_causes.cause("rrt: base search stopped by the time limit after 5 iterations, "
                                "3 vertices") == "rrt: base search stopped by the time limit"


def test_one_seed_is_planned_and_counted(capsys):
    assert attempt_causes.main(["--seeds", "2"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("1 seeds: 1 solved") and "failed attempts:" in out


@pytest.mark.parametrize("seeds", ["9-3", "abc", "-1", "1,,2", ""])
def test_bad_seeds_exit_2_with_one_line(capsys, seeds):
    assert attempt_causes.main(["--seeds", seeds]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"attempt_causes: error: --seeds {seeds}: ")
    assert "expected A-B" in err[0]
