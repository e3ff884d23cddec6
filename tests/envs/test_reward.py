"""The reward cannot be gamed (issue 16): on a fixed scenario the expert's return beats standing
still and the best "survive" policy, the shaping terms telescope, and ending early by a
violation is worse than trying, in the dense and in the goal-conditioned reward."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import mcdpr_gym  # noqa: F401
from mcdpr_gym.envs import core
from mcdpr_gym.envs.mcdpr_v0 import scenario_goals

ID, GOAL_ID = "mcdpr_gym/MCDPRKinematic-v0", "mcdpr_gym/MCDPRGoalKinematic-v0"
SCENARIO = {"scenario_seed": 0}
VIOLATIONS = ("tipping", "base_separation", "base_obstacle", "cable_obstacle", "arena",
              "cable_length")
# a work budget with a time limit no loaded machine meets: the same plan on both kernel paths
EXPERT_BUDGET = {"time_limit": 600.0, "max_iterations": 100_000}
STOP_DISTANCE = 1.0  # the "survive" policy follows the expert until this close [m], then stops


def potential(env: Any, info: dict[str, Any]) -> np.ndarray:
    """Φ of core.potentials for the env's current state (from its state and info)."""
    u = env.unwrapped
    s, goals = u.state, scenario_goals(u.scenario)
    d = core.goal_distance(s["bases"][:, :2], s["ee"], goals)
    return core.potentials(d, info["margins"], np.array([info["gamma_k"], info["gamma_s"]]),
                           u.config)


def run(policy: str, env_id: str = ID, shaping: bool = False) -> dict[str, Any]:
    """One episode on :data:`SCENARIO`: ``expert``; ``still`` (zero actions to the time limit);
    ``survive`` (the expert until :data:`STOP_DISTANCE` from the goals, then still); ``crash``
    (every base full speed ahead). With ``shaping``, also the sums of the shaping terms and
    the potential difference ``Φ(s_T) − Φ(s_0)``."""
    env = gym.make(env_id, **({"expert": "adaptive-rrt", "expert_options": EXPERT_BUDGET}
                              if policy in ("expert", "survive") else {}))
    _, info = env.reset(seed=0, options=SCENARIO)
    u = env.unwrapped
    phi0 = potential(env, info) if shaping else None
    total, shaped, stopped = 0.0, np.zeros(3), policy == "still"
    while True:
        if not stopped and policy == "survive":
            d = core.goal_distance(u.state["bases"][:, :2], u.state["ee"],
                                   scenario_goals(u.scenario))
            stopped = bool(d < STOP_DISTANCE)
        a = np.zeros(11, dtype=np.float32)
        if policy == "crash":
            a[0:8:2] = 1.0
        elif not stopped:
            a = u.expert_action()
        _, r, term, trunc, info = env.step(a)
        total += float(r)
        if shaping:
            shaped += [info["reward_terms"][k] for k in core.SHAPED_TERMS]
        if term or trunc:
            break
    out = {"return": total, "end": info["termination"], "shaped": shaped}
    if shaping:
        out["delta_phi"] = potential(env, info) - phi0
    env.close()
    return out


@pytest.fixture(scope="module")
def returns() -> dict[str, dict[str, Any]]:
    return {p: run(p) for p in ("expert", "still", "survive", "crash")}


def test_violations_are_every_ending_but_success() -> None:
    assert set(core.VIOLATIONS) == set(VIOLATIONS)


def test_expert_beats_standing_still_and_surviving(returns: dict[str, Any]) -> None:
    assert returns["expert"]["end"] == "success"
    assert returns["still"]["end"] == "" and returns["survive"]["end"] == ""
    assert returns["expert"]["return"] > returns["still"]["return"] + 10.0
    assert returns["expert"]["return"] > returns["survive"]["return"] + 5.0
    assert returns["still"]["return"] == pytest.approx(0.0, abs=1e-9)  # no pay for time alive


def test_crash_is_worse_than_standing_still(returns: dict[str, Any]) -> None:
    assert returns["crash"]["end"] in VIOLATIONS
    assert returns["crash"]["return"] < returns["still"]["return"] - 5.0


def test_shaping_terms_sum_to_the_potential_difference() -> None:
    runs = {p: run(p, shaping=True) for p in ("expert", "survive", "crash")}
    for policy in ("expert", "survive"):
        r = runs[policy]
        np.testing.assert_allclose(r["shaped"], r["delta_phi"], atol=1e-6, err_msg=policy)
    assert abs(runs["expert"]["delta_phi"][0]) > 10.0  # it did travel
    # a violation keeps none of its shaping, Φ(s_T) := Φ(s_0), though Φ changed on the way
    assert np.abs(runs["crash"]["delta_phi"]).max() > 0.5
    np.testing.assert_allclose(runs["crash"]["shaped"], 0.0, atol=1e-9)


def test_goal_conditioned_violation_is_worse_than_the_time_limit() -> None:
    still, crash = run("still", GOAL_ID), run("crash", GOAL_ID)
    assert still["return"] == -3000.0
    assert crash["end"] in VIOLATIONS and crash["return"] < still["return"]


def test_compute_reward_penalises_violations_in_infos() -> None:
    env = gym.make(GOAL_ID)
    env.reset(seed=0, options=SCENARIO)
    u, cfg = env.unwrapped, env.unwrapped.config
    g = np.zeros((3, 11), dtype=np.float32)
    infos = np.array([{"termination": "base_obstacle"}, {"termination": ""}, {}], dtype=object)
    np.testing.assert_array_equal(u.compute_reward(g, g, infos), [-cfg.horizon, 0.0, 0.0])
    np.testing.assert_array_equal(u.compute_reward(g, g + 5, infos), [-cfg.horizon, -1, -1])
    assert u.compute_reward(g[0], g[0], {"termination": "tipping"}) == -cfg.horizon
    np.testing.assert_array_equal(u.compute_reward(g, g, None), [0.0, 0.0, 0.0])
    env.close()


def test_env_config_checks_horizon_and_gamma_ref() -> None:
    with pytest.raises(ValueError, match=r"EnvConfig\.horizon"):
        core.EnvConfig(horizon=0)
    with pytest.raises(ValueError, match=r"EnvConfig\.gamma_ref"):
        core.EnvConfig(gamma_ref=-1.0)


def test_the_numpy_reference_penalises_a_crash_alike(monkeypatch) -> None:
    """The NumPy path (``MCDPR_KERNELS=numpy``, PyBullet's reward too) on the short episodes;
    tests/envs/test_fused_step.py compares the two paths step by step."""
    monkeypatch.setenv("MCDPR_KERNELS", "numpy")
    crash = run("crash", shaping=True)
    assert crash["end"] in VIOLATIONS and crash["return"] < -9.0
    np.testing.assert_allclose(crash["shaped"], 0.0, atol=1e-9)
    assert run("crash", GOAL_ID)["return"] < -3000.0


def test_the_violation_penalty_covers_the_registered_episode_length() -> None:
    from mcdpr_gym.envs import MAX_EPISODE_STEPS

    assert core.EnvConfig().horizon == MAX_EPISODE_STEPS == gym.spec(GOAL_ID).max_episode_steps
