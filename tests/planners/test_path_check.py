"""The untimed path is checked and repaired before toppra times it.

The bases' splines stray from the straight RRT edges near corners, and most repair rounds of the
dense re-check were spent on that (a base clipping an obstacle, docs/planner.md "Repair before
timing"). Those constraints depend on the path alone, so :func:`planners.collaborative.
path_violations` finds them without a timing, and each round it repairs saves a toppra run.
"""

from __future__ import annotations

import numpy as np
import pytest

import planners.collaborative as collaborative
from mcdpr_gym.scenario import scenario_from_seed
from planners.timing import MotionPath

SEED = 7  # a paper scenario whose first smoothed path clips an obstacle (one attempt)


@pytest.fixture(scope="module")
def first_path():
    """The checker and the arguments of the first ``smooth_and_check`` of seed ``SEED``'s plan,
    and the plan."""
    seen = []
    original = collaborative.smooth_and_check

    def spy(checker, t, bases_xy, ee, theta0, deadline=None):
        seen.append((checker, t.copy(), bases_xy.copy(), ee.copy(), theta0.copy()))
        return original(checker, t, bases_xy, ee, theta0, deadline=deadline)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(collaborative, "smooth_and_check", spy)
        plan = collaborative.plan_scenario(scenario_from_seed(SEED), seed=SEED, time_limit=60,
                                           max_iterations=100_000)
    return seen[0], plan


def test_the_path_check_flags_what_the_dense_check_flags_at_the_same_states(first_path):
    (checker, t, bases_xy, ee, theta0), _ = first_path
    path = MotionPath(t, bases_xy, ee, theta0, checker.preset.robot)
    traj = collaborative.time_path(path, t, collaborative.DENSE_DT)
    dense, _ = collaborative.dense_violations(checker, traj)
    on_path, msg = collaborative.path_violations(checker, path, traj.s)
    assert on_path.any(), "this path breaks a constraint at its dense samples"
    assert msg.startswith("smoothed path breaks ")
    assert not np.any(on_path & ~dense)  # the same states: nothing the dense check passes
    only_dense = dense & ~on_path  # eq. 7, the one constraint left to the timed check
    load = collaborative.inertial_tipping_moments(traj.bases, traj.base_acc,
                                                  checker.preset.robot)
    assert not np.any(checker.ee_feasible(traj.bases[only_dense], traj.ee[only_dense],
                                          tip_load=load[only_dense]))


@pytest.fixture
def timed(monkeypatch):
    """The knot counts of the paths that toppra times (``collaborative.time_path``), in order."""
    seen = []
    original = collaborative.time_path

    def spy(path, t_way, dt_sample):
        seen.append(len(t_way))
        return original(path, t_way, dt_sample)

    monkeypatch.setattr(collaborative, "time_path", spy)
    return seen


def test_a_path_repaired_before_timing_is_timed_once(first_path, timed):
    (checker, t, bases_xy, ee, theta0), plan = first_path
    _, _, new_ee, path_rounds, rounds, msg = collaborative.smooth_and_check(
        checker, t, bases_xy, ee, theta0)
    assert msg == ""
    assert path_rounds >= 1 and rounds == 0
    assert timed == [len(new_ee)]  # one toppra run, of the repaired path
    assert len(new_ee) > len(ee)  # the repair's knots
    assert plan.success and plan.stats["attempts"] == 1
    assert plan.stats["path_repair_rounds"] == path_rounds
    assert plan.stats["repair_rounds"] == 0


