"""The compiled RRT loop (planners/rrt_kernels.py) against the Python loop of planners/rrt.py,
which stays the reference: kernel by kernel on random trees, and whole searches byte for byte."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from mcdpr_gym.config import get_preset
from mcdpr_gym.scenario import scenario_from_seed
from planners import rrt_kernels as K
from planners.rrt import BaseRRT, Tree
from planners.samplers import SAMPLERS, AdaptiveSampler, MixtureSampler, SamplingContext
from planners.validity import Checker

PRESET = get_preset("paper")


def _random_tree(rng: np.random.Generator, n: int, checker: Checker) -> Tree:
    """A tree of ``n`` random vertices with random statistics (not a grown one: the kernels
    must agree on any contents)."""
    tree = Tree(capacity=max(4, n))
    lo, hi = checker.lower, checker.upper
    goal = np.asarray(checker.scenario.bases_goal, dtype=float)
    for k in range(n):
        pos = rng.uniform(lo, hi, (4, 2))
        snap = rng.uniform(size=4) < 0.2
        pos[snap] = goal[snap]
        d = rng.normal(size=(4, 2))
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        tree.add(pos, d, rng.uniform(-np.pi, np.pi, 4), max(k - 1, -1), rng.uniform(0, 20),
                 snap, np.zeros(3))
    tree.tries[:n] = rng.integers(0, 6, (n, 4))
    tree.fails[:n] = np.minimum(tree.tries[:n], rng.integers(0, 6, (n, 4)))
    tree.goal_extended[:n] = rng.uniform(size=(n, 4)) < 0.7
    return tree


def _fixed(checker: Checker) -> tuple:
    lim = PRESET.constraints
    return (checker.lower, checker.upper, checker._obs_xy, checker._clear, float(lim.L_m),
            float(np.cos(lim.beta_max)))


@pytest.fixture(scope="module")
def checker() -> Checker:
    return Checker(scenario_from_seed(3), PRESET)


def test_adaptive_sample_equals_algorithm_2(checker: Checker) -> None:
    """Same draws from the same generator state, and the same state afterwards."""
    rng = np.random.default_rng(0)
    goal = np.array(checker.scenario.bases_goal, dtype=float)
    for trial in range(300):
        tree = _random_tree(rng, int(rng.integers(1, 30)), checker)
        lo = int(rng.integers(0, tree.n))
        p = int(rng.integers(lo, tree.n))
        ctx = SamplingContext(goal=goal, lower=checker.lower, upper=checker.upper,
                              r_gc=PRESET.planner.r_gc, parent=p, positions=tree.pos,
                              goal_extended=tree.goal_extended, tries=tree.tries,
                              fails=tree.fails, active_from=lo)
        a, b = np.random.default_rng(trial), np.random.default_rng(trial)
        want = AdaptiveSampler().sample(a, ctx)
        got = np.empty((4, 2))
        K.adaptive_sample_alg2(b, goal, checker.lower, checker.upper, PRESET.planner.r_gc, p,
                               tree.pos, tree.goal_extended, tree.tries, tree.fails, lo, tree.n,
                               got)
        assert got.tobytes() == want.tobytes()
        assert a.uniform() == b.uniform()


def test_steer_equals_algorithm_3_near_the_snap_radius(checker: Checker) -> None:
    rng = np.random.default_rng(1)
    rrt = BaseRRT(checker, PRESET, AdaptiveSampler())
    goal = np.array(checker.scenario.bases_goal, dtype=float)
    eta = PRESET.planner.eta
    for _ in range(500):
        tree = _random_tree(rng, 1, checker)
        # samples at and around η, and new positions around SNAP·η from the goal
        u = rng.normal(size=(4, 2))
        u /= np.linalg.norm(u, axis=-1, keepdims=True)
        tree.pos[0] = goal + u * eta * rng.choice([0.49, 0.5, 0.51, 1.0, 1.5], (4, 1))
        M_rand = tree.pos[0] + u * eta * rng.choice([0.0, 0.999999, 1.0, 1.000001, 3.0], (4, 1))
        want_M, want_a = rrt._steer(tree, 0, M_rand, goal)
        got_M, got_a = np.empty((4, 2)), np.empty(4, dtype=bool)
        K.steer_alg3(tree.pos[0], M_rand, tree.arrived[0], goal, eta, got_M, got_a)
        assert got_M.tobytes() == want_M.tobytes() and np.array_equal(got_a, want_a)


def test_choose_parent_and_edge_checks_equal_the_python_loop(checker: Checker) -> None:
    rng = np.random.default_rng(2)
    rrt = BaseRRT(checker, PRESET, AdaptiveSampler())
    pl = PRESET.planner
    lower, upper, obs_xy, clear, L_m, cos_beta = _fixed(checker)
    chosen_other = 0
    for _ in range(200):
        tree = _random_tree(rng, int(rng.integers(2, 40)), checker)
        # a candidate close to some vertices, so that several parents are in range
        near = int(rng.integers(0, tree.n))
        M1 = tree.pos[near] + rng.normal(scale=0.3 * pl.eta, size=(4, 2))
        tree.pos[: tree.n] = M1 + rng.normal(scale=0.4 * pl.eta, size=(tree.n, 4, 2))
        arrived_new = tree.arrived[near] | (rng.uniform(size=4) < 0.3)
        lo = int(rng.integers(0, near + 1))
        want = rrt._choose_parent(tree, near, M1, arrived_new, lo)
        st = np.zeros(K.STATE_SIZE, dtype=np.int64)
        got = K.choose_parent(tree.pos, tree.direction, tree.cost, tree.arrived, lo, tree.n,
                              near, M1, arrived_new, pl.eta, pl.r_c, lower, upper, obs_xy,
                              clear, L_m, cos_beta, st)
        assert got == want
        chosen_other += got != near
        flags = K.edge_violations(tree.pos[near], tree.direction[near], M1, lower, upper,
                                  obs_xy, clear, L_m, cos_beta)
        assert np.array_equal(flags, rrt._edge_violations(tree, near, M1))
    assert chosen_other > 10  # the rewiring branch was exercised, not only "keep near"


@pytest.mark.parametrize("partial", [0, 1])
@pytest.mark.parametrize("sampler", ["adaptive", "goal-bias", "uniform"])
@pytest.mark.parametrize("seed", [0, 2])
def test_compiled_search_equals_the_python_loop_byte_for_byte(sampler: str, seed: int,
                                                              partial: int) -> None:
    """Also with ``PlannerConfig.partial_steps`` on (``partial = 1``)."""
    scn = scenario_from_seed(seed)
    preset = PRESET.with_params({"partial_steps": partial})
    out = []
    for use in (True, False):
        chk = Checker(scn, preset, use_kernels=use)
        res = BaseRRT(chk, preset, SAMPLERS[sampler](), max_iterations=2500).solve(
            np.random.default_rng(seed), 600.0)
        t = res.tree
        out.append((res.success, res.message, res.iterations, tuple(res.path), t.n,
                    *(getattr(t, f)[: t.n].tobytes() for f in
                      ("pos", "direction", "heading", "parent", "cost", "arrived",
                       "goal_extended", "tries", "fails", "ee")),
                    chk.collision_checks, chk.ee_checks))
    assert out[0] == out[1]
    assert out[0][4] > 20  # a real search, with a tree


def test_iteration_cap_is_exact_on_the_compiled_loop() -> None:
    chk = Checker(scenario_from_seed(0), PRESET)
    res = BaseRRT(chk, PRESET, SAMPLERS["uniform"](), max_iterations=777).solve(
        np.random.default_rng(0), 600.0)
    assert not res.success and res.iterations == 777 and "777 iterations" in res.message


def test_other_samplers_use_the_python_loop() -> None:
    @dataclass
    class Tagged(AdaptiveSampler):
        calls: int = 0

        def sample(self, rng: np.random.Generator, ctx: SamplingContext) -> np.ndarray:
            self.calls += 1
            return super().sample(rng, ctx)

    assert K.sampler_kind(Tagged()) is None and K.sampler_kind(AdaptiveSampler()) == K.ADAPTIVE
    sampler = Tagged()
    res = BaseRRT(Checker(scenario_from_seed(2), PRESET), PRESET, sampler,
                  max_iterations=50).solve(np.random.default_rng(0), 600.0)
    assert sampler.calls == res.iterations > 0


def test_partial_step_keeps_the_flagged_bases_at_near() -> None:
    """:func:`rrt_kernels.partial_step` equals :meth:`BaseRRT._partial_step`: flagged bases back
    at ``near`` with its arrival flags, the others' step untouched."""
    rng = np.random.default_rng(5)
    checker = Checker(scenario_from_seed(3), PRESET)
    for _ in range(100):
        tree = _random_tree(rng, 3, checker)
        near = int(rng.integers(0, 3))
        M1 = tree.pos[near] + rng.normal(scale=0.1, size=(4, 2))
        arrived = tree.arrived[near] | (rng.uniform(size=4) < 0.5)
        bad = rng.uniform(size=4) < 0.5
        want_M, want_a = BaseRRT._partial_step(tree, near, M1, arrived, bad)
        got_M, got_a = M1.copy(), arrived.copy()
        K.partial_step(tree.pos[near], tree.arrived[near], bad, got_M, got_a)
        assert got_M.tobytes() == want_M.tobytes() and np.array_equal(got_a, want_a)
        assert np.array_equal(got_M[bad], tree.pos[near][bad])
        assert np.array_equal(got_M[~bad], M1[~bad]) and np.array_equal(got_a[~bad], arrived[~bad])


