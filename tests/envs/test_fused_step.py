"""The fused, compiled kinematic step (mcdpr_gym/envs/step_kernels.py, fused.py) against the NumPy
reference (``MCDPR_KERNELS=numpy``: core.py, backends.KinematicRobot, mcdpr_gym.model): rollouts of
the single and the vector env step by step, 10⁴ random states and states on the constraints'
boundaries (hypothesis), 10⁴ extreme actions, the threading switch and partial resets."""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from conftest import random_states
from hypothesis import given, settings
from hypothesis import strategies as st

from mcdpr_gym.config import get_preset
from mcdpr_gym.envs import core, fused
from mcdpr_gym.envs import step_kernels as sk
from mcdpr_gym.envs.mcdpr_v0 import scenario_goals
from mcdpr_gym.envs.vector import MCDPRVectorEnv
from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.model.statics import batched_tensions
from mcdpr_gym.scenario import scenario_from_seed

KINEMATIC = "mcdpr_gym/MCDPRKinematic-v0"
GOAL = "mcdpr_gym/MCDPRGoalKinematic-v0"
PRESET = get_preset("paper")
ROBOT, LIMITS = PRESET.robot, PRESET.constraints
EXACT = 1e-9  # [m], [N]: agreement of values both paths compute exactly
GAMMA_TOL = 1e-7  # [-] γ_k: Smith's eigenvalues lose digits where two are nearly equal


def _with_kernels(value: str, make):
    old = os.environ.get("MCDPR_KERNELS")
    os.environ["MCDPR_KERNELS"] = value
    try:
        return make()
    finally:
        if old is None:
            del os.environ["MCDPR_KERNELS"]
        else:
            os.environ["MCDPR_KERNELS"] = old


def _actions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    a = rng.uniform(-1.0, 1.0, shape)
    return np.where(rng.random(shape[:-1] + (1,)) < 0.3, np.sign(a), a).astype(np.float32)


def _same_info(got: dict, ref: dict) -> None:
    assert set(got) == set(ref)
    for key, value in ref.items():
        if isinstance(value, dict):
            assert set(got[key]) == set(value)
            for k, v in value.items():
                np.testing.assert_allclose(got[key][k], v, rtol=1e-12, atol=EXACT, err_msg=k)
        elif isinstance(value, str) or (isinstance(value, np.ndarray) and value.dtype == object):
            assert np.all(got[key] == value), key
        else:
            np.testing.assert_allclose(got[key], value, rtol=1e-12, atol=EXACT, err_msg=key)


# -- rollouts: fused and reference, step by step ----------------------------------------------
@pytest.mark.parametrize("env_id", [KINEMATIC, GOAL])
def test_single_env_equals_the_reference_step_by_step(env_id):
    envs = [_with_kernels(k, lambda: gym.make(env_id)) for k in ("numba", "numpy")]
    assert envs[0].unwrapped._use_fused and not envs[1].unwrapped._use_fused
    rng = np.random.default_rng(7)
    outs = [e.reset(seed=11) for e in envs]
    ends = 0
    for _ in range(600):
        a = _actions(rng, (11,))
        got, ref = (e.step(a) for e in envs)
        if isinstance(ref[0], dict):
            for k in ref[0]:
                np.testing.assert_array_equal(got[0][k], ref[0][k])
        else:
            np.testing.assert_allclose(got[0], ref[0], rtol=0, atol=1e-6)
        assert got[1] == pytest.approx(ref[1], abs=1e-9) and got[2:4] == ref[2:4]
        _same_info(got[4], ref[4])
        if ref[2] or ref[3]:
            ends += 1
            seed = int(rng.integers(10_000))
            outs = [e.reset(seed=seed) for e in envs]
            np.testing.assert_allclose(np.asarray(outs[0][0] if not isinstance(outs[0][0], dict)
                                                  else outs[0][0]["observation"]),
                                       np.asarray(outs[1][0] if not isinstance(outs[1][0], dict)
                                                  else outs[1][0]["observation"]), atol=1e-6)
    assert ends > 3  # episodes end (collisions, tipping, cable lengths) on both paths alike