def test_the_last_round_is_timed_whatever_the_path_shows(first_path, timed, monkeypatch):
    (checker, t, bases_xy, ee, theta0), _ = first_path

    def always_bad(checker, path, u):
        bad = np.zeros(len(u), dtype=bool)
        bad[len(u) // 2] = True
        return bad, "smoothed path breaks something"

    monkeypatch.setattr(collaborative, "path_violations", always_bad)
    *_, path_rounds, rounds, msg = collaborative.smooth_and_check(checker, t, bases_xy, ee,
                                                                  theta0)
    assert path_rounds == collaborative.PATH_REPAIR_ROUNDS and rounds == 0
    assert len(timed) == 1  # the dense re-check decides, as before the path check
    assert not msg.startswith("smoothed path")


def test_no_timing_starts_after_the_deadline(first_path, timed):
    (checker, t, bases_xy, ee, theta0), _ = first_path
    with pytest.raises(collaborative.OutOfTime, match="before the trajectory was timed"):
        collaborative.smooth_and_check(checker, t, bases_xy, ee, theta0,
                                       deadline=collaborative.Deadline(0.0))
    assert timed == []  # toppra never ran


def test_path_repairs_that_do_not_pay_stop_and_keep_the_best_waypoints(first_path, timed,
                                                                        monkeypatch):
    """Repairs whose broken part of the path grows (here the flagged points quadruple every
    round) stop after the first, and the waypoints with the least broken part, the first ones,
    are timed."""
    (checker, t, bases_xy, ee, theta0), _ = first_path
    calls = []

    def growing(checker, path, u):
        bad = np.zeros(len(u), dtype=bool)
        bad[: 5 * 4 ** len(calls)] = True
        calls.append(int(bad.sum()))
        return bad, "smoothed path breaks something"

    monkeypatch.setattr(collaborative, "path_violations", growing)
    _, new_xy, new_ee, path_rounds, rounds, _ = collaborative.smooth_and_check(
        checker, t, bases_xy, ee, theta0)
    assert calls == [5, 20] and path_rounds == 1 and rounds == 0
    np.testing.assert_array_equal(new_ee, ee)  # the first waypoints, not the repaired ones
    np.testing.assert_array_equal(new_xy, bases_xy)
    assert timed == [len(ee)]


def test_the_broken_extent_is_a_length_of_the_path():
    """:func:`planners.collaborative._broken_extent` on a straight path: the travel over the
    flagged steps [m], the same (within 2 %) for the same stretch of the path before and after
    knots are inserted into it, which changes the clock and the samples that cover it."""
    from mcdpr_gym.config import get_preset

    robot = get_preset("paper").robot
    t = np.arange(5) * 0.2
    xy = np.stack([np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
                   + [0.1 * k, 0.0] for k in range(5)])
    ee = np.tile([1.0, 1.0, 0.8], (5, 1)) + np.arange(5)[:, None] * [0.1, 0.0, 0.0]
    path = MotionPath(t, xy, ee, np.zeros(4), robot)
    u = np.linspace(0.0, 0.8, 801)
    bad = (u >= 0.3) & (u < 0.5)
    st = path.state(u)
    want = sum(np.linalg.norm(st["p"][i + 1] - st["p"][i], axis=-1).sum()
               + np.linalg.norm(st["P"][i + 1] - st["P"][i]) for i in np.flatnonzero(bad))
    got = collaborative._broken_extent(path, u, bad)
    assert got == pytest.approx(want, rel=1e-12) and got > 0.0
    t2, xy2 = collaborative.insert_midpoints(t, xy, np.array([1, 2]))
    _, ee2 = collaborative.insert_midpoints(t, ee, np.array([1, 2]))
    path2 = MotionPath(t2, xy2, ee2, np.zeros(4), robot)
    u2 = np.linspace(0.0, t2[-1], 1201)
    s2 = path2.state(u2)
    s1 = path.state(u)
    # the same stretch of the path (the same points of it), twice as long on the clock
    lo, hi = s1["P"][bad][0, 0], s1["P"][bad][-1, 0]
    bad2 = (s2["P"][:, 0] >= lo - 1e-12) & (s2["P"][:, 0] <= hi + 1e-12)
    assert collaborative._broken_extent(path2, u2, bad2) == pytest.approx(got, rel=0.02)


def test_no_timed_repair_starts_after_the_deadline(first_path, timed, monkeypatch):
    """The deadline passes during the first timing and its dense check fails: the trajectory is
    returned with the dense check's message, with no repair and no second timing."""
    (checker, t, bases_xy, ee, theta0), _ = first_path

    class PassesWhenTimed(collaborative.Deadline):
        def passed(self) -> bool:
            return bool(timed)  # not before the first timing, always after it

    def always_bad(checker, traj):
        return np.ones(len(traj.t), dtype=bool), "dense trajectory breaks something"

    monkeypatch.setattr(collaborative, "dense_violations", always_bad)
    monkeypatch.setattr(collaborative, "path_violations",
                        lambda checker, path, u: (np.zeros(len(u), dtype=bool), ""))
    traj, _, new_ee, path_rounds, rounds, msg = collaborative.smooth_and_check(
        checker, t, bases_xy, ee, theta0, deadline=PassesWhenTimed(60.0))
    assert msg == "dense trajectory breaks something" and traj is not None
    assert (path_rounds, rounds) == (0, 0) and timed == [len(ee)]
    np.testing.assert_array_equal(new_ee, ee)


def test_a_deadline_passed_inside_a_repair_returns_the_last_timed_trajectory(first_path, timed,
                                                                             monkeypatch):
    """The dense check fails, a timed repair runs, and the deadline passes inside it: no second
    timing; the first trajectory comes back with its waypoints and message."""
    (checker, t, bases_xy, ee, theta0), _ = first_path
    repaired = []

    class PassesInRepair(collaborative.Deadline):
        def passed(self) -> bool:
            return bool(repaired)

    original = collaborative._repair

    def repair(*args):
        repaired.append(1)
        return original(*args)

    monkeypatch.setattr(collaborative, "_repair", repair)
    monkeypatch.setattr(collaborative, "dense_violations",
                        lambda checker, traj: (np.arange(len(traj.t)) == 5, "breaks it"))
    monkeypatch.setattr(collaborative, "path_violations",
                        lambda checker, path, u: (np.zeros(len(u), dtype=bool), ""))
    traj, new_xy, new_ee, path_rounds, rounds, msg = collaborative.smooth_and_check(
        checker, t, bases_xy, ee, theta0, deadline=PassesInRepair(60.0))
    assert timed == [len(ee)] and repaired == [1]
    assert msg == "breaks it" and (path_rounds, rounds) == (0, 0)
    np.testing.assert_array_equal(new_ee, ee)
    np.testing.assert_array_equal(new_xy, bases_xy)
    assert len(traj.t) > 5
