"""The scene-encoding observation (agents/scene.py): the block is invariant to moving and turning
the whole scene and to the obstacles' order, puts obstacles where they are relative to the way
to the goal, pads and truncates its slots, and the wrapper, `mcdpr dagger --scene-obs` and the
benchmark's `scene=` agent use it."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym

from agents.scene import (
    MAX_SLOTS,
    PER_BASE,
    SLOT,
    SceneObservation,
    block_dim,
    obstacle_slots,
    scene_block,
)

KINEMATIC = "mcdpr_gym/MCDPRKinematic-v0"


def _scene(seed: int = 3, difficulty: int = 2) -> tuple[np.ndarray, np.ndarray, int]:
    """An env observation, the obstacles and the target index of a level's scenario."""
    env = gym.make(KINEMATIC, difficulty=difficulty)
    obs, _ = env.reset(seed=seed, options={"scenario_seed": seed})
    scn = env.unwrapped.scenario
    env.close()
    return obs, np.array(scn.obstacles), int(scn.target_obstacle)


def _moved(obs: np.ndarray, obstacles: np.ndarray, angle: float, shift: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """The observation and obstacles of the same scene turned by ``angle`` [rad] about the
    origin and then shifted by ``shift`` [m] (positions, headings, offsets)."""
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    o = obs.astype(float).copy()
    for j in range(4):
        k = j * PER_BASE
        o[k: k + 2] = R @ o[k: k + 2] + shift
        o[k + 2: k + 4] = R @ o[k + 2: k + 4]  # cos θ, sin θ
        o[k + 6: k + 8] = R @ o[k + 6: k + 8]  # goal offset
    o[62:64] = R @ o[62:64]  # the end-effector's goal offset (x, y)
    q = obstacles.copy()
    q[:, :2] = q[:, :2] @ R.T + shift
    return o, q


@pytest.mark.parametrize("angle, shift", [(0.7, (3.0, -2.0)), (np.pi, (0.0, 0.0)),
                                          (-2.2, (-5.0, 11.0))])
def test_the_block_is_invariant_to_moving_and_turning_the_whole_scene(angle, shift):
    obs, obstacles, target = _scene()
    before = scene_block(obs, obstacles, target)
    o, q = _moved(obs, obstacles, angle, np.array(shift))
    np.testing.assert_allclose(scene_block(o, q, target), before, atol=1e-4)


def test_the_block_does_not_depend_on_the_obstacles_order():
    obs, obstacles, target = _scene()
    perm = np.random.default_rng(0).permutation(len(obstacles))
    np.testing.assert_array_equal(scene_block(obs, obstacles[perm],
                                              int(np.flatnonzero(perm == target)[0])),
                                  scene_block(obs, obstacles, target))


def test_an_obstacle_ahead_and_one_on_the_left_are_where_they_are():
    # the formation centred at the origin, its goal 4 m away in +y: the frame's x is +y
    obs = np.zeros(75, np.float32)
    square = np.array([[-0.7, -0.7], [0.7, -0.7], [0.7, 0.7], [-0.7, 0.7]])
    for j, p in enumerate(square):
        obs[j * PER_BASE: j * PER_BASE + 2] = p
        obs[j * PER_BASE + 2] = 1.0  # heading +x: (cos, sin) = (1, 0)
        obs[j * PER_BASE + 7] = 4.0  # goal offset (0, 4)
    obstacles = np.array([[0.0, 2.0, 0.25, 0.4],  # ahead, on the way
                          [-1.5, 1.0, 0.3, 0.4]])  # ahead-left (−x of the world is left of +y)
    block = scene_block(obs, obstacles, target=0)
    assert block[0] == pytest.approx(4.0)
    # base 0 at (−0.7, −0.7): behind the centre and on the left of the way to the goal
    np.testing.assert_allclose(block[1:3], [-0.7, 0.7], atol=1e-6)
    np.testing.assert_allclose(block[3:5], [0.0, -1.0], atol=1e-6)  # heading: to the right
    np.testing.assert_allclose(block[5:7], [4.0, 0.0], atol=1e-6)  # goal straight ahead
    slots = block[27:].reshape(MAX_SLOTS, SLOT)
    np.testing.assert_allclose(slots[0], [1.0, 1.5, 0.3, 0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(slots[1], [2.0, 0.0, 0.25, 1.0, 1.0], atol=1e-6)
    assert not slots[2:].any()  # empty slots are zeros, present = 0


def test_the_slots_keep_the_nearest_obstacles_ordered_along_the_way():
    c, R = np.zeros(2), np.eye(2)
    obstacles = np.array([[x, 0.0, 0.2] for x in (5.0, -1.0, 2.0, 9.0, 0.5)])
    slots = obstacle_slots(obstacles, 3, c, R, slots=3)
    np.testing.assert_allclose(slots[:, 0], [-1.0, 0.5, 2.0])  # the 3 nearest, along x
    assert slots[:, 3].tolist() == [0.0, 0.0, 0.0]  # the target (9 m) is not among them
    assert obstacle_slots(obstacles[:0], 0, c, R, slots=2).tolist() == [[0.0] * SLOT] * 2


def test_the_wrapper_appends_the_block_and_is_reproducible():
    env = SceneObservation(gym.make(KINEMATIC, difficulty=2))
    assert env.observation_space.shape == (75 + block_dim(),)
    obs, _ = env.reset(seed=5, options={"scenario_seed": 5})
    assert env.observation_space.contains(obs)
    base = gym.make(KINEMATIC, difficulty=2)
    raw, _ = base.reset(seed=5, options={"scenario_seed": 5})
    np.testing.assert_array_equal(obs[:75], raw)
    a = np.full(11, 0.3, np.float32)
    o1 = env.step(a)[0]
    o2 = SceneObservation(gym.make(KINEMATIC, difficulty=2))
    o2.reset(seed=5, options={"scenario_seed": 5})
    np.testing.assert_array_equal(o2.step(a)[0], o1)
    scn = env.unwrapped.scenario
    np.testing.assert_array_equal(o1[75:], scene_block(o1[:75], scn.obstacles,
                                                       scn.target_obstacle))
    with pytest.raises(ValueError, match="slots"):
        SceneObservation(gym.make(KINEMATIC), slots=0)


def test_dagger_with_scene_obs_runs_in_the_benchmark_as_a_scene_agent(tmp_path):
    import torch

    from agents.benchmark import EpisodeTask, parse_agents, run_task
    from agents.dagger import DAggerConfig, run_dagger, save_dagger

    torch.set_num_threads(1)
    cfg = DAggerConfig(difficulty=0, rounds=1, episodes_per_round=1, epochs=1,
                       eval_episodes=0, max_episode_steps=20, net=(8, 8), standardize=True,
                       scene_obs=True)
    res = run_dagger(cfg, progress=False)
    assert res.dataset["obs"].shape[1] == 75 + block_dim()
    path = save_dagger(res, tmp_path / "m.zip", tmp_path / "w")["model"]
    (agent,) = parse_agents(f"scene={path}")
    row = run_task(EpisodeTask(agent, 100000, KINEMATIC, max_steps=5, difficulty=0))
    assert row["error"] == "" and row["steps"] >= 1
    # the default-observation agent kinds refuse this model
    (wrong,) = parse_agents(f"dagger={path}")
    with pytest.raises(ValueError):
        run_task(EpisodeTask(wrong, 100000, KINEMATIC, max_steps=5, difficulty=0))
