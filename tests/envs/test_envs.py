"""The Gymnasium environments: API checkers, determinism, pickling, spawn, rendering, robustness,
reward bookkeeping, memory, and the planner expert."""

from __future__ import annotations

import json
import multiprocessing as mp
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mcdpr_gym
from mcdpr_gym.envs import ENV_IDS, core
from mcdpr_gym.scenario import scenario_from_seed

KINEMATIC = "mcdpr_gym/MCDPRKinematic-v0"
BULLET = "mcdpr_gym/MCDPR-v0"
# check_env's only warnings we accept: none (bounds are finite, bools are bools, arrays fresh)
ALLOWED_WARNINGS: tuple[str, ...] = ()


def _rollout(env: gym.Env, seed: int, steps: int) -> list:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-0.5, 0.5, 11).astype(np.float32))
        out.append((obs, r, term, trunc, info["margins"], info["reward_terms"]))
        if term or trunc:
            break
    return out


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_and_sb3_checkers_pass_without_warnings(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_checker.check_env(env.unwrapped)
    unexpected = [str(w.message) for w in caught
                  if not any(a in str(w.message) for a in ALLOWED_WARNINGS)]
    assert unexpected == []
    env.close()


@pytest.mark.parametrize("env_id", [KINEMATIC, BULLET])
def test_two_envs_with_the_same_seed_give_identical_rollouts(env_id):
    a, b = gym.make(env_id), gym.make(env_id)
    assert _same(_rollout(a, 3, 25), _rollout(b, 3, 25))
    c = gym.make(env_id)
    assert not _same(_rollout(a, 3, 5), _rollout(c, 4, 5))


@pytest.mark.parametrize("env_id", [KINEMATIC, "mcdpr_gym/MCDPRGoal-v0"])
def test_pickled_env_behaves_as_the_original(env_id):
    env = gym.make(env_id)
    env.reset(seed=1)
    twin = pickle.loads(pickle.dumps(env))
    assert _same(_rollout(env, 5, 10), _rollout(twin, 5, 10))


def _make_in_child(env_id: str) -> tuple:
    import gymnasium as gym

    import mcdpr_gym  # noqa: F401

    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(np.zeros(11, dtype=np.float32))
    return np.asarray(obs).shape


def test_envs_are_made_in_spawned_processes():
    with mp.get_context("spawn").Pool(1) as pool:
        shapes = pool.map(_make_in_child, [KINEMATIC, BULLET])
    assert shapes == [(75,), (75,)]


def test_async_vector_env_with_spawn_steps_pybullet_envs():
    envs = gym.make_vec(BULLET, num_envs=2, vectorization_mode="async",
                        vector_kwargs={"context": "spawn"})
    obs, _ = envs.reset(seed=0)
    obs, reward, *_ = envs.step(np.zeros((2, 11), dtype=np.float32))
    envs.close()
    assert obs.shape == (2, 75) and reward.shape == (2,)
    assert not np.array_equal(obs[0], obs[1])  # two scenarios (seeds 0 and 1)


@pytest.mark.parametrize("env_id", [KINEMATIC, BULLET])
def test_render_gives_an_rgb_array(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=96, height=64)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (64, 96, 3) and img.dtype == np.uint8 and img.std() > 1.0
    env.close()


def test_actions_outside_the_space_get_a_clear_error():
    env = gym.make(KINEMATIC)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action: expected values in \[-1, 1\]"):
        env.step(np.full(11, 1.5, dtype=np.float32))
    with pytest.raises(ValueError, match="action: expected shape"):
        env.step(np.zeros(10, dtype=np.float32))
    with pytest.raises(ValueError, match="action: expected finite"):
        env.step(np.full(11, np.nan, dtype=np.float32))
    with pytest.raises(ValueError, match="backend"):
        gym.make(BULLET, backend="mujoco")


def _random_and_extreme(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    a = rng.uniform(-1.0, 1.0, shape)
    corner = rng.random(shape[:-1]) < 0.5
    a[corner] = np.sign(a[corner])  # half of them at the corners of the box
    return a.astype(np.float32)


def test_ten_thousand_random_and_extreme_actions_in_the_vector_env():
    env = gym.make_vec(KINEMATIC, num_envs=50, vectorization_mode="vector_entry_point",
                       pool_size=8)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(200):  # 10⁴ env steps
        obs, reward, term, _, _ = env.step(_random_and_extreme(rng, (50, 11)))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        assert env.observation_space.contains(obs)
        ends += int(term.sum())
    assert ends > 0  # episodes end and autoreset


def _extreme_rollout(env_id: str, steps: int, seed: int) -> list[dict]:
    """``steps`` random and corner actions (resets where episodes end), every observation and
    reward checked finite; the infos of the steps that ended an episode."""
    env = gym.make(env_id)
    env.reset(seed=0)
    rng = np.random.default_rng(seed)
    ends = []
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(_random_and_extreme(rng, (11,)))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if term or trunc:
            ends.append(info)
            env.reset()
    env.close()
    return ends


def test_random_and_extreme_actions_in_pybullet_keep_the_state_finite():
    for info in _extreme_rollout(BULLET, 300, seed=1):
        assert info["termination"] in ("success", "tipping", "cable_length", *core.COLLISIONS)


@pytest.mark.parametrize("env_id", [KINEMATIC, BULLET])
def test_reward_is_the_weighted_sum_of_its_named_terms(env_id):
    env = gym.make(env_id)
    env.reset(seed=2)
    weights = env.unwrapped.config.weights
    rng = np.random.default_rng(2)
    for _ in range(20):
        _, reward, term, _, info = env.step(rng.uniform(-0.3, 0.3, 11).astype(np.float32))
        terms = info["reward_terms"]
        assert set(terms) == set(core.REWARD_TERMS) == set(weights)
        assert reward == pytest.approx(sum(weights[k] * terms[k] for k in terms), abs=1e-9)
        if term:
            break


def test_goal_env_reward_is_its_vectorised_compute_reward():
    env = gym.make("mcdpr_gym/MCDPRGoalKinematic-v0")
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    batch = np.stack([obs["achieved_goal"], obs["desired_goal"]])
    r = u.compute_reward(batch, np.stack([obs["desired_goal"]] * 2), [{}, {}])
    assert r.shape == (2,) and r.tolist() == [-1.0, 0.0]
    obs, reward, *_ = env.step(np.zeros(11, dtype=np.float32))
    assert reward == u.compute_reward(obs["achieved_goal"], obs["desired_goal"], {})


def test_episode_ends_name_the_constraint():
    env = gym.make(KINEMATIC)
    env.reset(seed=0)
    forward = np.zeros(11, dtype=np.float32)
    forward[0:8:2] = 1.0  # every base straight ahead at full speed, the cube left behind
    for _ in range(200):
        _, _, term, _, info = env.step(forward)
        if term:
            break
    assert term and info["termination"] in ("cable_length", *core.COLLISIONS, "tipping")
    assert not info["is_success"]
    assert set(info["margins"]) == {"base_separation", "base_obstacle", "cable_obstacle",
                                    "cable_length", "arena"}


def test_reset_takes_a_scenario_or_a_scenario_seed_and_rejects_others():
    env = gym.make(KINEMATIC)
    scn = scenario_from_seed(7)
    obs_a, _ = env.reset(seed=0, options={"scenario": scn})
    obs_b, _ = env.reset(seed=0, options={"scenario_seed": 7})
    obs_c, _ = env.reset(seed=0, options={"scenario": scn.to_dict()})
    assert np.array_equal(obs_a, obs_b) and np.array_equal(obs_a, obs_c)
    assert env.unwrapped.scenario.seed == 7
    with pytest.raises(ValueError, match="options: unknown keys"):
        env.reset(options={"seed": 3})


# Run in a fresh interpreter: this process has already run torch, SB3 and PyBullet, and a peak
# (ru_maxrss) reached by them hides any later growth. The probe reads the *current* resident set
# (/proc/self/statm) and the live Python heap (tracemalloc) before and after the measured resets.
_MEMORY_PROBE = """
import gc, json, os, sys, tracemalloc
import gymnasium as gym
import mcdpr_gym  # registers the ids

def rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20

env_id, n = sys.argv[1], int(sys.argv[2])
env = gym.make(env_id)
for k in range(50):  # warm up caches and allocator pools
    env.reset(seed=k)
gc.collect()
rss_before = rss_mb()
tracemalloc.start()
heap_before = tracemalloc.get_traced_memory()[0]
for k in range(n):
    env.reset(seed=k)
gc.collect()
heap_after = tracemalloc.get_traced_memory()[0]
tracemalloc.stop()
rss_after = rss_mb()
env.close()
print(json.dumps({"rss_mb": rss_after - rss_before, "heap_mb": (heap_after - heap_before) / 2**20}))
"""


def _resets_grow_memory_by(env_id: str, n: int) -> dict[str, float]:
    """Growth of the current resident set and of the live Python heap over n resets, in MB."""
    out = subprocess.run([sys.executable, "-c", _MEMORY_PROBE, env_id, str(n)],
                         capture_output=True, text=True, timeout=600, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_two_hundred_kinematic_resets_do_not_grow_memory():
    grown = _resets_grow_memory_by(KINEMATIC, 200)
    assert grown["heap_mb"] < 0.5 and grown["rss_mb"] < 5.0, grown


@pytest.mark.slow
@pytest.mark.parametrize("env_id", [KINEMATIC, BULLET])
def test_a_thousand_resets_do_not_grow_memory(env_id):
    grown = _resets_grow_memory_by(env_id, 1000)
    assert grown["heap_mb"] < 0.5 and grown["rss_mb"] < 5.0, grown


def test_the_registered_time_limit_truncates():
    env = gym.make(KINEMATIC, max_episode_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, term, trunc, _ = env.step(np.zeros(11, dtype=np.float32))
    assert trunc and not term


def test_env_ids_are_registered_at_import():
    assert set(mcdpr_gym.ENV_IDS) <= set(gym.registry)
    for env_id in ENV_IDS:
        assert gym.spec(env_id).max_episode_steps is not None


def test_human_render_mode_draws_into_a_matplotlib_window():
    import matplotlib

    matplotlib.use("Agg", force=True)  # headless: the window is a figure that is never shown
    env = gym.make(KINEMATIC, render_mode="human", width=64, height=48)
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Agg cannot show a window
        env.step(np.zeros(11, dtype=np.float32))
        assert env.unwrapped._axes_image.get_array().shape == (48, 64, 3)
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", [KINEMATIC, BULLET])
def test_ten_thousand_random_and_extreme_actions_in_one_env(env_id):
    _extreme_rollout(env_id, 10_000, seed=2)


# -- API misuse gets a clear error (issue 18, item 18) ------------------------------------------

def _until_terminated(env: gym.Env) -> dict:
    up = np.zeros(11, dtype=np.float32)
    up[10] = 1.0  # the cube straight up: a base tips within a few dozen steps
    for _ in range(300):
        _, _, term, _, info = env.step(up)
        if term:
            return info
    raise AssertionError("the episode did not terminate")


@pytest.mark.parametrize("env_id", [KINEMATIC, BULLET])
def test_step_after_terminated_asks_for_a_reset(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    _until_terminated(env)
    with pytest.raises(RuntimeError, match="after the episode terminated"):
        env.step(np.zeros(11, dtype=np.float32))
    env.reset(seed=0)  # a reset starts a new episode
    env.step(np.zeros(11, dtype=np.float32))
    env.close()


@pytest.mark.parametrize("env_id", [KINEMATIC, BULLET])
def test_step_after_close_asks_for_a_reset(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    env.close()
    with pytest.raises(RuntimeError, match=r"call env\.reset"):
        env.step(np.zeros(11, dtype=np.float32))
    assert env.render() is None
    env.reset(seed=0)  # gymnasium allows a closed env to be reset again
    env.step(np.zeros(11, dtype=np.float32))
    env.close()


def test_a_dict_or_string_action_is_a_value_error():
    env = gym.make(KINEMATIC)
    env.reset(seed=0)
    for bad in ({"speed": 1.0}, "fast", [1.0, "a"] + [0.0] * 9, object()):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)


def test_reset_options_are_validated():
    env = gym.make(KINEMATIC)
    bad = scenario_from_seed(7).to_dict()
    bad["obstacles"][0][2] = -1.0  # a negative radius
    with pytest.raises(ValueError, match="obstacle"):
        env.reset(options={"scenario": bad})
    with pytest.raises(ValueError, match="not both"):
        env.reset(options={"scenario": scenario_from_seed(7), "scenario_seed": 8})
    with pytest.raises(ValueError, match="options: expected a dict"):
        env.reset(options=[("scenario_seed", 7)])
    with pytest.raises(ValueError, match="options\\['scenario'\\]"):
        env.reset(options={"scenario": 7})
    with pytest.raises(ValueError, match=r"options\['scenario_seed'\] = -1: expected an integer"):
        env.reset(options={"scenario_seed": -1})


@pytest.mark.parametrize("env_id", [KINEMATIC, "mcdpr_gym/MCDPRGoalKinematic-v0"])
def test_gym_make_takes_a_config_dict(env_id):
    env = gym.make(env_id, config={"goal_tolerance": 0.2, "n_near": 3})
    assert env.unwrapped.config == core.EnvConfig(goal_tolerance=0.2, n_near=3)
    env.reset(seed=0)
    env.step(np.zeros(11, dtype=np.float32))
    vec = gym.make_vec(env_id, num_envs=2, config={"goal_tolerance": 0.2})
    assert vec.unwrapped.config.goal_tolerance == 0.2
    with pytest.raises(ValueError, match="config: unknown keys \\['speed'\\]"):
        gym.make(env_id, config={"speed": 0.2})
    with pytest.raises(ValueError, match="config: expected an EnvConfig"):
        gym.make(env_id, config=0.2)
    with pytest.raises(ValueError, match=r"EnvConfig\.weights"):
        gym.make(env_id, config={"weights": 1.0})


@pytest.mark.parametrize("size", [{"width": -5}, {"height": 0}, {"width": 100_000},
                                  {"width": 64.5}])
def test_a_frame_size_out_of_range_is_refused_when_rendering(size):
    """A bad frame size is a ValueError naming it at make(), not a failure (or a 28 GiB frame)
    at the first render."""
    name = next(iter(size))
    with pytest.raises(ValueError, match=f"{name} = "):
        gym.make(KINEMATIC, render_mode="rgb_array", **size)
    gym.make(KINEMATIC, **size).close()  # without rendering the size is never used
