"""A scenario without an end-effector goal in the env: the env scores the goal formation's
centre at the start height, and the planner expert plans to that same goal, so its episodes
end in success instead of running to the time limit."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import mcdpr_gym  # noqa: F401
from mcdpr_gym.envs.mcdpr_v0 import default_ee_goal
from mcdpr_gym.scenario import scenario_from_seed

ID = "mcdpr_gym/MCDPRKinematic-v0"


def _free(seed: int):
    return dataclasses.replace(scenario_from_seed(seed, difficulty=0), ee_goal=None)


def test_the_expert_reaches_the_envs_goal_of_a_scenario_without_ee_goal() -> None:
    env = gym.make(ID, expert="adaptive-rrt")
    scn = _free(0)
    env.reset(seed=0, options={"scenario": scn.to_dict()})
    u = env.unwrapped
    assert np.array_equal(u.scenario.ee_goal, default_ee_goal(scn))
    for _ in range(150):  # the same scenario with its own ee_goal takes < 100 steps
        *_, term, trunc, info = env.step(u.expert_action())
        if term or trunc:
            break
    env.close()
    assert info["termination"] == "success"
    assert np.linalg.norm(u.state["ee"] - default_ee_goal(scn)) < u.config.ee_goal_tolerance


def test_an_infeasible_default_ee_goal_is_refused_naming_the_option() -> None:
    scn = _free(0)
    obstacles = np.array(scn.obstacles, dtype=float)
    obstacles[scn.target_obstacle, 3] = 1.0  # the target now reaches above the start height
    env = gym.make(ID)
    with pytest.raises(ValueError, match=r"options\['scenario'\]: the scenario has no ee_goal.*"
                                         r"give an ee_goal"):
        env.reset(seed=0, options={"scenario": dataclasses.replace(scn, obstacles=obstacles)})
    env.close()