@pytest.mark.parametrize("lam", [0.0, 0.3])
def test_mixture_sampler_on_both_loops(lam: float) -> None:
    """A proposal pool mixed in at λ: the compiled loop equals the Python loop byte for byte,
    and λ = 0 is the plain adaptive planner's search."""
    scn = scenario_from_seed(4)
    goal = np.asarray(scn.bases_goal, dtype=float)
    start = np.asarray(scn.bases_start, dtype=float)[:, :2]
    rng = np.random.default_rng(9)
    frac = rng.uniform(size=(64, 1, 1))
    pool = start + frac * (goal - start) + rng.normal(scale=0.3, size=(64, 4, 2))
    out = []
    for sampler, use in ((MixtureSampler(pool, lam), True), (MixtureSampler(pool, lam), False),
                         (AdaptiveSampler(), True)):
        chk = Checker(scn, PRESET, use_kernels=use)
        res = BaseRRT(chk, PRESET, sampler, max_iterations=3000).solve(
            np.random.default_rng(4), 600.0)
        out.append((res.success, res.iterations, res.tree.pos[: res.tree.n].tobytes(),
                    chk.collision_checks))
    assert out[0] == out[1]
    assert (out[0] == out[2]) == (lam == 0.0)


def test_mixture_sampler_refuses_bad_input() -> None:
    with pytest.raises(ValueError, match="lam"):
        MixtureSampler(np.zeros((1, 4, 2)), 1.5)
    with pytest.raises(ValueError, match="pool"):
        MixtureSampler(np.zeros((3, 2)), 0.5)
    with pytest.raises(ValueError, match="pool"):
        MixtureSampler(np.full((1, 4, 2), np.nan), 0.5)


