"""The SB3 adapter of the native vector env (agents/sb3_vec.py), checked with SB3's own
conventions and tools: autoreset with ``terminal_observation``, ``dones``, ``TimeLimit.truncated``,
``VecCheckNan``, ``evaluate_policy``, and PPO / SAC+HER learning on it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO, SAC, HerReplayBuffer
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

import mcdpr_gym  # noqa: F401
from agents.sb3_vec import NativeVecEnv, has_native_vector_env, make_native_vec_env

KINEMATIC = "mcdpr_gym/MCDPRKinematic-v0"
GOAL = "mcdpr_gym/MCDPRGoalKinematic-v0"


def _native(n: int, env_id: str = KINEMATIC, **kwargs) -> gym.vector.VectorEnv:
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        pool_size=4, **kwargs)


def _push(n: int) -> np.ndarray:
    a = np.zeros((n, 11), dtype=np.float32)
    a[0, 0:8:2] = 1.0  # env 0 drives its bases away until a constraint breaks
    return a


def test_step_returns_sb3_shapes_and_types():
    vec = NativeVecEnv(_native(3))
    obs = vec.reset()
    assert obs.shape == (3, 75) and obs.dtype == np.float32
    obs, rewards, dones, infos = vec.step(np.zeros((3, 11), dtype=np.float32))
    assert obs.shape == (3, 75) and rewards.dtype == np.float32 and rewards.shape == (3,)
    assert dones.dtype == bool and dones.shape == (3,)
    assert isinstance(infos, list) and len(infos) == 3 and all(i == {} for i in infos)


def test_a_terminated_env_is_reset_at_once_with_its_terminal_observation():
    vec, ref = NativeVecEnv(_native(2)), _native(2)
    vec.seed(0)
    np.testing.assert_array_equal(vec.reset(), ref.reset(seed=0)[0])
    for _ in range(200):
        obs, _, dones, infos = vec.step(_push(2))
        r_obs, _, r_term, _, r_info = ref.step(_push(2))
        if dones[0]:
            break
        np.testing.assert_array_equal(obs, r_obs)
    assert dones[0] and r_term[0] and not dones[1]
    info = infos[0]
    np.testing.assert_array_equal(info["terminal_observation"], r_obs[0])  # the last state
    assert info["TimeLimit.truncated"] is False
    assert info["termination"] == r_info["termination"][0] != ""
    assert info["is_success"] is False
    np.testing.assert_array_equal(obs[1], r_obs[1])  # the other env goes on untouched
    start = vec.env.unwrapped.scenario_of(0).bases_start
    np.testing.assert_allclose(obs[0, 0:2], start[0, :2], atol=1e-5)  # a new episode's start
    # the native NEXT_STEP reset does not happen again: env 0 moves on the next step
    obs2, _, dones, _ = vec.step(np.zeros((2, 11), dtype=np.float32))
    assert not dones[0]
    np.testing.assert_allclose(obs2[0, 0:2], start[0, :2], atol=1e-5)


def test_the_time_limit_truncates_every_env_with_the_flag():
    vec = NativeVecEnv(_native(4, max_episode_steps=5))
    vec.reset()
    for t in range(5):
        _, _, dones, infos = vec.step(np.zeros((4, 11), dtype=np.float32))
        assert dones.all() == (t == 4)
    assert all(i["TimeLimit.truncated"] is True for i in infos)
    assert all(i["terminal_observation"].shape == (75,) for i in infos)
    first = vec.step(np.zeros((4, 11), dtype=np.float32))
    assert not first[2].any()


def test_same_seed_same_rollout():
    runs = []
    for seed in (3, 3, 4):
        vec = NativeVecEnv(_native(4))
        vec.seed(seed)
        vec.reset()
        rng = np.random.default_rng(0)
        for _ in range(30):
            out = vec.step(rng.uniform(-1, 1, (4, 11)).astype(np.float32))
        runs.append(out[0])
    assert np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[0], runs[2])


def test_vec_check_nan_on_extreme_actions():
    vec = VecCheckNan(NativeVecEnv(_native(50)), raise_exception=True)
    vec.reset()
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(200):  # 10⁴ env steps, half of the actions at the box's corners
        a = rng.uniform(-1, 1, (50, 11))
        a = np.where(rng.random((50, 1)) < 0.5, np.sign(a), a).astype(np.float32)
        _, rewards, dones, _ = vec.step(a)
        assert np.all(np.isfinite(rewards))
        ends += int(dones.sum())
    assert ends > 0


def test_evaluate_policy_counts_whole_episodes():
    venv = make_native_vec_env(KINEMATIC, 4, seed=0, pool_size=4, max_episode_steps=20)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=32, seed=0, device="cpu")
    rewards, lengths = evaluate_policy(model, venv, n_eval_episodes=8,
                                       return_episode_rewards=True, warn=True)
    assert len(rewards) == len(lengths) == 8
    assert all(1 <= n <= 20 for n in lengths) and all(np.isfinite(rewards))


def test_ppo_learns_on_it_and_same_seed_gives_the_same_policy():
    params = []
    for _ in range(2):
        venv = make_native_vec_env(KINEMATIC, 8, seed=0, pool_size=4, max_episode_steps=16)
        model = PPO("MlpPolicy", venv, n_steps=8, batch_size=32, n_epochs=1, seed=0,
                    device="cpu")
        model.learn(total_timesteps=128)
        assert model.num_timesteps == 128
        params.append(np.concatenate([p.detach().numpy().ravel()
                                      for p in model.policy.parameters()]))
    np.testing.assert_array_equal(params[0], params[1])


def test_sac_with_her_calls_compute_reward_through_env_method():
    venv = make_native_vec_env(GOAL, 4, seed=0, pool_size=4, max_episode_steps=10)
    model = SAC("MultiInputPolicy", venv, replay_buffer_class=HerReplayBuffer,
                replay_buffer_kwargs={"n_sampled_goal": 2}, learning_starts=40, batch_size=16,
                seed=0, device="cpu")
    model.learn(total_timesteps=80)
    assert model.num_timesteps == 80
    obs = venv.reset()
    got = venv.env_method("compute_reward", obs["achieved_goal"], obs["desired_goal"], None,
                          indices=[0])[0]
    assert got.shape == (4,) and set(np.unique(got)) <= {0.0, -1.0}


def test_only_native_next_step_vector_envs_are_taken():
    assert has_native_vector_env(KINEMATIC) and not has_native_vector_env("mcdpr_gym/MCDPR-v0")
    with pytest.raises(ValueError, match="env_id"):
        make_native_vec_env("mcdpr_gym/MCDPR-v0", 2)
    same_step = gym.vector.SyncVectorEnv([lambda: gym.make(KINEMATIC)],
                                         autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    with pytest.raises(ValueError, match="NEXT_STEP"):
        NativeVecEnv(same_step)


def test_monitor_reports_episodes():
    venv = VecMonitor(NativeVecEnv(_native(2, max_episode_steps=3)))
    venv.reset()
    for _ in range(3):
        _, _, dones, infos = venv.step(np.zeros((2, 11), dtype=np.float32))
    assert dones.all() and all(i["episode"]["l"] == 3 for i in infos)


@pytest.mark.parametrize(("algo", "env_id"), [("ppo", KINEMATIC), ("her", GOAL)])
def test_mcdpr_train_num_envs_uses_the_native_vector_env(algo, env_id, tmp_path):
    import yaml

    from mcdpr_gym.cli import main

    args = ["train", "--algo", algo, "--env", env_id, "--steps", "128", "--num-envs", "8",
            "--eval-freq", "64", "--eval-episodes", "1", "--checkpoint-freq", "64",
            "--max-episode-steps", "8", "--runs-dir", str(tmp_path), "--quiet"]
    if algo == "ppo":
        args += ["--hp", "n_steps=8", "--hp", "batch_size=32"]
    else:  # HER samples only once an episode has ended in each env
        args += ["--hp", "learning_starts=80", "--hp", "buffer_size=1000"]
    assert main(args) == 0
    (run,) = tmp_path.iterdir()
    hp = yaml.safe_load((run / "hyperparams.yml").read_text())
    assert hp["n_envs"] == 8 and hp["vec_env"] == "native"
    for name in ("model.zip", "best_model.zip", "evaluations.npz"):
        assert (run / name).exists(), name


def test_mcdpr_train_refuses_a_bad_num_envs(capsys, tmp_path):
    from mcdpr_gym.cli import main

    assert main(["train", "--algo", "ppo", "--env", KINEMATIC, "--steps", "64", "--num-envs",
                 "0", "--runs-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--num-envs = 0" in err[0]
    assert not list(tmp_path.iterdir())  # refused before any work
