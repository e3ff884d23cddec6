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


def test_the_route_guide_goes_straight_when_it_can_and_round_an_obstacle_when_it_cannot():
    from agents.scene import GROW, RouteGuide, segments_clear

    goals = np.array([[8.0, 2.0], [8.0, 6.0], [8.0, 6.0], [8.0, 6.0]])
    obstacles = np.array([[5.0, 2.0, 0.25, 0.4]])  # on base 0's straight line only
    guide = RouteGuide(obstacles, goals, np.array([0.0, 0.0, 10.0, 8.0]))
    P = np.array([[2.0, 2.0], [2.0, 6.0], [2.0, 6.0], [2.0, 6.0]])
    W, length = guide.waypoints(P)
    np.testing.assert_allclose(W[1], goals[1])  # a free line: the goal itself
    assert length[1] == pytest.approx(6.0)
    assert abs(W[0, 1] - 2.0) > 0.25 + GROW  # a corner beside the grown obstacle
    assert length[0] > 6.0 + 1e-3  # the way round is longer than the line
    clear = obstacles[:, 2] + GROW
    assert segments_clear(P[:1], W[:1], obstacles[:, :2], clear)[0, 0]
    # a base inside the grown disk is not stuck: that obstacle is ignored for it
    _, length2 = guide.waypoints(np.array([[5.0, 2.4], *P[1:]]))
    assert np.isfinite(length2).all()


def test_the_mdn_keeps_a_mode_where_the_mean_squared_error_averages_two():
    import torch

    from agents.mdn import train_mdn

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (4000, 3)).astype(np.float32)
    side = rng.choice([-1.0, 1.0], size=(4000, 1))  # the same input: left or right
    y = (0.8 * side + 0.05 * rng.standard_normal((4000, 11))).astype(np.float32)
    res = train_mdn(x, y, hidden=(32, 32), components=3, epochs=30, seed=0)
    with torch.no_grad():
        a = res.model.mode_action(torch.as_tensor(x[:200])).numpy()
    assert np.abs(a).mean() > 0.6  # a mode (≈ ±0.8), not the mean of the two (≈ 0)
    assert (np.abs(a.mean(axis=1)) > 0.6).mean() > 0.95  # all 11 dims from one mode
    assert res.losses[-1] < res.losses[0]


def test_an_mdn_file_round_trips_and_runs_in_the_benchmark(tmp_path):
    import torch

    from agents.benchmark import EpisodeTask, parse_agents, run_task
    from agents.mdn import load_mdn, save_mdn, train_mdn

    torch.set_num_threads(1)
    rng = np.random.default_rng(1)
    d = 75 + block_dim() + 16  # with the route block
    res = train_mdn(rng.standard_normal((64, d)).astype(np.float32),
                    rng.uniform(-1, 1, (64, 11)).astype(np.float32), hidden=(8,),
                    components=2, epochs=1, route=True)
    path = save_mdn(res, tmp_path / "m.pt")
    again = load_mdn(path)
    x = torch.as_tensor(rng.standard_normal((5, d)).astype(np.float32))
    with torch.no_grad():
        np.testing.assert_array_equal(again.model.mode_action(x).numpy(),
                                      res.model.mode_action(x).numpy())
    assert again.route
    (agent,) = parse_agents(f"mdn={path}")
    row = run_task(EpisodeTask(agent, 100000, KINEMATIC, max_steps=5, difficulty=2))
    assert row["error"] == "" and row["steps"] >= 1
    bad = tmp_path / "bad.pt"
    torch.save({"x": 1}, bad)
    with pytest.raises(ValueError, match="not an MDN"):
        load_mdn(bad)
