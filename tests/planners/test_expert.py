"""The planner as the environments' expert."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from mcdpr_gym.envs.core import EnvConfig
from mcdpr_gym.envs.experts import make_expert
from mcdpr_gym.scenario import scenario_from_seed
from planners.collaborative import plan_scenario
from planners.expert import PlannerExpert, PlanTracker


def _episode(env_id: str, seed: int) -> tuple[dict, list[float]]:
    env = gym.make(env_id, expert="adaptive-rrt")
    env.reset(seed=seed, options={"scenario_seed": seed})
    u = env.unwrapped
    assert u.expert.plan.success, u.expert.plan.message
    errors = []
    while True:
        _, _, term, trunc, info = env.step(u.expert_action())
        errors.append(u.expert.tracker.errors(u.state["time"], u.state)[0])
        if term or trunc:
            env.close()
            return info, errors


def test_the_expert_reaches_the_goal_in_the_kinematic_env():
    info, errors = _episode("mcdpr_gym/MCDPRKinematic-v0", 2)
    assert info["termination"] == "success"
    assert max(errors) < 0.02  # [m]


@pytest.mark.slow
def test_the_expert_reaches_the_goal_in_pybullet():
    info, errors = _episode("mcdpr_gym/MCDPR-v0", 2)
    assert info["termination"] == "success"
    assert max(errors) < 0.05  # [m]


def test_tracker_follows_the_plans_own_timing():
    scn = scenario_from_seed(2)
    preset = scn.resolve()
    plan = plan_scenario(scn, seed=0, time_limit=20.0)
    assert plan.success, plan.message
    tr = PlanTracker(plan, preset, EnvConfig())
    t = np.asarray(plan.trajectory["t"])
    assert tr.duration == pytest.approx(t[-1] - t[0])  # no second retiming
    for k in (0, len(t) // 3, len(t) - 1):
        b, _, e, _ = tr.reference(t[k])
        np.testing.assert_allclose(b[:, :2], np.asarray(plan.trajectory["bases"])[k, :, :2],
                                   atol=1e-12)
        np.testing.assert_allclose(e, np.asarray(plan.trajectory["ee"])[k], atol=1e-12)
    b, db, _, de = tr.reference(tr.duration + 5.0)
    np.testing.assert_allclose(b, tr.bases[-1])
    assert not db.any() and not de.any()  # held at the end


def test_expert_names_and_errors():
    assert isinstance(make_expert("goal-bias-rrt"), PlannerExpert)
    with pytest.raises(ValueError, match="expert 'nope': unknown; expected one of"):
        make_expert("nope")
    with pytest.raises(ValueError, match="clearance"):
        PlannerExpert(clearance=-1.0)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="max_iterations"):
            PlannerExpert(max_iterations=bad)
    env = gym.make("mcdpr_gym/MCDPRKinematic-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="has no expert"):
        env.unwrapped.expert_action()


def test_the_expert_plans_within_its_work_budget():
    expert = PlannerExpert(time_limit=600.0, max_iterations=5)
    scn = scenario_from_seed(0)
    expert.reset(scn, scn.resolve(), EnvConfig(), seed=0)
    assert expert.plan is not None and not expert.plan.success
    assert expert.plan.stats["max_iterations"] == 5 and expert.plan.stats["iterations"] <= 5
    assert not expert.act(0.0, {}).any()  # no plan: it stands still


def test_an_expert_without_a_plan_stands_still():
    expert = PlannerExpert(time_limit=1e-3)
    scn = scenario_from_seed(0)
    expert.reset(scn, scn.resolve(), EnvConfig(), seed=0)
    assert not expert.plan.success
    assert np.array_equal(expert.act(0.0, {}), np.zeros(11, dtype=np.float32))
