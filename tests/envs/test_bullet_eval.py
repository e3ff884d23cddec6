"""The PyBullet env's compiled evaluation (margins, goals, episode end, reward terms, reward,
observation: ``fused.FusedKinematic.evaluate_measured``, the fused step's kernels) against the NumPy
reference (``MCDPR_KERNELS=numpy``: core.py) over rollouts, step by step, ends and resets
included."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest

EXACT = 1e-9  # [m], [N], reward: values both paths compute exactly


def _make(kernels: str, env_id: str) -> gym.Env:
    old = os.environ.get("MCDPR_KERNELS")
    os.environ["MCDPR_KERNELS"] = kernels
    try:
        return gym.make(env_id)
    finally:
        if old is None:
            del os.environ["MCDPR_KERNELS"]
        else:
            os.environ["MCDPR_KERNELS"] = old


def _same_info(got: dict, ref: dict) -> None:
    assert set(got) == set(ref)
    for key, value in ref.items():
        if isinstance(value, dict):
            assert set(got[key]) == set(value), key
            for k, v in value.items():
                np.testing.assert_allclose(got[key][k], v, rtol=1e-12, atol=EXACT, err_msg=k)
        elif isinstance(value, str):
            assert got[key] == value, key
        else:
            np.testing.assert_allclose(got[key], value, rtol=1e-12, atol=EXACT, err_msg=key)


def _same_obs(got, ref) -> None:
    if isinstance(ref, dict):
        assert set(got) == set(ref)
        for k in ref:
            np.testing.assert_array_equal(got[k], ref[k])
    else:
        np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize("env_id", ["mcdpr_gym/MCDPR-v0", "mcdpr_gym/MCDPRGoal-v0"])
def test_pybullet_env_equals_the_reference_step_by_step(env_id):
    envs = [_make(k, env_id) for k in ("numba", "numpy")]
    assert envs[0].unwrapped._use_measured and not envs[1].unwrapped._use_measured
    outs = [e.reset(seed=3) for e in envs]
    _same_obs(outs[0][0], outs[1][0])
    _same_info(outs[0][1], outs[1][1])
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(150):
        a = rng.uniform(-1.0, 1.0, 11)
        a = np.where(rng.random(11) < 0.5, np.sign(a), a).astype(np.float32)
        got, ref = (e.step(a) for e in envs)
        _same_obs(got[0], ref[0])
        assert got[1] == pytest.approx(ref[1], abs=EXACT)
        assert got[2:4] == ref[2:4]
        _same_info(got[4], ref[4])
        if ref[2] or ref[3]:
            ends += 1
            outs = [e.reset() for e in envs]
            _same_obs(outs[0][0], outs[1][0])
    assert ends > 0  # episodes end (and restart) on both paths alike
    assert envs[0].unwrapped.state["margins"] == pytest.approx(envs[1].unwrapped.state["margins"],
                                                                abs=EXACT)
    for e in envs:
        e.close()
