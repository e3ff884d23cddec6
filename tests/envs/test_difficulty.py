"""Graded tasks (issue 16, item 2): difficulty levels 0 … 3 of the scenario generator, the single
env and the native vector env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mcdpr_gym  # noqa: F401
from mcdpr_gym.scenario import (
    DIFFICULTIES,
    MAX_DIFFICULTY,
    scenario_from_seed,
    scenario_problems,
)

ID = "mcdpr_gym/MCDPRKinematic-v0"


def _same(a, b) -> bool:
    return all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in
               zip(a.to_dict().values(), b.to_dict().values(), strict=True))


@pytest.mark.parametrize("level", range(MAX_DIFFICULTY + 1))
def test_each_level_validates_and_is_reproducible_per_seed(level: int) -> None:
    spec = DIFFICULTIES[level]
    for seed in range(12):
        scn = scenario_from_seed(seed, difficulty=level)
        assert scenario_problems(scn) == [], (level, seed)
        assert _same(scn, scenario_from_seed(seed, difficulty=level))
        n = spec.n_obstacles if spec.n_obstacles is not None else 10
        assert len(scn.obstacles) == n
        if spec.distance is not None:
            d = np.linalg.norm(np.mean(scn.bases_start[:, :2], axis=0) - scn.bases_goal.mean(0))
            assert spec.distance[0] - 1e-9 <= d <= spec.distance[1] + 1e-9
    assert not _same(scenario_from_seed(0, difficulty=level),
                     scenario_from_seed(1, difficulty=level))


def test_levels_get_harder_and_the_last_is_the_paper_task() -> None:
    for seed in range(5):
        assert _same(scenario_from_seed(seed), scenario_from_seed(seed, difficulty=MAX_DIFFICULTY))
    counts = [len(scenario_from_seed(3, difficulty=k).obstacles) for k in range(4)]
    assert counts == sorted(counts) and counts[0] == 1 and counts[-1] == 10


def test_level_zero_is_easy_for_the_expert() -> None:
    env = gym.make(ID, expert="adaptive-rrt", difficulty=0)
    for seed in range(3):
        env.reset(seed=seed, options={"scenario_seed": seed})
        steps = 0
        while steps < 150:  # paper scenarios take the expert 400-1300 steps
            *_, term, trunc, info = env.step(env.unwrapped.expert_action())
            steps += 1
            if term or trunc:
                break
        assert info["termination"] == "success" and steps < 100, (seed, steps)
    env.close()


def test_the_env_takes_difficulty_as_kwarg_option_and_method() -> None:
    env = gym.make(ID, difficulty=1)
    o1, _ = env.reset(seed=4)
    assert len(env.unwrapped.scenario.obstacles) == 1
    o2, _ = env.reset(seed=4, options={"difficulty": 2})
    assert len(env.unwrapped.scenario.obstacles) == 5 and env.unwrapped.difficulty == 2
    env.reset(seed=4)  # the level stays
    assert len(env.unwrapped.scenario.obstacles) == 5
    env.unwrapped.set_difficulty(0)
    env.reset(seed=4)
    assert len(env.unwrapped.scenario.obstacles) == 1
    env.reset(seed=4, options={"difficulty": 1})
    np.testing.assert_array_equal(env.reset(seed=4)[0], o1)  # same seed, same level: same start
    assert not np.array_equal(o1, o2)
    env.close()


@pytest.mark.parametrize("bad", [-1, 4, 1.5, True, "easy", None])
def test_bad_levels_raise_naming_the_option(bad) -> None:
    if bad is not None:
        with pytest.raises(ValueError, match=r"^difficulty = "):
            gym.make(ID, difficulty=bad)
    env = gym.make(ID)
    with pytest.raises(ValueError, match=r"^options\['difficulty'\] = "):
        env.reset(seed=0, options={"difficulty": bad})
    with pytest.raises(ValueError, match=r"^difficulty = "):
        env.unwrapped.set_difficulty(bad)
    env.close()
    venv = gym.make_vec(ID, num_envs=2, pool_size=2)
    with pytest.raises(ValueError, match=r"^options\['difficulty'\] = "):
        venv.reset(seed=0, options={"difficulty": bad})
    venv.close()


def test_the_vector_env_draws_its_pool_at_the_level() -> None:
    venv = gym.make_vec(ID, num_envs=4, pool_size=6, difficulty=0)
    venv.reset(seed=0)
    u = venv.unwrapped
    assert {len(s.obstacles) for s in u.scenarios} == {1}
    first = [u.scenario_of(i) for i in range(4)]
    u.set_difficulty(2)  # running episodes keep their scenarios, new ones draw level 2
    assert [u.scenario_of(i) for i in range(4)] == first
    venv.reset(options={"reset_mask": np.array([True, False, True, False])})
    assert [len(u.scenario_of(i).obstacles) for i in range(4)] == [5, 1, 5, 1]
    venv.reset(seed=1, options={"difficulty": 1})
    assert len(u.scenarios) == 6 and {len(s.obstacles) for s in u.scenarios} == {1}
    again = gym.make_vec(ID, num_envs=4, pool_size=6, difficulty=1)
    again.reset(seed=1)
    assert all(_same(a, b) for a, b in zip(u.scenarios, again.unwrapped.scenarios, strict=True))
    with pytest.raises(ValueError, match=r"^difficulty = "):
        gym.make_vec(ID, num_envs=1, difficulty=7)
    venv.close()
    again.close()