@pytest.mark.parametrize(("goal_conditioned", "n", "threads"),
                         [(False, 16, 1), (True, 16, 1), (False, fused.PARALLEL_MIN_ENVS, 2)])
def test_vector_env_equals_the_reference_step_by_step(goal_conditioned, n, threads):
    def make() -> MCDPRVectorEnv:
        return MCDPRVectorEnv(num_envs=n, pool_size=6, goal_conditioned=goal_conditioned,
                              threads=threads, max_episode_steps=40)

    envs = [_with_kernels(k, make) for k in ("numba", "numpy")]
    obs = [e.reset(seed=2)[0] for e in envs]
    rng = np.random.default_rng(5)
    ends = 0
    for _ in range(80):
        a = _actions(rng, (n, 11))
        got, ref = (e.step(a) for e in envs)
        for part in (0,):
            g, r = got[part], ref[part]
            for k in (r if isinstance(r, dict) else {"obs": r}):
                np.testing.assert_array_equal(g[k] if isinstance(g, dict) else g,
                                              r[k] if isinstance(r, dict) else r)
        np.testing.assert_allclose(got[1], ref[1], atol=1e-5)
        for part in (2, 3):
            np.testing.assert_array_equal(got[part], ref[part])
        _same_info(got[4], ref[4])
        ends += int(ref[2].sum())
    assert ends > 0 and obs


# -- 10⁴ random states in one fused call, against the model's NumPy functions -----------------
def _pool_of_states(bases: np.ndarray, P: np.ndarray, scn) -> sk.Pool:
    n, goals = len(bases), scenario_goals(scn)
    obstacles = np.asarray(scn.obstacles, dtype=float)
    return sk.Pool(obstacles=np.ascontiguousarray(np.broadcast_to(obstacles, (n,) +
                                                                  obstacles.shape)),
                   n_obstacles=np.full(n, len(obstacles), dtype=np.int64),
                   arena=np.ascontiguousarray(np.broadcast_to(scn.arena, (n, 4)), dtype=float),
                   bases_start=np.ascontiguousarray(bases), ee_start=np.ascontiguousarray(P),
                   goal_bases=np.ascontiguousarray(np.broadcast_to(goals["bases"], (n, 4, 2))),
                   goal_ee=np.ascontiguousarray(np.broadcast_to(goals["ee"], (n, 3))))


def _evaluate(bases: np.ndarray, P: np.ndarray, scn, threads: int = 1) -> sk.Batch:
    """The fused step's evaluation of the states (bases (N, 4, 3), P (N, 3)) in ``scn``."""
    f = fused.FusedKinematic(len(bases), ROBOT, LIMITS, core.EnvConfig(), False, threads)
    f.set_pool(_pool_of_states(bases, P, scn))
    f.batch.scenario[:] = np.arange(len(bases))
    f.step(None, np.ones(len(bases), dtype=bool))
    return f.batch


def _reference(bases: np.ndarray, P: np.ndarray, scn) -> dict:
    cs = cable_state(bases, P, ROBOT)
    obstacles, arena = np.asarray(scn.obstacles, dtype=float), np.asarray(scn.arena)
    tensions, ok = batched_tensions(cs.u, cs.c0, cs.C, ROBOT)
    state = {"bases": bases, "base_speeds": np.zeros(bases.shape[:-1] + (2,)), "ee": P,
             "ee_velocity": np.zeros_like(P), "tensions": tensions,
             "gamma": core.indices(cs, ROBOT)}
    margins = core.margins(bases, P, cs, ROBOT, LIMITS, obstacles, arena)
    obs = core.observation(state, scenario_goals(scn), obstacles, ROBOT, core.EnvConfig(),
                           False)
    return {"tensions": tensions, "ok": ok, "gamma": state["gamma"], "margins": margins,
            "obs": obs}