@pytest.mark.parametrize("seed", [0, 2, 5])
def test_compiled_shortcut_equals_the_python_one_byte_for_byte(seed: int) -> None:
    """:func:`planners.shortcut.shortcut_path` on an RRT path, jump by jump compiled
    (:func:`planners.rrt_kernels.jump_shortcut`) and in Python: the same states, witnesses,
    directions, headings and checks counted, for jumps that pass and jumps that fail."""
    from planners import shortcut

    scn = scenario_from_seed(seed)
    res = BaseRRT(Checker(scn, PRESET), PRESET, SAMPLERS["adaptive"]()).solve(
        np.random.default_rng(seed), 600.0)
    assert res.success
    pos, ee = res.tree.pos[res.path], res.tree.ee[res.path]
    theta0 = np.asarray(scn.bases_start, dtype=float)[:, 2]
    out, passed = [], 0
    for use in (True, False):
        chk = Checker(scn, PRESET, use_kernels=use)
        rrt = BaseRRT(chk, PRESET, SAMPLERS["adaptive"]())
        jumps = []
        for i in range(0, len(pos) - 1, 3):
            for j in (i + 1, min(i + 6, len(pos) - 1), len(pos) - 1):
                got = shortcut._try_jump(rrt, pos[i], res.tree.direction[res.path[i]],
                                         res.tree.heading[res.path[i]], ee[i], pos[j],
                                         j == len(pos) - 1)
                jumps.append(None if got is None else tuple(np.asarray(a).tobytes()
                                                            for a in got))
        path = shortcut.shortcut_path(rrt, pos, ee, theta0)
        out.append((jumps, path[0].tobytes(), path[1].tobytes(), chk.collision_checks,
                    chk.ee_checks))
        passed = sum(j is not None for j in jumps)
    assert out[0] == out[1]
    assert 0 < passed < len(out[0][0])  # jumps of both kinds were compared


def test_compiled_search_grows_a_full_tree_like_the_python_loop(monkeypatch) -> None:
    """Trees of 4 vertices' capacity: the compiled loop returns ``FULL`` when the arrays are
    full, the caller grows them and calls again; the trees stay those of the Python loop."""
    import planners.rrt as rrt_module

    monkeypatch.setattr(rrt_module, "Tree", lambda: Tree(capacity=4))
    full = []
    grow = K.grow

    def spy(*args):
        out = grow(*args)
        full.append(out == K.FULL)
        return out

    monkeypatch.setattr(K, "grow", spy)
    scn = scenario_from_seed(0)
    out = []
    for use in (True, False):
        chk = Checker(scn, PRESET, use_kernels=use)
        res = BaseRRT(chk, PRESET, SAMPLERS["adaptive"](), max_iterations=2500).solve(
            np.random.default_rng(0), 600.0)
        t = res.tree
        out.append((res.success, res.iterations, tuple(res.path), t.n,
                    *(getattr(t, f)[: t.n].tobytes() for f in ("pos", "heading", "cost", "ee")),
                    chk.collision_checks, chk.ee_checks))
    assert out[0] == out[1]
    assert sum(full) >= 3 and out[0][3] > 16  # grown from 4 to at least 32 vertices
