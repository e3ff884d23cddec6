"""The swept move and turn checks of ``planners.validity.Checker`` against a dense sampling of
the straight moves, on both the compiled kernels and the NumPy reference."""

from __future__ import annotations

import numpy as np
import pytest

from mcdpr_gym.config import get_preset
from mcdpr_gym.model.constraints import BASE_PAIRS
from mcdpr_gym.scenario import Scenario, scenario_from_seed
from planners.validity import Checker

S = np.linspace(0.0, 1.0, 2001)  # dense samples of each move
BAND = 3e-3  # [m] closer than this to a limit, the samples cannot tell: not compared


def _moves(chk: Checker, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random moves ``M0 (n, 4, 2) → M1 (n, 4, 2)``: formations placed among the
    obstacles, each base moving up to 1.2 m its own way."""
    obs = chk.scenario.obstacles
    centre = obs[rng.integers(len(obs), size=n), :2] + rng.normal(0.0, 0.6, (n, 2))
    side = rng.uniform(0.4, 1.6, (n, 1, 1))
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    M0 = centre[:, None, :] + 0.5 * side * signs + rng.normal(0.0, 0.1, (n, 4, 2))
    M0 = np.clip(M0, chk.lower, chk.upper)  # the start is a checked vertex: inside W_m
    step = rng.uniform(0.0, 1.2, (n, 4, 1))
    angle = rng.uniform(-np.pi, np.pi, (n, 4))
    M1 = M0 + step * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    return M0, M1


def _dense(chk: Checker, M0: np.ndarray, M1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per base, over the sampled move: whether eq. 3, eq. 2 (both bases of a pair) or the arena
    (W_m, closed) is broken, and whether a margin lies within ``BAND`` of its limit."""
    pts = M0 + S[:, None, None] * (M1 - M0)  # (S, 4, 2)
    obs = chk.scenario.obstacles
    r_m, L_m = chk.preset.robot.base_radius, chk.preset.constraints.L_m
    geo = (np.linalg.norm(pts[:, :, None, :] - obs[:, :2], axis=-1)
           - (r_m + obs[:, 2])).min(axis=(0, 2))
    for i, j in BASE_PAIRS:
        sep = np.linalg.norm(pts[:, i] - pts[:, j], axis=-1).min() - L_m
        geo[i], geo[j] = min(geo[i], sep), min(geo[j], sep)
    inside = np.minimum(pts - chk.lower, chk.upper - pts).min(axis=(0, 2))
    bad = (geo <= 0.0) | (inside < 0.0)
    return bad, (np.abs(geo) <= BAND) | (np.abs(inside) <= BAND)


@pytest.fixture(scope="module", params=[True, False], ids=["kernels", "numpy"])
def checker(request):
    scn = scenario_from_seed(8)
    return Checker(scn, scn.resolve(), use_kernels=request.param)


def test_move_violations_are_the_densely_sampled_violations(checker):
    rng = np.random.default_rng(4)
    M0, M1 = _moves(checker, rng, 400)
    compared = flagged = tunnelled = 0
    for a, b in zip(M0, M1, strict=True):
        swept = checker.move_violations(a, b)
        dense, near = _dense(checker, a, b)
        clear = ~near
        assert np.array_equal(swept[clear], dense[clear]), (a, b, swept, dense)
        compared += clear.sum()
        flagged += (swept & clear).sum()
        ends_ok = ~checker.state_violations(a) & ~checker.state_violations(b)
        tunnelled += (swept & clear & ends_ok).sum()  # only the sweep sees these
    assert compared > 1400 and 200 < flagged < compared - 200, (compared, flagged)
    assert tunnelled >= 10, tunnelled


def test_many_moves_at_once_give_the_flags_of_one_at_a_time(checker):
    rng = np.random.default_rng(5)
    M0, M1 = _moves(checker, rng, 30)
    start = M0[0]
    M1 = start + (M1 - M0)  # 30 moves from one start
    before = checker.collision_checks
    batch = checker.move_violations(start, M1)
    assert checker.collision_checks - before == 2 * 30  # end state and sweep per move
    assert batch.shape == (30, 4)
    assert np.array_equal(batch, np.array([checker.move_violations(start, m) for m in M1]))


@pytest.mark.parametrize("use_kernels", [True, False], ids=["kernels", "numpy"])
def test_a_move_past_an_obstacle_is_caught_though_both_ends_are_clear(use_kernels):
    """One obstacle of radius 0.25 m at (5, 4); base 0 passes it along a line at ``offset`` from
    its centre, from 1 m before to 1 m after: broken iff ``offset ≤ r_m + r_o``."""
    block = scenario_from_seed(8).block()
    block["obstacles"], block["target_obstacle"] = [[5.0, 4.0, 0.25, 0.4]], 0
    scn = Scenario.from_dict(block)
    chk = Checker(scn, scn.resolve(), use_kernels=use_kernels)
    clear = chk.preset.robot.base_radius + 0.25
    others = np.array([[2.0, 7.0], [3.0, 7.0], [2.0, 6.0]])  # far from base 0 and each other
    for offset, broken in ((0.0, True), (clear - 0.005, True), (clear + 0.005, False)):
        M0 = np.vstack([[4.0, 4.0 + offset], others])
        M1 = np.vstack([[6.0, 4.0 + offset], others])
        assert not chk.state_violations(M0).any() and not chk.state_violations(M1).any()
        assert chk.move_violations(M0, M1).tolist() == [broken, False, False, False], offset


@pytest.mark.parametrize("use_kernels", [True, False], ids=["kernels", "numpy"])
def test_edge_room_keeps_moves_and_states_that_far_beyond_eq3(use_kernels):
    """With ``edge_room`` the base checks flag a base passing an obstacle beyond eq. 3 but
    within the room, as a move and as a state; without it they do not."""
    block = scenario_from_seed(8).block()
    block["obstacles"], block["target_obstacle"] = [[5.0, 4.0, 0.25, 0.4]], 0
    scn = Scenario.from_dict(block)
    room = 0.02
    plain = Checker(scn, scn.resolve(), use_kernels=use_kernels)
    roomy = Checker(scn, scn.resolve(), use_kernels=use_kernels, edge_room=room)
    clear = plain.preset.robot.base_radius + 0.25
    others = np.array([[2.0, 7.0], [3.0, 7.0], [2.0, 6.0]])
    for offset, broken in ((clear + 0.5 * room, True), (clear + 1.5 * room, False)):
        M0 = np.vstack([[4.0, 4.0 + offset], others])
        M1 = np.vstack([[6.0, 4.0 + offset], others])
        assert not plain.move_violations(M0, M1).any()
        assert roomy.move_violations(M0, M1).tolist() == [broken, False, False, False], offset
        at = np.vstack([[5.0, 4.0 + offset], others])
        assert not plain.state_violations(at).any()
        assert roomy.state_violations(at).tolist() == [broken, False, False, False], offset


@pytest.mark.parametrize("room", [-0.01, float("nan"), float("inf")])
def test_edge_room_must_be_finite_and_not_negative(room):
    scn = scenario_from_seed(8)
    with pytest.raises(ValueError, match="edge_room"):
        Checker(scn, scn.resolve(), edge_room=room)


def test_planning_checker_room_leaves_the_start_and_goal_valid():
    """The planner's room is PlannerConfig.edge_room, or half the start's or goal's own gap
    beyond eq. 3 where that is less, so the start and goal bases pass the checks that keep it."""
    from planners.collaborative import PlanOptions, planning_checker

    scn = scenario_from_seed(8)
    chk = planning_checker(scn, scn.resolve(), PlanOptions())
    assert chk.edge_room == scn.resolve().planner.edge_room == 0.005
    exact = planning_checker(scn, get_preset("paper-exact"), PlanOptions())
    assert exact.edge_room == 0.0  # the paper's strict feasibility: no room
    block = scn.block()
    obs = np.asarray(block["obstacles"], dtype=float)
    start = np.asarray(block["bases_start"], dtype=float)
    r_m = chk.preset.robot.base_radius  # with the clearance that this scenario allows
    gap = 0.004  # base 0 of the start 4 mm beyond eq. 3 from the first obstacle
    away = (start[0, :2] - obs[0, :2]) / np.linalg.norm(start[0, :2] - obs[0, :2])
    obs[0, :2] = start[0, :2] - away * (r_m + obs[0, 2] + gap)
    block["obstacles"] = obs.tolist()
    near = Scenario.from_dict(block)
    chk = planning_checker(near, near.resolve(), PlanOptions())
    assert 0.0 < chk.edge_room <= 0.5 * gap + 1e-12
    assert not chk.state_violations(np.asarray(near.bases_start)[:, :2]).any()


@pytest.mark.parametrize("beta_deg", [45.0, 90.0, 135.0])
def test_turn_violations_flag_turns_of_at_least_beta_max(beta_deg, checker):
    from dataclasses import replace

    preset = checker.preset
    turned = replace(preset, constraints=replace(preset.constraints, beta_max_deg=beta_deg))
    chk = Checker(checker.scenario, turned, use_kernels=checker.use_kernels)
    rng = np.random.default_rng(int(beta_deg))
    for _ in range(300):
        prev_angle = rng.uniform(-np.pi, np.pi, 4)
        turn = rng.uniform(-np.pi, np.pi, 4)
        d_prev = np.stack([np.cos(prev_angle), np.sin(prev_angle)], axis=-1)
        M0 = rng.uniform(2.0, 6.0, (4, 2))
        length = rng.uniform(0.01, 0.3, (4, 1))
        a = prev_angle + turn
        M1 = M0 + length * np.stack([np.cos(a), np.sin(a)], axis=-1)
        flags = chk.turn_violations(d_prev, M0, M1)
        clear = np.abs(np.abs(turn) - np.radians(beta_deg)) > 1e-9
        assert np.array_equal(flags[clear], (np.abs(turn) >= np.radians(beta_deg))[clear])
    still = np.zeros((4, 2))  # before the first motion, or a base at rest: no turn to check
    M0 = rng.uniform(2.0, 6.0, (4, 2))
    assert not chk.turn_violations(still, M0, M0 - 0.1).any()
    assert not chk.turn_violations(np.tile([1.0, 0.0], (4, 1)), M0, M0).any()