def _agree(b: sk.Batch, ref: dict) -> None:
    np.testing.assert_array_equal(b.wrench_ok, ref["ok"])
    np.testing.assert_allclose(b.tensions, ref["tensions"], rtol=1e-9, atol=EXACT)
    np.testing.assert_allclose(b.gamma, ref["gamma"], rtol=0, atol=GAMMA_TOL)
    for k, name in enumerate(fused.MARGIN_NAMES):
        np.testing.assert_allclose(b.margins[:, k], ref["margins"][name], rtol=1e-12,
                                   atol=EXACT, err_msg=name)
    np.testing.assert_allclose(b.obs, ref["obs"], rtol=0, atol=1e-5)


@pytest.mark.parametrize("threads", [1, 2])
def test_ten_thousand_random_states_equal_the_reference(threads):
    if threads > fused.max_threads():
        pytest.skip(f"NUMBA_NUM_THREADS allows {fused.max_threads()} thread(s)")
    scn = scenario_from_seed(3, PRESET)
    B, P = random_states(np.random.default_rng(21), 10_000)
    centre = np.asarray(scn.bases_start)[:, :2].mean(axis=0)
    B[..., :2] += centre - [5.0, 4.0]  # around the scenario's start, among its obstacles
    P[:, :2] += centre - [5.0, 4.0]
    b = _evaluate(B, P, scn, threads)
    _agree(b, _reference(B, P, scn))
    assert 0 < b.wrench_ok.mean() < 1  # both verdicts occur
    assert np.any(b.margins[:, fused.MARGIN_NAMES.index("cable_obstacle")] <= 0.0)


def _bisect(fn, lo: float, hi: float) -> float:
    """The root of a margin ``fn`` that changes sign on ``[lo, hi]``."""
    f_lo = fn(lo) > 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if (fn(mid) > 0.0) == f_lo:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


BOUNDARIES = ("cable_obstacle", "base_obstacle", "base_separation", "arena", "cable_length",
              "wrench")


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 500), which=st.sampled_from(BOUNDARIES),
       eps=st.sampled_from([-1e-6, -1e-9, 1e-9, 1e-6]))
def test_states_on_a_constraint_boundary_equal_the_reference(seed, which, eps):
    """A scenario's start moved along one direction until the reference's ``which`` margin (or
    eq. 7's capacity margin) changes sign, then ``eps`` beyond: both paths agree on every value
    and verdict."""
    from mcdpr_gym.model.statics import wrench_capacity_margin

    scn = scenario_from_seed(seed, PRESET)
    rng = np.random.default_rng(seed)
    B0, P0 = np.asarray(scn.bases_start, dtype=float), np.asarray(scn.ee_start, dtype=float)
    j = int(rng.integers(4))
    if which in ("cable_obstacle", "wrench"):
        target = np.asarray(scn.obstacles[int(rng.integers(len(scn.obstacles)))][:3])
        direction = np.array([target[0] - P0[0], target[1] - P0[1], 0.0]) \
            if which == "cable_obstacle" else np.array([0.0, 0.0, 1.0])
    elif which == "base_obstacle":  # base j onto an obstacle's centre (hi: reached there)
        target = np.asarray(scn.obstacles[int(rng.integers(len(scn.obstacles)))][:2])
        direction = np.r_[target - B0[j, :2], 0.0]
    elif which == "base_separation":  # base j onto the next one
        direction = np.r_[B0[(j + 1) % 4, :2] - B0[j, :2], 0.0]
    elif which == "arena":
        direction = np.r_[rng.normal(size=2), 0.0]
    else:  # cable_length: the cube away from base j
        direction = np.r_[P0[:2] - B0[j, :2], 0.0]
    reach = float(np.linalg.norm(direction))
    direction /= reach

    def state(s: float) -> tuple[np.ndarray, np.ndarray]:
        B, P = B0.copy(), P0.copy()
        if which in ("cable_obstacle", "wrench", "cable_length"):
            P = P + s * direction
        else:
            B[j, :2] += s * direction[:2]
        return B, P

    def margin(s: float) -> float:
        B, P = state(s)
        cs = cable_state(B, P, ROBOT)
        if which == "wrench":
            return float(wrench_capacity_margin(cs.u, cs.c0, cs.C, ROBOT))
        return float(core.margins(B, P, cs, ROBOT, LIMITS, np.asarray(scn.obstacles),
                                  np.asarray(scn.arena))[which])

    hi = reach if which in ("base_obstacle", "base_separation") else 25.0  # [m]
    if (margin(0.0) > 0.0) == (margin(hi) > 0.0):
        return  # this direction never crosses the boundary
    s = _bisect(margin, 0.0, hi)
    B, P = state(s + eps)
    b = _evaluate(B[None], P[None], scn)
    _agree(b, _reference(B[None], P[None], scn))


