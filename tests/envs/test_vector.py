"""The native vector env of the kinematic backend."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from mcdpr_gym.envs import core
from mcdpr_gym.envs.vector import MCDPRVectorEnv

KINEMATIC = "mcdpr_gym/MCDPRKinematic-v0"


def _make(n: int = 8, **kwargs) -> MCDPRVectorEnv:
    env = gym.make_vec(KINEMATIC, num_envs=n, vectorization_mode="vector_entry_point",
                       pool_size=4, **kwargs)
    assert isinstance(env, MCDPRVectorEnv)
    return env


def test_spaces_are_batched_and_observations_belong_to_them():
    env = _make(6)
    obs, info = env.reset(seed=0)
    assert env.single_observation_space.shape == (75,) and obs.shape == (6, 75)
    assert env.action_space.shape == (6, 11) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    obs, reward, term, trunc, info = env.step(np.zeros((6, 11), dtype=np.float32))
    assert reward.dtype == np.float32 and term.dtype == bool and trunc.dtype == bool
    assert set(info["reward_terms"]) == set(core.REWARD_TERMS)


def test_same_seed_same_batch_and_another_seed_another():
    runs = []
    for seed in (0, 0, 1):
        env = _make(4)
        env.reset(seed=seed)
        rng = np.random.default_rng(0)
        for _ in range(10):
            out = env.step(rng.uniform(-1, 1, (4, 11)).astype(np.float32))
        runs.append(out[0])
    assert np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[0], runs[2])


def test_each_env_matches_the_single_kinematic_env_on_its_scenario():
    vec = _make(3)
    obs, _ = vec.reset(seed=5)
    singles = [gym.make(KINEMATIC) for _ in range(3)]
    firsts = [s.reset(seed=0, options={"scenario": vec.scenario_of(i)})[0]
              for i, s in enumerate(singles)]
    np.testing.assert_allclose(obs, np.stack(firsts), atol=1e-5)
    rng = np.random.default_rng(3)
    for _ in range(5):
        a = rng.uniform(-0.5, 0.5, (3, 11)).astype(np.float32)
        obs, reward, *_ = vec.step(a)
        outs = [s.step(a[i]) for i, s in enumerate(singles)]
        np.testing.assert_allclose(obs, np.stack([o[0] for o in outs]), atol=1e-4)
        np.testing.assert_allclose(reward, [o[1] for o in outs], atol=1e-4)


def test_next_step_autoreset_restarts_an_ended_env_with_zero_reward():
    env = _make(2)
    env.reset(seed=0)
    push = np.zeros((2, 11), dtype=np.float32)
    push[0, 0:8:2] = 1.0  # env 0 drives its bases away until a constraint breaks
    for _ in range(200):
        obs, reward, term, trunc, info = env.step(push)
        if term[0]:
            break
    assert term[0] and info["termination"][0] != ""
    obs, reward, term, trunc, _ = env.step(push)
    assert reward[0] == 0.0 and not term[0] and not trunc[0]
    start = env.scenario_of(0).bases_start
    np.testing.assert_allclose(obs[0, 0:2], start[0, :2], atol=1e-5)  # back at a start


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="num_envs"):
        MCDPRVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="kinematic only"):
        MCDPRVectorEnv(num_envs=2, backend="bullet")
    env = _make(2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action: expected shape \(2, 11\)"):
        env.step(np.zeros((3, 11), dtype=np.float32))


def test_render_gives_one_frame_per_env():
    env = _make(2, render_mode="rgb_array")
    env.reset(seed=0)
    frames = env.render()
    assert len(frames) == 2
    assert all(img.shape == (240, 320, 3) and img.dtype == np.uint8 for img in frames)


def test_step_before_reset_asks_for_a_reset():
    env = _make(2)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros((2, 11), dtype=np.float32))


def test_envs_of_a_threaded_batch_match_single_envs_on_their_scenarios():
    """The parallel (prange) driver: a batch large enough to use it, a few of its envs against
    single envs on their scenarios."""
    from mcdpr_gym.envs import fused

    n = fused.PARALLEL_MIN_ENVS
    vec = MCDPRVectorEnv(num_envs=n, pool_size=4, threads=2)
    obs, _ = vec.reset(seed=9)
    picked = [0, n // 2, n - 1]
    singles = [gym.make(KINEMATIC) for _ in picked]
    for s, i in zip(singles, picked, strict=True):
        first, _ = s.reset(seed=0, options={"scenario": vec.scenario_of(i)})
        np.testing.assert_allclose(obs[i], first, atol=1e-5)
    rng = np.random.default_rng(4)
    for _ in range(5):
        a = rng.uniform(-0.5, 0.5, (n, 11)).astype(np.float32)
        obs, reward, *_ = vec.step(a)
        for s, i in zip(singles, picked, strict=True):
            o, r, *_ = s.step(a[i])
            np.testing.assert_allclose(obs[i], o, atol=1e-4)
            assert reward[i] == pytest.approx(r, abs=1e-4)


def test_a_seed_per_env_is_refused_with_the_reason():
    """Gymnasium's vector API allows a list of seeds; the native vector env has one generator
    for all its envs, so it says so (it gave gymnasium's "Seed must be a python integer")."""
    env = MCDPRVectorEnv(num_envs=2)
    with pytest.raises(ValueError, match=r"seed = \[0, 1\]: expected an integer or None"):
        env.reset(seed=[0, 1])
    env.reset(seed=np.int64(3))  # a NumPy integer is an integer
    env.close()