# -- the fused path under abuse -------------------------------------------------------------
def test_ten_thousand_extreme_actions_in_one_fused_env_stay_finite(monkeypatch):
    monkeypatch.setenv("MCDPR_KERNELS", "numba")  # the fused path, whatever the suite runs
    env = gym.make(KINEMATIC)
    env.reset(seed=0)
    assert env.unwrapped._fused is not None
    rng = np.random.default_rng(3)
    ends = 0
    for _ in range(10_000):
        obs, reward, term, trunc, info = env.step(_actions(rng, (11,)))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert np.all(np.isfinite(info["tensions"]))
        if term or trunc:
            ends += 1
            env.reset()
    assert ends > 0


def test_ten_thousand_extreme_actions_in_a_fused_vector_env_stay_finite(monkeypatch):
    monkeypatch.setenv("MCDPR_KERNELS", "numba")
    env = MCDPRVectorEnv(num_envs=fused.PARALLEL_MIN_ENVS, pool_size=8, threads=2)
    env.reset(seed=1)
    rng = np.random.default_rng(4)
    for _ in range(40):  # 10⁴ env steps on the parallel driver
        obs, reward, *_ = env.step(_actions(rng, (fused.PARALLEL_MIN_ENVS, 11)))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        assert env.observation_space.contains(obs)


# -- switches ---------------------------------------------------------------------------------
def test_threads_come_from_the_argument_or_the_environment(monkeypatch):
    monkeypatch.setenv("MCDPR_KERNELS", "numba")  # the fused path's threads (numpy: one)
    monkeypatch.setenv("MCDPR_THREADS", "1")
    assert MCDPRVectorEnv(num_envs=2).threads == 1
    assert MCDPRVectorEnv(num_envs=2, threads=2).threads == min(2, fused.max_threads())
    monkeypatch.setenv("MCDPR_THREADS", "many")
    with pytest.raises(ValueError, match="MCDPR_THREADS"):
        MCDPRVectorEnv(num_envs=2)
    monkeypatch.delenv("MCDPR_THREADS")
    assert MCDPRVectorEnv(num_envs=2).threads == fused.max_threads()
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="threads"):
            MCDPRVectorEnv(num_envs=2, threads=bad)


def test_the_kernels_switch_selects_the_numpy_reference(monkeypatch):
    monkeypatch.setenv("MCDPR_KERNELS", "numpy")
    assert MCDPRVectorEnv(num_envs=2)._fused is None
    assert not gym.make(KINEMATIC).unwrapped._use_fused
    monkeypatch.setenv("MCDPR_KERNELS", "numba")
    assert MCDPRVectorEnv(num_envs=2)._fused is not None


def test_importing_the_package_compiles_nothing():
    code = "import sys, mcdpr_gym; assert 'numba' not in sys.modules, 'numba imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("kernels", ["numba", "numpy"])
def test_partial_reset_restarts_only_the_masked_envs(kernels):
    env = _with_kernels(kernels, lambda: MCDPRVectorEnv(num_envs=3, pool_size=4))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, *_ = env.step(rng.uniform(-0.5, 0.5, (3, 11)).astype(np.float32))
    mask = np.array([False, True, False])
    new, _ = env.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(new[[0, 2]], obs[[0, 2]])
    np.testing.assert_allclose(new[1, 0:2], env.scenario_of(1).bases_start[0, :2], atol=1e-5)
    with pytest.raises(ValueError, match=r"options\['reset_mask'\]"):
        env.reset(options={"reset_mask": [True, False, True]})
    with pytest.raises(ValueError, match=r"options\['reset_mask'\]"):
        env.reset(options={"reset_mask": np.zeros(3, dtype=bool)})
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"scenario": 3})
